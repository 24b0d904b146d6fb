#!/usr/bin/env python3
"""Byte layout check of the node's messages against rosbags' ROS 2 Jazzy
definitions (and cyclonedds-python). No network.

  adaptive_sph_node --dump-cdr DIR && python layout_check.py DIR
"""
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

import ros_types as T

root = Path(__file__).resolve().parents[2]
d = Path(sys.argv[1])
ts = get_typestore(Stores.ROS2_JAZZY)
# our interface, straight from msg/FluidState.msg
ts.register(get_types_from_msg((root / "msg" / "FluidState.msg").read_text(), "adaptive_sph/msg/FluidState"))
ts.register(get_types_from_msg((root / "msg" / "ToolState.msg").read_text(), "adaptive_sph/msg/ToolState"))
# Jazzy's store has no services: register the reply half as a message
ts.register(get_types_from_msg("bool success\nstring message", "std_srvs/msg/Trigger_Response"))

CASES = {
    "PointCloud2": ("sensor_msgs/msg/PointCloud2", T.PointCloud2),
    "UInt32": ("std_msgs/msg/UInt32", T.UInt32),
    "Float64": ("std_msgs/msg/Float64", T.Float64),
    "FluidState": ("adaptive_sph/msg/FluidState", T.FluidState),
    "DiagnosticArray": ("diagnostic_msgs/msg/DiagnosticArray", T.DiagnosticArray),
    "WrenchStamped": ("geometry_msgs/msg/WrenchStamped", T.WrenchStamped),
    "ToolState": ("adaptive_sph/msg/ToolState", T.ToolState),
    "Trigger_Response": ("std_srvs/msg/Trigger_Response", T.Trigger_Response),
}
bad = []
for name, (rtype, idl) in CASES.items():
    raw = (d / f"{name}.cdr").read_bytes()
    msg = ts.deserialize_cdr(raw, rtype)
    same_rb = bytes(ts.serialize_cdr(msg, rtype)) == raw
    same_cy = idl.deserialize(raw).serialize(use_version_2=False) == raw
    print(f"{name:18s} {len(raw):4d} B  rosbags {'same' if same_rb else 'DIFFERENT'}  "
          f"cyclonedds {'same' if same_cy else 'DIFFERENT'}")
    if not (same_rb and same_cy):
        bad.append(name)
st = ts.deserialize_cdr((d / "FluidState.cdr").read_bytes(), "adaptive_sph/msg/FluidState")
if not (st.count == 4000 and st.target_count == 3000 and st.deadline_misses == 3 and st.transition_progress == 0.25):
    bad.append("FluidState values")
ts_ = ts.deserialize_cdr((d / "ToolState.cdr").read_bytes(), "adaptive_sph/msg/ToolState")
if not (ts_.step == 12345 and ts_.pose_stamp.nanosec == 100_000_000 and ts_.saturated and ts_.model_valid
        and list(ts_.stiffness) == [-100.0, 0, 0, 0, -100.0, 0, 0, 0, -250.0] and ts_.damping[8] == -2.5
        and ts_.wrench_filtered.force.z == 2.9 and ts_.twist.angular.z == 0.5
        and (ts_.model_torque.x, ts_.model_torque.y, ts_.model_torque.z) == (0.05, -0.15, 0.25)
        and list(ts_.torque_stiffness) == [1.0, -2.0, 3.0, -4.0, 5.0, -6.0, 7.0, -8.0, 9.0]
        and list(ts_.torque_damping) == [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, -0.09]):
    bad.append("ToolState values")
cy = T.ToolState.deserialize((d / "ToolState.cdr").read_bytes())
if not ((cy.model_torque.x, cy.model_torque.z) == (0.05, 0.25) and list(cy.torque_stiffness)[8] == 9.0
        and list(cy.torque_damping)[8] == -0.09 and cy.model_valid):
    bad.append("ToolState values (cyclonedds)")
pc = ts.deserialize_cdr((d / "PointCloud2.cdr").read_bytes(), "sensor_msgs/msg/PointCloud2")
if [f.name for f in pc.fields] != ["x", "y", "z", "speed", "density"] or pc.point_step != 20:
    bad.append("PointCloud2 fields")
print("OK" if not bad else f"FAILED: {bad}")
sys.exit(1 if bad else 0)
