#!/usr/bin/env python3
"""Soak peer for adaptive_sph_node (Cyclone DDS, loopback only).

Run by scripts/soak.sh inside a private network namespace. For --seconds it:
  * publishes ~/tools/stylus/pose at 50 Hz, moving the tool around an ellipse
    through the fluid (period 8 s, about 0.2 m/s);
  * switches a CPU hog on and off every --period seconds (first off): a busy
    shell loop pinned with taskset to one core (--cpu), at normal priority,
    beside the node that is free to use every core;
  * reads ~/state, /diagnostics and ~/particles;
  * samples the node's resident memory (VmRSS of /proc/<pid>/status) each second.
Writes one CSV row per second (--csv) and a short report (--report), and
exits 0 when the criteria hold (see docs/reliability.md, "Faults and load").
"""
import argparse
import math
import os
import signal
import statistics
import subprocess
import sys
import time

import lo_only  # noqa: E402,F401  (loopback only; before cyclonedds)

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import ros_types as T  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--seconds", type=float, default=600)
ap.add_argument("--period", type=float, default=60, help="hog off/on half-period [s]")
ap.add_argument("--warmup", type=float, default=None, help="excluded from the memory criterion [s]")
ap.add_argument("--node-pid", type=int, required=True)
ap.add_argument("--cpu", type=int, required=True, help="core the hog is pinned to")
ap.add_argument("--transition-time", type=float, default=2.0, help="T_b the node runs with [s]")
ap.add_argument("--csv", required=True)
ap.add_argument("--report", required=True)
ap.add_argument("--node", default="adaptive_sph")
ap.add_argument("--tool", default="stylus")
ap.add_argument("--node-log", default=None, help="the node's log, read for its floor warning")
args = ap.parse_args()
WARMUP = args.warmup if args.warmup is not None else min(60.0, args.seconds / 6)
# Criteria (reasons in docs/reliability.md):
RSS_GROWTH_MAX = 0.05   # last-third median RSS at most 5 % above the peak of the rest
RTF_MIN = 0.98          # real-time factor outside transitions and load changes
RTF_QUANTILE = 0.05     # ... at the 5th percentile of those seconds
REACTION = 2 * args.transition_time + 1.0  # seconds after a load change not counted as steady

RELIABLE = Qos(Policy.Reliability.Reliable(duration(milliseconds=200)), Policy.History.KeepLast(10),
               Policy.Durability.Volatile)
BEST_EFFORT = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), Policy.Durability.Volatile)

dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
state_r = DataReader(dp, Topic(dp, f"rt/{args.node}/state", T.FluidState), qos=RELIABLE)
diag_r = DataReader(dp, Topic(dp, "rt/diagnostics", T.DiagnosticArray), qos=RELIABLE)
cloud_r = DataReader(dp, Topic(dp, f"rt/{args.node}/particles", T.PointCloud2), qos=BEST_EFFORT)
pose_w = DataWriter(dp, Topic(dp, f"rt/{args.node}/tools/{args.tool}/pose", T.PoseStamped), qos=RELIABLE)


def rss_kb(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


hog = None


def hog_on():
    """The hog: a busy loop pinned to one core, at normal priority."""
    global hog
    if hog is None:
        hog = subprocess.Popen(["taskset", "-c", str(args.cpu), "sh", "-c", "while :; do :; done"])


def hog_off():
    global hog
    if hog is not None:
        hog.kill()
        hog.wait()
        hog = None


def stop(*_):
    hog_off()
    sys.exit(3)


signal.signal(signal.SIGTERM, stop)

# wait for the node
end = time.time() + 30
while time.time() < end and not state_r.take(N=10):
    time.sleep(0.05)

rows = []
t0 = time.time()
next_pose = t0
bin_start = t0
last_state = None  # (wall, sim_time) at the start of the bin
b = None


def new_bin():
    return {"states": 0, "clouds": 0, "min_progress": 1.0, "count": None, "target": None, "rtf_node": None,
            "sim0": None, "wall0": None, "sim1": None, "wall1": None, "diag_level": None, "tools_held": ""}


b = new_bin()
try:
    while True:
        now = time.time()
        el = now - t0
        if el >= args.seconds:
            break
        hog_should = int(el // args.period) % 2 == 1
        if hog_should:
            hog_on()
        else:
            hog_off()
        # tool on an ellipse through the fluid (x-z plane), slow sway in y
        if now >= next_pose:
            next_pose += 0.02
            ph = 2 * math.pi * el / 8.0
            x = 0.6 + 0.35 * math.cos(ph)
            z = 0.15 + 0.1 * math.sin(ph)
            y = 0.3 + 0.15 * math.sin(ph / 5)
            sec = int(now)
            pose_w.write(T.PoseStamped(
                header=T.Header(stamp=T.Time(sec=sec, nanosec=int((now - sec) * 1e9)), frame_id="world"),
                pose=T.Pose(position=T.Point(x=x, y=y, z=z))))
        for s in state_r.take(N=100):
            b["states"] += 1
            b["min_progress"] = min(b["min_progress"], s.transition_progress)
            if s.count != s.target_count:
                b["min_progress"] = min(b["min_progress"], 0.999)
            b["count"], b["target"], b["rtf_node"] = s.count, s.target_count, s.real_time_factor
            if b["sim0"] is None:
                b["sim0"], b["wall0"] = s.sim_time, now
            b["sim1"], b["wall1"] = s.sim_time, now
        b["clouds"] += len(cloud_r.take(N=10))
        for d in diag_r.take(N=10):
            if d.status:
                st = d.status[0]
                kv = {k.key: k.value for k in st.values}
                b["diag_level"] = st.level
                b["tools_held"] = kv.get("tools_held", "")
        if now - bin_start >= 1.0:
            rtf_peer = None
            if b["sim0"] is not None and b["wall1"] - b["wall0"] > 0.5:
                rtf_peer = (b["sim1"] - b["sim0"]) / (b["wall1"] - b["wall0"])
            rows.append({"t": round(now - t0, 3), "hog": int(hog is not None), "rss_kb": rss_kb(args.node_pid),
                         "count": b["count"], "target": b["target"], "min_progress": round(b["min_progress"], 4),
                         "rtf_node": b["rtf_node"], "rtf_peer": None if rtf_peer is None else round(rtf_peer, 4),
                         "states": b["states"], "clouds": b["clouds"], "diag_level": b["diag_level"],
                         "tools_held": b["tools_held"]})
            bin_start = now
            b = new_bin()
        time.sleep(0.004)
finally:
    hog_off()

cols = ["t", "hog", "rss_kb", "count", "target", "min_progress", "rtf_node", "rtf_peer", "states", "clouds",
        "diag_level", "tools_held"]
with open(args.csv, "w") as f:
    f.write(",".join(cols) + "\n")
    for r in rows:
        f.write(",".join("" if r[c] is None else str(r[c]) for c in cols) + "\n")

# ---- analysis ----
fail = []
# a second is steady when no transition ran in it or the second before, and
# the load has not changed for REACTION seconds
steady = []
last_change = 0.0
for i, r in enumerate(rows):
    if i > 0 and r["hog"] != rows[i - 1]["hog"]:
        last_change = r["t"]
    in_tr = r["min_progress"] < 1.0 or (i > 0 and rows[i - 1]["min_progress"] < 1.0)
    if not in_tr and r["t"] - last_change > REACTION and r["t"] > 5.0 and r["rtf_peer"] is not None:
        steady.append(r)
# the criterion uses the peer's RTF (simulated time advanced over wall time in
# the same one-second bin); the node's own 1 s window is not aligned with the bins
rtfs = sorted(r["rtf_peer"] for r in steady if r["rtf_peer"] is not None)
node_rtfs = sorted(r["rtf_node"] for r in steady)


def q(v, p):
    return v[min(len(v) - 1, int(p * len(v)))] if v else float("nan")


post = [r for r in rows if r["t"] > WARMUP and r["rss_kb"]]
third = max(1, len(post) // 3)
# The heap follows the particle count (about 0.5 kB a particle), which the
# hog moves between a few hundred and a few thousand: a leak is growth past
# the peak of the first two thirds, not past their median.
first = max(r["rss_kb"] for r in post[:-third]) if len(post) > third else float("nan")
last = statistics.median(r["rss_kb"] for r in post[-third:]) if post else float("nan")
growth = last / first - 1.0 if post else float("nan")
in_transition = sum(1 for r in rows if r["min_progress"] < 1.0)
counts_on = [r["count"] for r in rows if r["hog"] and r["count"]]
counts_off = [r["count"] for r in rows if not r["hog"] and r["count"] and r["t"] > WARMUP]
states_per_s = statistics.median(r["states"] for r in rows) if rows else 0
clouds_per_s = statistics.median(r["clouds"] for r in rows) if rows else 0
held = sum(1 for r in rows if r["tools_held"])

if not rows or len(rows) < 0.9 * args.seconds - 2:
    fail.append(f"only {len(rows)} one-second samples")
if not post or not growth <= RSS_GROWTH_MAX:
    fail.append(f"RSS grew {growth * 100:.1f} % (limit {RSS_GROWTH_MAX * 100:.0f} %)")
if len(steady) < max(10, 0.15 * len(rows)):
    fail.append(f"only {len(steady)} steady seconds")
# A machine too slow for the floor: the node warns that even min_particles
# cannot hold the budget and runs there behind real time (README, "Real time
# that settles", bad input). The controller then has nothing left to choose,
# so the RTF criterion does not apply; what must hold instead is that
# documented behaviour: one warning, and the count at the floor throughout.
FLOOR_WARNING = "cannot be held even at min_particles = "
floor = None
if args.node_log:
    with open(args.node_log, errors="replace") as f:
        warned = [ln for ln in f if FLOOR_WARNING in ln]
    if warned:
        floor = int(warned[0].split(FLOOR_WARNING)[1].split(":")[0])
        if len(warned) != 1:
            fail.append(f"the floor warning was logged {len(warned)} times, not once")
at_floor = floor is not None and all(r["count"] == floor for r in steady if r["count"])
if at_floor:
    print(f"this machine cannot hold min_particles = {floor} within the budget (the node's warning): "
          "the RTF criterion does not apply; checked instead that the count stays at the floor", flush=True)
elif not q(rtfs, RTF_QUANTILE) >= RTF_MIN:
    fail.append(f"steady RTF p{RTF_QUANTILE * 100:.0f} = {q(rtfs, RTF_QUANTILE):.3f} < {RTF_MIN}"
                + (f" (the node warned that min_particles = {floor} cannot hold the budget, "
                   "but the count left the floor)" if floor is not None else ""))
if held:
    fail.append(f"tool held by the dead-man check in {held} seconds (poses were published)")
# Under load the node may cut the count or move to one thread (the model
# controller's thread choice); what it must do is hold real time, which the
# steady-RTF criterion checks over the loaded seconds too.

rss0 = next((r["rss_kb"] for r in rows if r["rss_kb"]), None)
rss1 = next((r["rss_kb"] for r in reversed(rows) if r["rss_kb"]), None)
rss_max = max((r["rss_kb"] for r in rows if r["rss_kb"]), default=None)
lines = [
    f"soak: {args.seconds:.0f} s, hog on/off every {args.period:.0f} s on cpu {args.cpu}, T_b = {args.transition_time} s",
    f"samples: {len(rows)} (1 s each); steady seconds: {len(steady)}; seconds with a transition: {in_transition}",
    f"RSS [kB]: first {rss0}, last {rss1}, max {rss_max}; after {WARMUP:.0f} s warm-up: first two thirds' peak "
    f"{first:.0f}, last-third median {last:.0f}, growth {growth * 100:+.2f} % (limit +{RSS_GROWTH_MAX * 100:.0f} %)",
    f"steady RTF (peer, from ~/state sim_time per 1 s bin): min {q(rtfs, 0):.3f}, p5 {q(rtfs, 0.05):.3f}, "
    f"median {q(rtfs, 0.5):.3f}, max {q(rtfs, 1.0):.3f} (criterion p5 >= {RTF_MIN})",
    f"steady RTF (node's own 1 s window): min {q(node_rtfs, 0):.3f}, p5 {q(node_rtfs, 0.05):.3f}, "
    f"median {q(node_rtfs, 0.5):.3f}",
    f"all-seconds RTF (node): min {min((r['rtf_node'] for r in rows if r['rtf_node'] is not None), default=float('nan')):.3f}, "
    f"fraction >= {RTF_MIN}: {sum(1 for r in rows if (r['rtf_node'] or 0) >= RTF_MIN) / max(1, len(rows)):.3f}",
    f"count: hog off median {statistics.median(counts_off) if counts_off else None}, "
    f"hog on median {statistics.median(counts_on) if counts_on else None}, "
    f"range [{min((r['count'] for r in rows if r['count']), default=None)}, "
    f"{max((r['count'] for r in rows if r['count']), default=None)}]",
    f"rates: ~/state {states_per_s} /s, ~/particles {clouds_per_s} /s received (medians)",
    *([f"floor: the node warned that min_particles = {floor} cannot hold the budget; "
       + ("the count stayed there, so the RTF criterion was not applied" if at_floor
          else "the count left it, so the RTF criterion applied")] if floor is not None else []),
    "RESULT: " + ("PASS" if not fail else "FAIL: " + "; ".join(fail)),
]
with open(args.report, "w") as f:
    f.write("\n".join(lines) + "\n")
print("\n".join(lines), flush=True)
sys.exit(1 if fail else 0)
