#!/usr/bin/env python3
"""The haptic loop from an independent Cyclone DDS peer (cyclonedds 11.0.1):
poses at 1 kHz to the default scene's tool on the stirring path of
`sph realtime`, each stamped with the wall time it is written; every
~/tools/<tool>/state and ~/tools/<tool>/wrench received is timed.

Pose-to-wrench latency: for each pose stamp a ToolState answers
(`pose_stamp`, the newest pose applied before that step), the time from the
stamp to the first ToolState that carries it. It includes this peer's own
write and callback delays (Python, the GIL).

Run only inside a private network namespace (scripts/ros_tests.sh and
scripts/haptic_bench.sh do).

  haptic_peer.py [--seconds S] [--json] [--check]

--check asserts what holds on any machine (exit 1 otherwise): states and
wrenches arrive, every answered stamp is one this peer sent, stamps answer
in order, latencies are positive. The rates and latencies themselves are
benchmark figures, printed, not asserted.
"""
import argparse
import json
import math
import os
import sys
import threading
import time

import lo_only  # noqa: E402,F401  (loopback only; before cyclonedds)

from cyclonedds.core import Listener  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

import ros_types as T  # noqa: E402

NODE = os.environ.get("SPH_NODE", "adaptive_sph")
TOOL = os.environ.get("SPH_TOOL", "stylus")
# best effort (the node's wrench and state QoS); a deep local history so
# that this peer's own pauses do not drop samples before it reads them
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1000), Policy.Durability.Volatile)
POSE_RATE = 1000.0


def stir(t):
    """The stirring path of `sph realtime` (src/experiments/realtime.rs)."""
    ph = 2.0 * math.pi * t / 8.0
    return (0.6 + 0.35 * math.cos(ph), 0.3 + 0.15 * math.sin(ph / 5.0), 0.15 + 0.1 * math.sin(ph))


def quantile(xs, q):
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds of poses before timing starts")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args()

    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    lock = threading.Lock()
    states = []  # (recv wall time, pose stamp ns, step)
    wrenches = [0]
    timing = [False]

    class StateL(Listener):
        def on_data_available(self, reader):
            now = time.time()
            if reader is None:  # a callback during set-up or teardown
                return
            for s in reader.take(N=1000):
                if timing[0]:
                    with lock:
                        states.append((now, s.pose_stamp.sec * 10**9 + s.pose_stamp.nanosec, s.step))

    class WrenchL(Listener):
        def on_data_available(self, reader):
            if reader is None:
                return
            n = len(reader.take(N=1000))
            if timing[0]:
                with lock:
                    wrenches[0] += n

    state_r = DataReader(dp, Topic(dp, f"rt/{NODE}/tools/{TOOL}/state", T.ToolState), qos=SENSOR,
                         listener=StateL())
    wrench_r = DataReader(dp, Topic(dp, f"rt/{NODE}/tools/{TOOL}/wrench", T.WrenchStamped), qos=SENSOR,
                          listener=WrenchL())
    pose_w = DataWriter(dp, Topic(dp, f"rt/{NODE}/tools/{TOOL}/pose", T.PoseStamped),
                        qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1)))
    end = time.time() + 30.0
    while time.time() < end and not (pose_w.get_matched_subscriptions() and state_r.get_matched_publications()
                                     and wrench_r.get_matched_publications()):
        time.sleep(0.05)
    sent = {}
    t0 = time.time()
    k = 0
    t_start = t0 + a.warmup
    t_end = t_start + a.seconds
    while True:
        due = t0 + k / POSE_RATE
        now = time.time()
        if now >= t_end:
            break
        if due > now:
            time.sleep(due - now)
        stamp = time.time()
        if stamp >= t_start and not timing[0]:
            timing[0] = True
        sec = int(stamp)
        ns = int(round((stamp - sec) * 1e9))
        if ns >= 10**9:
            sec, ns = sec + 1, ns - 10**9
        x, y, z = stir(stamp - t0)
        pose_w.write(T.PoseStamped(header=T.Header(stamp=T.Time(sec=sec, nanosec=ns), frame_id="world"),
                                   pose=T.Pose(position=T.Point(x=x, y=y, z=z))))
        if timing[0]:
            sent[sec * 10**9 + ns] = stamp
        k += 1
    time.sleep(0.2)
    timing[0] = False
    with lock:
        st = list(states)
        nw = wrenches[0]
    first = {}
    unknown = 0
    order_ok = True
    last = -1
    for recv, ps, step in st:
        if ps < last:
            order_ok = False
        last = max(last, ps)
        if ps not in sent:
            # a pose from before timing started, or not ours
            if ps and ps >= min(sent, default=0):
                unknown += 1
            continue
        first.setdefault(ps, recv)
    lat = [first[ps] - sent[ps] for ps in first]
    steps = [s for _, _, s in st]
    span_steps = (max(steps) - min(steps) + 1) if steps else 0
    gaps = [b - a - 1 for a, b in zip(steps, steps[1:]) if b - a > 1]
    out = {
        "seconds": a.seconds,
        "poses_sent": len(sent),
        "states": len(st),
        "wrenches": nw,
        "state_rate_hz": len(st) / a.seconds,
        "wrench_rate_hz": nw / a.seconds,
        "states_per_step": len(st) / span_steps if span_steps else 0.0,
        "poses_answered": len(first),
        "missing_steps": sum(gaps),
        "gaps": len(gaps),
        "longest_gap": max(gaps, default=0),
        "latency_ms": {
            "p50": quantile(lat, 0.5) * 1e3,
            "p99": quantile(lat, 0.99) * 1e3,
            "max": max(lat) * 1e3 if lat else float("nan"),
        },
    }
    if a.json:
        print(json.dumps(out))
    else:
        L = out["latency_ms"]
        print(f"{len(sent)} poses in {a.seconds:.1f} s; {len(st)} states ({out['state_rate_hz']:.0f}/s, "
              f"{out['states_per_step']:.3f} per step), {nw} wrenches ({out['wrench_rate_hz']:.0f}/s); "
              f"{len(first)} poses answered; pose-to-state latency p50 {L['p50']:.2f} ms, "
              f"p99 {L['p99']:.2f} ms, max {L['max']:.2f} ms")
    if a.check:
        bad = []
        # loose floors with room for a loaded 2-core CI machine: the
        # figures themselves are benchmarks (scripts/haptic_bench.sh)
        if out["state_rate_hz"] < 100:
            bad.append(f"states at {out['state_rate_hz']:.0f}/s")
        if out["wrench_rate_hz"] < 100:
            bad.append(f"wrenches at {out['wrench_rate_hz']:.0f}/s")
        if len(first) < 50:
            bad.append(f"only {len(first)} poses answered")
        if unknown:
            bad.append(f"{unknown} states answer stamps never sent")
        if not order_ok:
            bad.append("answered stamps go backwards")
        if lat and min(lat) <= 0:
            bad.append(f"a state before its pose: {min(lat) * 1e3:.3f} ms")
        print("OK" if not bad else f"FAILED: {bad}")
        sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
