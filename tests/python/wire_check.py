"""Is the cloud encrypted on the wire? Sniffs every frame on `lo` (AF_PACKET,
needs root; run only inside `unshare -n`) while examples/security_cost runs
one mode, and looks for 64 bytes of the cloud's known float32 data.

    python3 wire_check.py BIN plain    # exit 0 when the plaintext IS seen
    python3 wire_check.py BIN secure   # exit 0 when it is NOT seen (and traffic was)
"""
import socket
import struct
import subprocess
import sys
import threading

import numpy as np

binary, mode = sys.argv[1], sys.argv[2]
# points 100..103 of examples/security_cost.rs: (4i + k) as f32 * 1e-4 as f32
pattern = b"".join(
    struct.pack("<f", np.float32(4 * i + k) * np.float32(1e-4))
    for i in range(100, 104)
    for k in range(4)
)
sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x0003))
sock.bind(("lo", 0))
sock.settimeout(0.2)
seen = {"frames": 0, "bytes": 0, "hits": 0}
done = threading.Event()


def sniff():
    while not done.is_set():
        try:
            frame = sock.recv(70000)
        except socket.timeout:
            continue
        seen["frames"] += 1
        seen["bytes"] += len(frame)
        if pattern in frame:
            seen["hits"] += 1


t = threading.Thread(target=sniff)
t.start()
run = subprocess.run(
    [binary, "--points", "1000", "--repeats", "1", "--only", mode],
    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
)
done.set()
t.join()
print(f"{mode}: {seen['frames']} frames, {seen['bytes']} bytes on lo, "
      f"{seen['hits']} with the cloud's plaintext; example exit {run.returncode}")
if run.returncode != 0:
    sys.exit(1)
if mode == "plain":
    sys.exit(0 if seen["hits"] > 0 else 1)
sys.exit(0 if seen["hits"] == 0 and seen["bytes"] > 1_000_000 else 1)
