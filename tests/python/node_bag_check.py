#!/usr/bin/env python3
"""Reads the node's own bag (`-p record:=BAG`) back with independent readers.

usage: node_bag_check.py BAG MAX_SIZE_MB NODE_LOG

- every file of the recording (BAG, then BAG_1, BAG_2, ... as the node
  rotates them) opens with `mcap` (profile ros2) and every message decodes
  with `mcap-ros2-support` (the bag's schemas) and with `rosbags` (the
  official Jazzy definitions, FluidState and ToolState from msg/): the two
  must agree (the stamps; a tool state's torque model and model_valid);
- rotation: more than one file, each file's message records within the
  cap, log times in order across the files;
- what the node published is there: the cloud and ~/state at about
  publish_rate (30 Hz), a tool state every step with its step number rising
  by one (fewer than 1 % missing), the wrench beside each state, and the
  poses the node took;
- the node's log names every file and the messages it recorded.
Exit code 0 when every check passes.
"""
import re
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from bag_common import check, failures, typestore

bag, cap_mb, log_path = Path(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3])

ts = typestore()

files = [bag]
while True:
    nxt = bag.with_name(f"{bag.stem}_{len(files)}{bag.suffix}")
    if not nxt.exists():
        break
    files.append(nxt)
check("rotated", len(files) >= 2, f"{len(files)} files")

by_topic = {}
times = []
mismatches = 0
total = 0
for path in files:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        if reader.get_header().profile != "ros2":
            check(f"profile {path.name}", False)
        record_bytes = 0
        first = last = None
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            total += 1
            official = ts.deserialize_cdr(message.data, schema.name)
            # TF has its stamps per transform
            ha = decoded.header if hasattr(decoded, "header") else decoded.transforms[0].header
            hb = official.header if hasattr(official, "header") else official.transforms[0].header
            if (ha.stamp.sec, ha.stamp.nanosec) != (hb.stamp.sec, hb.stamp.nanosec):
                mismatches += 1
            # the tool state's last fields: the torque model, then model_valid
            if schema.name == "adaptive_sph/msg/ToolState":
                tq = [(s.model_torque.x, s.model_torque.y, s.model_torque.z, list(s.torque_stiffness),
                       list(s.torque_damping), s.model_valid) for s in (decoded, official)]
                if tq[0] != tq[1]:
                    mismatches += 1
            # an MCAP Message record (31 bytes around the payload) and its
            # message-index entry (16 bytes)
            record_bytes += len(message.data) + 47
            first = message.log_time if first is None else min(first, message.log_time)
            last = message.log_time if last is None else max(last, message.log_time)
            by_topic.setdefault(channel.topic, []).append((message, official))
        size = path.stat().st_size
        # the file adds a fixed part (schemas and channels twice, summary): < 64 kB
        check(f"cap {path.name}", record_bytes <= cap_mb * 1e6 and size <= cap_mb * 1e6 + 65536,
              f"{record_bytes} bytes of messages, file {size} bytes")
        times.append((first, last))

check("decoders_agree", mismatches == 0, f"{mismatches} of {total}")
# files follow each other in time (the writer thread takes the queue in
# order; threads hand over within a few ms of their stamps: 50 ms allowed)
order = all(b[0] + 50_000_000 >= a[1] for a, b in zip(times, times[1:]) if a[0] and b[0])
check("files_in_time_order", order, f"{times}")

topics = set(by_topic)
need = {"/adaptive_sph/particles", "/adaptive_sph/state", "/tf", "/adaptive_sph/tools/stylus/pose",
        "/adaptive_sph/tools/stylus/wrench", "/adaptive_sph/tools/stylus/state"}
check("topics", need <= topics, f"{sorted(topics)}")


def span_s(items):
    ns = [m.log_time for m, _ in items]
    return (max(ns) - min(ns)) * 1e-9 if ns else 0.0


states = by_topic.get("/adaptive_sph/state", [])
rate = (len(states) - 1) / span_s(states) if len(states) > 1 else 0.0
# publish_rate 30 Hz; the I/O loop's frame pacing holds it within a few %
check("state_rate", 25.0 <= rate <= 32.0, f"{rate:.1f} Hz over {span_s(states):.1f} s")
clouds = by_topic.get("/adaptive_sph/particles", [])
check("cloud_per_state", abs(len(clouds) - len(states)) <= 1 and all(c.width > 0 for _, c in clouds),
      f"{len(clouds)} clouds, {len(states)} states")
tool_states = sorted(by_topic.get("/adaptive_sph/tools/stylus/state", []), key=lambda x: x[1].step)
steps = [s.step for _, s in tool_states]
rising = all(b > a for a, b in zip(steps, steps[1:]))
missing = (steps[-1] - steps[0] + 1 - len(steps)) if steps else 0
frac = missing / max(1, len(steps))
# the node drops a state only when its publisher or the recorder falls behind (counted)
check("tool_state_every_step", steps and rising and frac < 0.01,
      f"{len(steps)} states, steps {steps[0] if steps else None}..{steps[-1] if steps else None}, {missing} missing")
wrenches = by_topic.get("/adaptive_sph/tools/stylus/wrench", [])
check("wrench_per_state", len(wrenches) == len(tool_states), f"{len(wrenches)} vs {len(tool_states)}")
poses = by_topic.get("/adaptive_sph/tools/stylus/pose", [])
check("poses_recorded", len(poses) > 100, f"{len(poses)} poses")

log = log_path.read_text()
m = re.search(r"recorded (\d+) messages in (.*?) \((\d+) dropped", log)
check("node_log", m and int(m.group(1)) == total and m.group(2).count(".mcap") == len(files),
      f"{m.group(0) if m else 'no summary line'}; read {total}")

print("node bag check:", "FAIL " + ", ".join(failures) if failures else "all passed")
sys.exit(1 if failures else 0)
