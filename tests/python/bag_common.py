"""What the two bag checks share: the PASS/FAIL reporting and the typestore
of the official Jazzy definitions plus this package's messages (msg/)."""
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

ROOT = Path(__file__).resolve().parents[2]
failures = []


def check(name, ok, detail=""):
    print(f"[{'PASS' if ok else 'FAIL'}] {name} {detail}", flush=True)
    if not ok:
        failures.append(name)


def typestore():
    """Jazzy's definitions, with adaptive_sph/msg/FluidState and ToolState from msg/."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    for t in ("FluidState", "ToolState"):
        ts.register(get_types_from_msg((ROOT / f"msg/{t}.msg").read_text(), f"adaptive_sph/msg/{t}"))
    return ts
