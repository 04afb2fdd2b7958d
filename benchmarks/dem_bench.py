#!/usr/bin/env python3
"""DEM engine speed: microseconds of CPU per particle-step, same machine.

    cargo build --release
    python3 benchmarks/dem_bench.py [BED]   # BED defaults to ../shared/data/dem-bed-10k-settled.xyzr

1. The 10k settled bed with its reference model (shared/data/README.md:
   linear spring-dashpot with tangential history, kn = 2e4 N/m, dt = 2e-5 s),
   5000 steps on 1 and on 2 threads (`seepage bench dem`). Reference figures on
   this machine kind (1 worker): LAMMPS 0.22 us, LIGGGHTS 0.29-0.32, YADE 1.31.
2. About 30 000 particles of a gap-graded mixture (benchmarks/specimen_30k.toml,
   size ratio ~5), poured and settled (`seepage settle`, 2 threads), then
   continued for 0.01 s on 1 thread from the checkpoint (`--resume`); the cost
   of the last chunk of each.
Prints one JSON line per measurement.
"""
import json
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
bed = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "..", "shared", "data", "dem-bed-10k-settled.xyzr")

for threads in (1, 2):
    out = subprocess.run([BIN, "bench", "dem", "--bed", bed, "--steps", "5000", "--threads", str(threads), "--json"],
                         check=True, capture_output=True, text=True).stdout
    print(json.dumps({"case": "bed-10k", **json.loads(out)}))

scene = os.path.join(ROOT, "benchmarks", "specimen_30k.toml")
summary = os.path.join(ROOT, "benchmarks", "out", "specimen_30k.json")
subprocess.run([BIN, "settle", scene], check=True, cwd=ROOT, capture_output=True)
s = json.load(open(summary))
print(json.dumps({"case": "gap-graded-30k settle", **{k: s[k] for k in (
    "particles", "time", "steps", "dt", "coordination_number", "kinetic_energy",
    "us_per_particle_step_cpu", "us_per_particle_step_wall", "threads")}}))
# One more short stretch on one thread, resumed from the checkpoint.
text = open(scene).read()
longer = re.sub(r"duration = [0-9.]+", "duration = 0.26", text).replace("chunk = 0.05", "chunk = 0.01")
tmp = os.path.join(ROOT, "benchmarks", "out", "specimen_30k_more.toml")
open(tmp, "w").write(longer)
subprocess.run([BIN, "settle", tmp, "--resume", "--out", os.path.join(ROOT, "benchmarks", "out")], check=True,
               cwd=ROOT, capture_output=True, env={**os.environ, "RAYON_NUM_THREADS": "1"})
s = json.load(open(summary))
print(json.dumps({"case": "gap-graded-30k 1 thread", **{k: s[k] for k in (
    "particles", "time", "coordination_number", "us_per_particle_step_cpu", "us_per_particle_step_wall", "threads")}}))
