#!/usr/bin/env python3
"""Independent Cyclone DDS peer test of adaptive_sph_node (cyclonedds 11.0.1).

Run only inside a private network namespace (scripts/ros_tests.sh does):
receives and decodes ~/particles and /diagnostics, publishes a tool pose,
calls get_parameters and set_parameters (accepted and rejected values),
then every service of the node in both wire forms: bare (as rmw_fastrtps
sends it) and after rmw_cyclonedds' request header, with the header echoed;
malformed and truncated requests are dropped, counted, change nothing.
Exit code 0 when every check passes.
"""
import dataclasses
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


def safe_take(r, n):
    """Samples of `r`; a reply of the other wire form on the same topic
    does not decode as this one's type and is skipped."""
    try:
        return r.take(N=n)
    except Exception:  # noqa: BLE001 (cyclonedds raises plain exceptions)
        return []


class Service:
    """Bare request/reply topics (the Fast DDS form: rmw_fastrtps,
    ros2-client's Enhanced mapping), sent from this Cyclone participant."""

    def __init__(self, srv, req, resp):
        self.w = writer(f"rq/{NODE}/{srv}Request", req, RELIABLE)
        self.r = reader(f"rr/{NODE}/{srv}Reply", resp, RELIABLE)

    def call(self, req, timeout=5.0):
        wait(lambda: self.w.get_matched_subscriptions() and self.r.get_matched_publications(), 15.0)
        safe_take(self.r, 100)
        self.w.write(req)
        got = wait(lambda: safe_take(self.r, 1), timeout)
        return got[0] if got else None


# The Cyclone form lives on a participant of its own: the same topic names
# with other layouts under the same type names.
dp_cdds = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))


class CycloneService:
    """The rmw_cyclonedds form: cdds_request_header_t (guid, seq) before
    the request, and a reply is this client's only when its header echoes
    the request's (rmw_cyclonedds_cpp, rmw_take_response)."""

    def __init__(self, srv, req, resp, guid):
        self.req_t, self.resp_t = T.cyclone_form(req), T.cyclone_form(resp)
        self.w = DataWriter(dp_cdds, Topic(dp_cdds, f"rq/{NODE}/{srv}Request", self.req_t), qos=RELIABLE)
        self.r = DataReader(dp_cdds, Topic(dp_cdds, f"rr/{NODE}/{srv}Reply", self.resp_t), qos=RELIABLE)
        self.guid, self.seq = guid, 0

    def call(self, req, timeout=5.0):
        wait(lambda: self.w.get_matched_subscriptions() and self.r.get_matched_publications(), 15.0)
        self.seq += 1
        fields = {f.name: getattr(req, f.name) for f in dataclasses.fields(req)}
        self.w.write(self.req_t(cdds_guid=self.guid, cdds_seq=self.seq, **fields))

        def mine():
            for m in safe_take(self.r, 20):
                if (m.cdds_guid, m.cdds_seq) == (self.guid, self.seq):
                    return m
            return None
        return wait(mine, timeout)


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

# 5. every service in both wire forms
SERVICES = {
    "get_parameters": (T.GetParameters_Request, T.GetParameters_Response),
    "get_parameter_types": (T.GetParameterTypes_Request, T.GetParameterTypes_Response),
    "set_parameters": (T.SetParameters_Request, T.SetParameters_Response),
    "set_parameters_atomically": (T.SetParametersAtomically_Request, T.SetParametersAtomically_Response),
    "list_parameters": (T.ListParameters_Request, T.ListParameters_Response),
    "describe_parameters": (T.DescribeParameters_Request, T.DescribeParameters_Response),
    "reset": (T.Trigger_Request, T.Trigger_Response),
}
events_r = reader("rt/parameter_events", T.ParameterEvent,
                  Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100), Policy.Durability.Volatile))


def diag_now():
    """The node's newest /diagnostics key/values, published after now."""
    t = time.time() + 1.2
    last = None
    while time.time() < t + 5.0:
        got = safe_take(diag_r, 50)
        if got and time.time() > t:
            last = got[-1]
            break
        time.sleep(0.05)
    return {kv.key: kv.value for kv in last.status[0].values} if last else {}


def n(d, k):
    return int(d.get(k, "-1"))


def dbl(x):
    return T.ParameterValue(type=3, double_value=x)


d0 = diag_now()
bare = {k: get_s if k == "get_parameters" else set_s if k == "set_parameters" else Service(k, *v)
        for k, v in SERVICES.items()}
cdds = {k: CycloneService(k, *v, guid=0x0123456789ABCDEF) for k, v in SERVICES.items()}
for form, s_ in (("bare", bare), ("cdds", cdds)):
    g = s_["get_parameters"].call(T.GetParameters_Request(names=["frame_id", "nope", "viscosity"]))
    got = [T.param_to_py(v) for v in g.values] if g else []
    check(f"{form}_get", got[:2] == ["world", None] and got[2] > 0, f"{got}")
    viscosity = got[2] if got else None
    t = s_["get_parameter_types"].call(T.GetParameterTypes_Request(names=["dt", "gravity", "adaptive", "nope"]))
    # ParameterType.msg: double 3, double[] 8, bool 1, not set 0
    check(f"{form}_get_types", t and list(t.types) == [3, 8, 1, 0], f"{t and list(t.types)}")
    lst = s_["list_parameters"].call(T.ListParameters_Request())
    check(f"{form}_list", lst and "dt" in lst.result.names and "use_sim_time" in lst.result.names,
          f"{lst and len(lst.result.names)} names")
    d = s_["describe_parameters"].call(T.DescribeParameters_Request(names=["dt", "min_particles", "scene"]))
    ds = d.descriptors if d else []
    # dt: (0, 0.1] s, min_particles: [0, 1e8], scene read-only (src/live/params.rs, PARAMS)
    check(f"{form}_describe", len(ds) == 3
          and [(r.from_value, r.to_value) for r in ds[0].floating_point_range] == [(0.0, 0.1)]
          and "(0, 0.1]" in ds[0].additional_constraints
          and [(r.from_value, r.to_value) for r in ds[1].integer_range] == [(0, 100000000)]
          and ds[2].read_only, f"{ds[:1]}")
    tt = 0.6 if form == "bare" else 0.65
    r = s_["set_parameters"].call(T.SetParameters_Request(parameters=[
        T.Parameter(name="transition_time", value=dbl(tt)),
        T.Parameter(name="viscosity", value=dbl(-3.0))]))
    res = [(x.successful, x.reason) for x in r.results] if r else None
    check(f"{form}_set", res and res[0][0] and not res[1][0] and "viscosity" in res[1][1], f"{res}")
    a = s_["set_parameters_atomically"].call(T.SetParametersAtomically_Request(parameters=[
        T.Parameter(name="viscosity", value=dbl(viscosity * 2 if viscosity else 0.05)),
        T.Parameter(name="dt", value=T.ParameterValue(type=4, string_value="fast"))]))
    check(f"{form}_atomic_refused", a and not a.result.successful and "dt" in a.result.reason,
          f"{a and a.result}")
    g = s_["get_parameters"].call(T.GetParameters_Request(names=["transition_time", "viscosity"]))
    vals = [T.param_to_py(v) for v in g.values] if g else None
    check(f"{form}_get_after_set", vals and vals[0] == tt and vals[1] == viscosity, f"{vals}")

    def event():
        for e in safe_take(events_r, 100):
            for p in e.changed_parameters:
                if e.node == f"/{NODE}" and p.name == "transition_time" and p.value.double_value == tt:
                    return e
        return None
    check(f"{form}_parameter_event", wait(event, 5.0), f"transition_time {tt}")
    z = s_["reset"].call(T.Trigger_Request())
    check(f"{form}_reset", z and z.success and "restarted" in z.message, f"{z and z.message!r}")
d1 = diag_now()
check("forms_counted", n(d1, "service_requests_cyclone_total") - n(d0, "service_requests_cyclone_total") >= 8
      and n(d1, "service_requests_fastdds_total") - n(d0, "service_requests_fastdds_total") >= 8,
      f"fastdds {n(d0, 'service_requests_fastdds_total')} -> {n(d1, 'service_requests_fastdds_total')}, "
      f"cyclone {n(d0, 'service_requests_cyclone_total')} -> {n(d1, 'service_requests_cyclone_total')}")

# 6. malformed and truncated requests: dropped, counted, nothing changed.
# Their layouts go on a third participant (the same type names again).
dp_bad = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))


def bad_type(name, tname, fields):
    import types as pytypes

    def body(ns):
        ns["__annotations__"] = {f: t for f, t, _ in fields}
        for f, _, v in fields:
            ns[f] = v
    return dataclasses.dataclass(pytypes.new_class(name, (T.IdlStruct,), {"typename": tname}, body))


GID = 0x0BADBADBADBADBAD
BAD = [
    # a header, then a sequence of 3 names with no names
    ("get_parameters", bad_type("TruncGet", T.typename_of(T.GetParameters_Request),
                                [("g", T.uint64, GID), ("s", T.int64, 1), ("count", T.uint32, 3)])),
    # a header cut short: 8 bytes, whose first 4 read as a length of 2^32-1
    ("set_parameters", bad_type("ShortSet", T.typename_of(T.SetParameters_Request),
                                [("half", T.uint64, 2**64 - 1)])),
    # a header, one parameter whose name claims 1000 bytes
    ("set_parameters_atomically", bad_type("JunkAtomic", T.typename_of(T.SetParametersAtomically_Request),
                                           [("g", T.uint64, GID), ("s", T.int64, 2), ("count", T.uint32, 1),
                                            ("name_len", T.uint32, 1000)])),
]
before = get_s.call(T.GetParameters_Request(names=["transition_time", "viscosity", "dt"]))
before = [T.param_to_py(v) for v in before.values] if before else None
d0 = diag_now()
# The writers stay alive until the node has acknowledged their samples: a
# writer deleted (rebound in a loop) before the node's reader had matched it
# takes its unacknowledged sample with it, and the drop is never counted.
bad_writers = []
for srv, typ in BAD:
    w = DataWriter(dp_bad, Topic(dp_bad, f"rq/{NODE}/{srv}Request", typ), qos=RELIABLE)
    bad_writers.append(w)
    wait(lambda: w.get_matched_subscriptions(), 10.0)
    time.sleep(0.3)
    w.write(typ())
acked = [w.wait_for_acks(duration(seconds=10)) for w in bad_writers]
check("malformed_acknowledged", all(acked), f"{acked}")


def answered():
    for m in safe_take(cdds["get_parameters"].r, 20) + safe_take(cdds["set_parameters_atomically"].r, 20):
        if m.cdds_guid == GID:
            return m
    return None


check("malformed_unanswered", not wait(answered, 2.0))
# The drops are counted as the requests arrive; the acknowledgement above
# means they have arrived, and the diagnostics publish once a second: 10 s.
d1 = diag_now()
end = time.time() + 10.0
while n(d1, "service_requests_dropped_total") - n(d0, "service_requests_dropped_total") < 3 and time.time() < end:
    d1 = diag_now()
check("malformed_counted", n(d1, "service_requests_dropped_total") - n(d0, "service_requests_dropped_total") == 3,
      f"{n(d0, 'service_requests_dropped_total')} -> {n(d1, 'service_requests_dropped_total')}")
after = get_s.call(T.GetParameters_Request(names=["transition_time", "viscosity", "dt"]))
after = [T.param_to_py(v) for v in after.values] if after else None
check("malformed_changed_nothing", before and after == before, f"{before} -> {after}")

print(f"{'OK' if not failures else 'FAILED'}: {len(failures)} failed {failures}", flush=True)
sys.exit(1 if failures else 0)
