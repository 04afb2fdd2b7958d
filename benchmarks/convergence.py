#!/usr/bin/env python3
"""Convergence tables for the Darcy catalogue.

Runs `seepage bench darcy --json` over mesh sequences, writes every run to
benchmarks/out/convergence.csv and a Markdown table with observed rates
(against h = (|Omega|/N)^(1/d)) to benchmarks/out/convergence.md.

    cargo build --release && python3 benchmarks/convergence.py [--quick]
"""
import csv
import json
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
OUT = os.path.join(ROOT, "benchmarks", "out")

SWEEPS = [
    ("fvca5-1", "tri", "rt0", [8, 16, 32, 64, 128]),
    ("fvca5-1", "tri-unstructured", "rt0", [8, 16, 32, 64, 128]),
    ("fvca5-1", "quad", "mvem", [8, 16, 32, 64, 128]),
    ("fvca5-1", "quad-perturbed", "mvem", [8, 16, 32, 64, 128]),
    ("fvca5-1", "quad-distorted", "mvem", [8, 16, 32, 64, 128]),
    ("fvca5-1", "quad-distorted", "tpfa", [8, 16, 32, 64, 128]),
    ("fvca6-1", "tet", "rt0", [4, 8, 16, 24]),
    ("fvca6-1", "tet-perturbed", "rt0", [4, 8, 16]),
    ("fvca6-1", "hex", "mvem", [4, 8, 16, 32]),
    ("fvca6-1", "hex-distorted", "mvem", [4, 8, 16, 32]),
    ("fvca6-1", "hex-kershaw", "mvem", [8, 16, 24, 32]),
    ("fvca6-1", "hex-perturbed", "mvem", [4, 8, 16, 32]),
    ("fvca6-1", "hex-distorted", "tpfa", [4, 8, 16, 32]),
    ("aniso-rot", "tri", "rt0", [16, 32, 64, 128]),
    ("aniso-rot", "quad-distorted", "mvem", [16, 32, 64, 128]),
    ("aniso-rot-3d", "hex", "mvem", [8, 16, 24]),
    ("layered", "quad", "mvem", [8, 16, 32, 64]),
    ("layered", "tri", "rt0", [8, 16, 32, 64]),
]


def run(case, mesh, method, n):
    out = subprocess.run(
        [BIN, "bench", "darcy", "--case", case, "--mesh", mesh, "--n", str(n), "--method", method, "--json"],
        check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main():
    quick = "--quick" in sys.argv
    os.makedirs(OUT, exist_ok=True)
    rows = []
    md = ["| case | mesh | method | n | cells | err_p | rate | err_flux | rate | err_vel | rate | t_total [s] |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case, mesh, method, ns in SWEEPS:
        if quick:
            ns = ns[:3]
        prev = None
        for n in ns:
            r = run(case, mesh, method, n)
            dim = 3 if case in ("fvca6-1", "aniso-rot-3d") else 2
            h = (1.0 / r["cells"]) ** (1.0 / dim)
            r["h"] = h
            rows.append(r)
            rates = ["", "", ""]
            if prev is not None:
                for i, k in enumerate(["err_p", "err_flux", "err_vel"]):
                    rates[i] = "%.2f" % (math.log(prev[k] / r[k]) / math.log(prev["h"] / h))
            md.append("| %s | %s | %s | %d | %d | %.3e | %s | %.3e | %s | %.3e | %s | %.3f |" % (
                case, mesh, method, n, r["cells"], r["err_p"], rates[0], r["err_flux"], rates[1],
                r["err_vel"], rates[2], r["t_total_s"]))
            print(md[-1], flush=True)
            prev = r
    keys = ["case", "mesh", "method", "n", "cells", "faces", "dofs", "h", "err_p", "err_flux", "err_vel",
            "t_mesh_s", "t_assemble_s", "t_solve_s", "t_total_s", "residual", "mass_balance_max"]
    with open(os.path.join(OUT, "convergence.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(OUT, "convergence.md"), "w") as f:
        f.write("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
