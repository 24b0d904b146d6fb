#!/usr/bin/env python3
"""Independent Cyclone DDS peer test of adaptive_sph_node (cyclonedds 11.0.1).

Run only inside a private network namespace (scripts/ros_tests.sh does):
receives and decodes ~/particles and /diagnostics, publishes a tool pose,
calls get_parameters and set_parameters (accepted and rejected values).
Exit code 0 when every check passes.
"""
import os
import sys
import time

# Cyclone on loopback only: no multicast, unicast discovery to 127.0.0.1.
import lo_only  # noqa: E402,F401  (loopback only; before cyclonedds)

import numpy as np  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import ros_types as T  # noqa: E402

NODE = os.environ.get("SPH_NODE", "adaptive_sph")
TOOL = os.environ.get("SPH_TOOL", "stylus")
RELIABLE = Qos(Policy.Reliability.Reliable(duration(milliseconds=200)), Policy.History.KeepLast(10),
               Policy.Durability.Volatile)
BEST_EFFORT = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), Policy.Durability.Volatile)

failures = []


def check(name, ok, detail=""):
    print(f"[{'PASS' if ok else 'FAIL'}] {name} {detail}", flush=True)
    if not ok:
        failures.append(name)


def wait(pred, timeout, step=0.02):
    end = time.time() + timeout
    while time.time() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return None


dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))


def reader(name, typ, qos):
    return DataReader(dp, Topic(dp, name, typ), qos=qos)


def writer(name, typ, qos):
    return DataWriter(dp, Topic(dp, name, typ), qos=qos)


class Service:
    """Bare request/reply topics (ros2-client's Enhanced mapping, rmw_fastrtps)."""

    def __init__(self, srv, req, resp):
        self.w = writer(f"rq/{NODE}/{srv}Request", req, RELIABLE)
        self.r = reader(f"rr/{NODE}/{srv}Reply", resp, RELIABLE)

    def call(self, req, timeout=5.0):
        wait(lambda: self.w.get_matched_subscriptions() and self.r.get_matched_publications(), 15.0)
        self.r.take(N=100)
        self.w.write(req)
        got = wait(lambda: self.r.take(N=1), timeout)
        return got[0] if got else None


DTYPES = {7: "f4", 8: "f8"}


def decode_cloud(m):
    e = ">" if m.is_bigendian else "<"
    dt = np.dtype({"names": [f.name for f in m.fields], "formats": [e + DTYPES[f.datatype] for f in m.fields],
                   "offsets": [f.offset for f in m.fields], "itemsize": m.point_step})
    return np.frombuffer(bytes(m.data), dtype=dt, count=m.width * m.height)


cloud_r = reader(f"rt/{NODE}/particles", T.PointCloud2, BEST_EFFORT)
diag_r = reader("rt/diagnostics", T.DiagnosticArray, RELIABLE)
state_r = reader(f"rt/{NODE}/state", T.FluidState, RELIABLE)
count_r = reader(f"rt/{NODE}/particle_count", T.UInt32, RELIABLE)
wrench_r = reader(f"rt/{NODE}/tools/{TOOL}/wrench", T.WrenchStamped, BEST_EFFORT)
pose_w = writer(f"rt/{NODE}/tools/{TOOL}/pose", T.PoseStamped, RELIABLE)
get_s = Service("get_parameters", T.GetParameters_Request, T.GetParameters_Response)
set_s = Service("set_parameters", T.SetParameters_Request, T.SetParameters_Response)

# 1. cloud
got = wait(lambda: cloud_r.take(N=1), 20.0)
check("cloud_received", got)
if got:
    m = got[0]
    pts = decode_cloud(m)
    names = [f.name for f in m.fields]
    check("cloud_layout", names[:3] == ["x", "y", "z"] and m.point_step == 4 * len(names) and m.height == 1
          and len(bytes(m.data)) == m.row_step == m.point_step * m.width and not m.is_bigendian,
          f"fields={names} width={m.width} frame={m.header.frame_id!r}")
    check("cloud_values", m.width > 0 and np.all(np.isfinite(pts["x"])) and pts["z"].min() > -0.05,
          f"z range [{pts['z'].min():.3f}, {pts['z'].max():.3f}]")
    c = wait(lambda: count_r.take(N=10), 5.0)
    check("particle_count_matches", c and abs(c[-1].data - m.width) <= m.width, f"count={c[-1].data if c else None}")

# 2. state and diagnostics
s = wait(lambda: state_r.take(N=10), 5.0)
check("state_decoded", s and s[-1].count > 0 and s[-1].kernel_radius > 0,
      f"count={s[-1].count} h={s[-1].kernel_radius:.4f} rtf={s[-1].real_time_factor:.2f}" if s else "")
d = wait(lambda: diag_r.take(N=10), 5.0)
if d:
    st = d[-1].status[0]
    keys = {kv.key: kv.value for kv in st.values}
    check("diagnostics", st.level in (0, 1, 2) and "particles" in keys and "real_time_factor" in keys,
          f"level={st.level} name={st.name!r} message={st.message!r}")
else:
    check("diagnostics", False)

# 3. a tool pose moves the tool: the wrench follows
wait(lambda: pose_w.get_matched_subscriptions(), 10.0)


def pushed():
    pose_w.write(T.PoseStamped(header=T.Header(stamp=T.Time(sec=20, nanosec=int(time.time() * 1e3) % 10**9),
                                               frame_id="world"),
                               pose=T.Pose(position=T.Point(x=0.3, y=0.3, z=0.1))))
    for w in wrench_r.take(N=50):
        f = w.wrench.force
        if abs(f.x) + abs(f.y) + abs(f.z) > 1e-3:
            return w
    return None


w = wait(pushed, 15.0, step=0.1)
check("pose_in_wrench_out", w, f"force=({w.wrench.force.x:.3f}, {w.wrench.force.y:.3f}, {w.wrench.force.z:.3f}) "
      f"frame={w.header.frame_id!r}" if w else "")

# 4. parameters
g = get_s.call(T.GetParameters_Request(names=["transition_time", "mass_compensation", "frame_id", "nope"]))
vals = [T.param_to_py(v) for v in g.values] if g else None
check("get_parameters", vals and vals[0] == 2.0 and vals[1] == "paper_viscous" and vals[3] is None, f"{vals}")
r = set_s.call(T.SetParameters_Request(parameters=[
    T.Parameter(name="transition_time", value=T.ParameterValue(type=3, double_value=0.75)),
    T.Parameter(name="viscosity", value=T.ParameterValue(type=3, double_value=-3.0)),
    T.Parameter(name="scene", value=T.ParameterValue(type=4, string_value="dam_break")),
]))
res = [(x.successful, x.reason) for x in r.results] if r else None
check("set_parameters_accept", res and res[0][0], f"{res and res[0]}")
check("set_parameters_reject_range", res and not res[1][0] and "viscosity" in res[1][1], f"{res and res[1]}")
check("set_parameters_reject_read_only", res and not res[2][0] and "read-only" in res[2][1], f"{res and res[2]}")
g = get_s.call(T.GetParameters_Request(names=["transition_time", "viscosity"]))
vals = [T.param_to_py(v) for v in g.values] if g else None
check("get_after_set", vals and vals[0] == 0.75 and vals[1] > 0, f"{vals}")

print(f"{'OK' if not failures else 'FAILED'}: {len(failures)} failed {failures}", flush=True)
sys.exit(1 if failures else 0)
