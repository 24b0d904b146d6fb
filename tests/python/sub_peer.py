#!/usr/bin/env python3
"""A plain subscriber of adaptive_sph_node (Cyclone DDS, loopback only), used
by tests/ros_faults.rs as the subscriber that vanishes (it is killed with
SIGKILL, so it sends no goodbye) and comes back. Subscribes reliable to
~/particles, ~/state and /diagnostics and prints, every 0.25 s, one line
`clouds=N states=M diags=K` with the totals received so far. Runs until killed.
"""
import os
import time

import lo_only  # noqa: E402,F401  (loopback only; before cyclonedds)

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import ros_types as T  # noqa: E402

NODE = os.environ.get("SPH_NODE", "adaptive_sph")
RELIABLE = Qos(Policy.Reliability.Reliable(duration(milliseconds=200)), Policy.History.KeepLast(10),
               Policy.Durability.Volatile)
dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
cloud_r = DataReader(dp, Topic(dp, f"rt/{NODE}/particles", T.PointCloud2), qos=RELIABLE)
state_r = DataReader(dp, Topic(dp, f"rt/{NODE}/state", T.FluidState), qos=RELIABLE)
diag_r = DataReader(dp, Topic(dp, "rt/diagnostics", T.DiagnosticArray), qos=RELIABLE)
n = {"clouds": 0, "states": 0, "diags": 0}
next_print = time.time()
while True:
    n["clouds"] += len(cloud_r.take(N=100))
    n["states"] += len(state_r.take(N=100))
    n["diags"] += len(diag_r.take(N=100))
    if time.time() >= next_print:
        next_print += 0.25
        print(f"clouds={n['clouds']} states={n['states']} diags={n['diags']}", flush=True)
    time.sleep(0.01)
