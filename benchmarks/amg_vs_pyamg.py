#!/usr/bin/env python3
"""AMG on the 7-point Poisson matrix of an m^3 grid: seepage vs pyamg, same run.

    cargo build --release --example amg_poisson
    python3 -m pip install pyamg
    python3 benchmarks/amg_vs_pyamg.py [m]      # default m = 100 (10^6 unknowns)

Both solve A x = b to a relative residual of 1e-10 with smoothed-aggregation
AMG as the preconditioner of CG, from x = 0, with the same b. Prints one JSON
line per solver and the time ratio.
"""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pyamg
import scipy.sparse as sp

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
m = int(sys.argv[1]) if len(sys.argv) > 1 else 100


def poisson3d(m):
    e = np.ones(m)
    t = sp.diags([-e[:-1], 2 * e, -e[:-1]], [-1, 0, 1])
    i = sp.identity(m)
    return (sp.kron(sp.kron(t, i), i) + sp.kron(sp.kron(i, t), i) + sp.kron(sp.kron(i, i), t)).tocsr()


a = poisson3d(m)
n = a.shape[0]
b = 1.0 + (np.arange(n) * 7919 % 13) / 13.0
t0 = time.process_time(), time.perf_counter()
ml = pyamg.smoothed_aggregation_solver(a)
t1 = time.process_time(), time.perf_counter()
res = []
x = ml.solve(b, tol=1e-10, accel="cg", maxiter=200, residuals=res)
t2 = time.process_time(), time.perf_counter()
rel = np.linalg.norm(b - a @ x) / np.linalg.norm(b)
py = {
    "solver": "pyamg " + pyamg.__version__,
    "n": n,
    "levels": len(ml.levels),
    "operator_complexity": ml.operator_complexity(),
    "setup_s": t1[1] - t0[1],
    "solve_s": t2[1] - t1[1],
    "iterations": len(res) - 1,
    "relative_residual": rel,
}
print(json.dumps(py))
out = subprocess.run([os.path.join(ROOT, "target/release/examples/amg_poisson"), str(m)],
                     check=True, capture_output=True, text=True)
ours = json.loads(out.stdout)
ours["solver"] = "seepage"
print(json.dumps(ours))
tp = py["setup_s"] + py["solve_s"]
to = ours["setup_s"] + ours["solve_s"]
print(json.dumps({"pyamg_total_s": tp, "seepage_total_s": to, "speedup": tp / to}))
