#!/usr/bin/env python3
"""Whole PNM pipeline (Delaunay, pores, pipes, merging, assignment, tensors)
on a packing of N spheres, wall time and peak memory.

    cargo build --release
    python3 benchmarks/pnm_pipeline.py [N]        # default N = 1_000_000

The packing: a simple cubic lattice of spacing 10 mm with every centre jittered
by up to +-0.5 mm and radii uniform in [4.0, 4.4] mm (no overlaps; porosity
~0.69), in a box of side N^(1/3) cm, cells of 4 x 4 x 4 spacings. Runs
`seepage pnm --no-network-vtu --json` (the network VTU of 10^6 particles is
~17 M cells and takes vtkio ~100 s to write) and prints its report.
"""
import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
n_target = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
m = round(n_target ** (1 / 3))
h = 0.01
out = os.path.join(ROOT, "benchmarks", "out")
os.makedirs(out, exist_ok=True)
path = os.path.join(out, f"packing_{m}.xyzr")
if not os.path.exists(path):
    rng = np.random.default_rng(1)
    g = np.arange(m)
    i, j, k = np.meshgrid(g, g, g, indexing="ij")
    c = np.column_stack([i.ravel(), j.ravel(), k.ravel()]) * h + h / 2
    c += rng.uniform(-0.05 * h, 0.05 * h, c.shape)
    r = rng.uniform(0.40 * h, 0.44 * h, len(c))
    np.savetxt(path, np.column_stack([c, r]), fmt="%.7e")
side = m * h
cells = max(1, m // 4)
cmd = [BIN, "pnm", "--particles", path, "--box", f"0,0,0,{side},{side},{side}",
       "--cells", f"{cells},{cells},{cells}", "--out", os.path.join(out, "pnm"),
       "--json", "--no-network-vtu"]
rep = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
keys = ["particles", "tetrahedra", "flat_removed", "pore_failures", "pores", "merged_c",
        "pipes_a", "pipes_b", "throats_clamped", "pipes_outside", "cells", "cells_fallback",
        "t_read_s", "t_delaunay_s", "t_total_s", "t_write_s", "peak_rss_mib"]
print(json.dumps({k: rep[k] for k in keys}))
