#!/usr/bin/env python3
"""3D Delaunay: seepage vs scipy.spatial.Delaunay (Qhull), same run, same machine.

    cargo build --release
    python3 -m pip install scipy
    python3 benchmarks/delaunay_vs_scipy.py [--max 1000000] [--scipy-lattice 40]

Random points: N uniform points in the unit cube for N = 1e4, 1e5, ... up to
--max (seepage draws its own with a fixed seed; scipy draws the same
distribution). Lattice: the simple cubic lattice with m^3 points, 8 cospherical
points per cube, where Qhull leaves zero-volume tetrahedra; seepage runs m = 100,
scipy the smaller --scipy-lattice (Qhull takes minutes at 100^3). CPU seconds
(process time) for both. Writes benchmarks/out/delaunay.csv and prints a table.
"""
import argparse
import csv
import json
import os
import subprocess
import time

import numpy as np
from scipy.spatial import Delaunay

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")

ap = argparse.ArgumentParser()
ap.add_argument("--max", type=int, default=1_000_000)
ap.add_argument("--scipy-lattice", type=int, default=40)
args = ap.parse_args()


def seepage(n, lattice):
    cmd = [BIN, "bench", "delaunay", "--points", str(n), "--json"]
    if lattice:
        cmd.append("--lattice")
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


def qhull(points):
    t0 = time.process_time()
    d = Delaunay(points)
    t = time.process_time() - t0
    p = points[d.simplices]
    vol = np.abs(np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])))
    flat = int(np.sum(vol <= 1e-12 * vol.max()))
    return {"points": len(points), "tetrahedra": len(d.simplices), "flat": flat, "t_cpu_s": t}


def lattice(m):
    g = np.arange(m, dtype=float)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


rows = []
n = 10_000
rng = np.random.default_rng(7)
while n <= args.max:
    s = seepage(n, False)
    q = qhull(rng.random((n, 3)))
    rows.append(("random", n, s, q))
    n *= 10
s = seepage(100**3, True)
q = qhull(lattice(args.scipy_lattice))
rows.append(("lattice", 100**3, s, q))

os.makedirs(os.path.join(ROOT, "benchmarks", "out"), exist_ok=True)
out = os.path.join(ROOT, "benchmarks", "out", "delaunay.csv")
with open(out, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["input", "points_seepage", "tets_seepage", "flat_seepage", "cpu_s_seepage",
                "points_scipy", "tets_scipy", "flat_scipy", "cpu_s_scipy"])
    for kind, _, s, q in rows:
        w.writerow([kind, s["points"], s["tetrahedra"], s["flat"], f"{s['t_cpu_s']:.4f}",
                    q["points"], q["tetrahedra"], q["flat"], f"{q['t_cpu_s']:.4f}"])
print(f"{'input':8} {'points':>9} {'seepage s':>10} {'flat':>5} | {'points':>9} {'scipy s':>9} {'flat':>8} | ratio")
for kind, _, s, q in rows:
    ratio = (q["t_cpu_s"] / q["points"]) / (s["t_cpu_s"] / s["points"])
    print(f"{kind:8} {s['points']:9d} {s['t_cpu_s']:10.3f} {s['flat']:5d} | {q['points']:9d} "
          f"{q['t_cpu_s']:9.3f} {q['flat']:8d} | {ratio:5.1f}x per point")
print(f"wrote {out}")
