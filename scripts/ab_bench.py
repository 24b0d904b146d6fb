#!/usr/bin/env python3
"""A/B timing of `sph` builds on a noisy machine.

usage: scripts/ab_bench.py N THREADS SCENE SPH_BINARY... [-- BENCH_ARGS...]

Runs `SPH_BINARY bench --scene SCENE --threads THREADS --json [BENCH_ARGS]`
N times for each binary, alternating between them (so load changes hit all
alike), and prints per binary the median fluid particle-steps/s over the N
runs, their min-max, the median over the runs of each run's best repeat
(`best`: interference from other tenants only ever slows a repeat down, so
this is the steadier figure on a shared machine), and the median of each
phase [ms/step]. Build the binaries from their commits first (e.g. a
`git worktree` per commit).
"""
import json, subprocess, sys, statistics as st
n, t, scene = int(sys.argv[1]), sys.argv[2], sys.argv[3]
rest = sys.argv[4:]
extra = rest[rest.index("--") + 1:] if "--" in rest else []
bins = rest[:rest.index("--")] if "--" in rest else rest
res = {b: [] for b in bins}
for k in range(n):
    for b in bins:
        out = subprocess.run([b, "bench", "--scene", scene, "--threads", t, "--json"] + extra, capture_output=True, text=True).stdout
        res[b].append(json.loads(out))
for b in bins:
    r = res[b]
    ps = st.median(x["particle_steps_per_s"] for x in r) / 1e6
    best = st.median(x["particles"] * 1e3 / x["ms_per_step_min"] for x in r) / 1e6
    ph = {k: round(st.median(x["phases_ms"][k] for x in r), 3) for k in r[0]["phases_ms"]}
    print(f"{b.split('/')[-1]:14s} {ps:.3f} M  min-max {min(x['particle_steps_per_s'] for x in r)/1e6:.2f}-{max(x['particle_steps_per_s'] for x in r)/1e6:.2f}  best {best:.3f} M  {ph}")
