#!/usr/bin/env python3
"""Reads a bag of `sph run --mcap` back with independent readers (no DDS).

usage: bag_check.py BAG SUMMARY_JSON SCENE_YAML EVERY

- `mcap` reads the file (profile ros2, ros2msg schemas, cdr channels) and
  `mcap-ros2-support` decodes every message with the bag's own schemas;
- `rosbags` deserialises every message's CDR again against the official
  Jazzy definitions (FluidState from msg/FluidState.msg): both decodings
  must agree;
- counts: a pose and a wrench per tool per step; the cloud, the state and
  TF once at the start and every EVERY-th step;
- stamps: log time = header stamp; stamp - first stamp = the state's
  sim_time; the poses one dt apart;
- the last state's count is the run's; the stylus is on its scripted path
  (keyframes from the scene file, linear between them).
Exit code 0 when every check passes.
"""
import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from bag_common import check, failures, typestore
from ruamel.yaml import YAML

bag, summary_path, scene_path, every = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
summary = json.loads(Path(summary_path).read_text())
scene = YAML(typ="safe").load(Path(scene_path).read_text())


ts = typestore()

by_topic = {}
with open(bag, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    header = reader.get_header()
    check("profile_ros2", header.profile == "ros2", f"profile={header.profile!r} library={header.library!r}")
    encodings = set()
    mismatches = []
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        encodings.add((schema.encoding, channel.message_encoding))
        official = ts.deserialize_cdr(message.data, schema.name)
        # the two decoders agree on the header stamp and one payload field each
        a = (decoded.header.stamp.sec, decoded.header.stamp.nanosec) if hasattr(decoded, "header") else None
        b = (official.header.stamp.sec, official.header.stamp.nanosec) if hasattr(official, "header") else None
        same = a == b
        if schema.name == "sensor_msgs/msg/PointCloud2":
            same = same and bytes(decoded.data) == bytes(official.data) and decoded.width == official.width
        elif schema.name == "adaptive_sph/msg/FluidState":
            same = same and decoded.count == official.count and decoded.sim_time == official.sim_time
        elif schema.name == "geometry_msgs/msg/WrenchStamped":
            same = same and decoded.wrench.force.z == official.wrench.force.z
        elif schema.name == "tf2_msgs/msg/TFMessage":
            same = same and [t.child_frame_id for t in decoded.transforms] == \
                [t.child_frame_id for t in official.transforms]
        if not same:
            mismatches.append((channel.topic, message.sequence))
        by_topic.setdefault(channel.topic, []).append((message, official))

check("encodings", encodings == {("ros2msg", "cdr")}, f"{encodings}")
check("decoders_agree", not mismatches, f"{len(mismatches)} mismatches, first {mismatches[:3]}")

steps = summary["steps"]
frames = 1 + steps // every
tools = [t["name"] for t in scene.get("tools", [])]
want = {"/adaptive_sph/particles": frames, "/adaptive_sph/state": frames}
if tools:
    want["/tf"] = frames
for t in tools:
    want[f"/adaptive_sph/tools/{t}/pose"] = steps
    want[f"/adaptive_sph/tools/{t}/wrench"] = steps
got = {k: len(v) for k, v in by_topic.items()}
check("counts", got == want, f"got {got}, want {want}")


def ns(stamp):
    return stamp.sec * 10**9 + stamp.nanosec


states = by_topic.get("/adaptive_sph/state", [])
if states:
    t0 = ns(states[0][1].header.stamp)
    # 1 ns: the stamps are start + round(sim_time * 1e9)
    worst = max(abs((ns(s.header.stamp) - t0) * 1e-9 - s.sim_time) for _, s in states)
    check("stamps_are_sim_time", worst <= 1e-9, f"worst {worst:.1e} s")
    logs = all(m.log_time == ns(s.header.stamp) for m, s in states)
    check("log_time_is_stamp", logs)
    last = states[-1][1]
    check("final_count", last.count == summary["particles"] and abs(last.sim_time - summary["simulated_s"]) < 1e-9,
          f"count {last.count} vs {summary['particles']}, t {last.sim_time} vs {summary['simulated_s']}")

dt = scene["solver"]["dt"]
for t in tools:
    poses = by_topic.get(f"/adaptive_sph/tools/{t}/pose", [])
    gaps = [ns(b.header.stamp) - ns(a.header.stamp) for (_, a), (_, b) in zip(poses, poses[1:])]
    # 1 ns of rounding either side of dt
    check(f"{t}_pose_every_step", gaps and all(abs(g - dt * 1e9) <= 1 for g in gaps),
          f"gaps {min(gaps) if gaps else None}..{max(gaps) if gaps else None} ns")
    spec = next(s for s in scene["tools"] if s["name"] == t)
    path = spec.get("path")
    if path and poses:
        kfs = path["keyframes"]

        def on_path(time):
            for a, b in zip(kfs, kfs[1:]):
                if a["t"] <= time <= b["t"]:
                    s = (time - a["t"]) / (b["t"] - a["t"])
                    return [pa + s * (pb - pa) for pa, pb in zip(a["position"], b["position"])]
            return kfs[-1]["position"] if time > kfs[-1]["t"] else kfs[0]["position"]

        worst = 0.0
        for k, (_, p) in enumerate(poses):
            want_p = on_path((k + 1) * dt)
            got_p = (p.pose.position.x, p.pose.position.y, p.pose.position.z)
            worst = max(worst, max(abs(g - w) for g, w in zip(got_p, want_p)))
        # 1e-9 m: the path is slower than max_tool_speed, so the tool reaches
        # each target; what remains is floating-point rounding
        check(f"{t}_on_its_path", worst <= 1e-9, f"worst {worst:.1e} m over {len(poses)} steps")

print("bag check:", "FAIL " + ", ".join(failures) if failures else "all passed")
sys.exit(1 if failures else 0)
