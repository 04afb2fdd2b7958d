#!/usr/bin/env python3
"""Work-precision and scaling sweeps on FVCA6 test 1 (3D), and FVCA5 test 1
on structured triangles beside the stored PorePy / PyGeoN measurements.

    cargo build --release
    python3 benchmarks/workprecision.py [--quick] [--fvca5-only]   # CSVs into benchmarks/out/
    cargo run --release --manifest-path benchmarks/charts/Cargo.toml   # charts into docs/

Each run is one `seepage bench darcy --json` process under GNU time, so that
its peak resident memory is measured too. Times are wall-clock seconds:
t_end_to_end_s is mesh to velocities (mesh, problem set-up with the source
quadrature, solve, velocity reconstruction), t_total_s adds the error norms.
"""
import csv
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
OUT = os.path.join(ROOT, "benchmarks", "out")

# FVCA5 test 1.1 on the structured right triangles (2 n^2 cells) that the
# peers' points in benchmarks/peers/fvca5_test1.csv were measured on.
FVCA5_TRI = [
    ("fvca5-1", "rt0", "hybrid-cholesky", "tri", [64, 128, 256, 512]),
    ("fvca5-1", "mvem", "hybrid-cholesky", "tri", [64, 128, 256, 512]),
]
WORK_PRECISION = [
    ("rt0", "hybrid-cholesky", "tet", [4, 8, 16, 24]),
    ("rt0", "amg-cg", "tet", [4, 8, 16, 24]),
    ("rt0", "sparse-lu", "tet", [4, 8, 16]),
    ("mvem", "hybrid-cholesky", "hex", [8, 16, 32]),
    ("mvem", "amg-cg", "hex", [8, 16, 32, 48]),
    ("mvem", "amg-cg", "hex-kershaw", [8, 16, 32]),
    ("mvem", "hybrid-cholesky", "hex-kershaw", [8, 16, 32]),
    ("mvem", "hybrid-cholesky", "tet", [4, 8, 16]),
    ("tpfa", "hybrid-cholesky", "hex-distorted", [8, 16, 32]),
]
SCALING = [
    ("mvem", "amg-cg", "hex", [16, 32, 64, 100]),
    ("mvem", "hybrid-cholesky", "hex", [16, 32, 48]),
    ("rt0", "amg-cg", "tet", [16, 32, 48, 56]),
]
KEYS = ["case", "method", "solver", "mesh", "n", "cells", "faces", "dofs", "err_p", "err_flux", "err_vel",
        "t_mesh_s", "t_problem_s", "t_assemble_s", "t_solve_s", "t_velocities_s", "t_errors_s", "t_end_to_end_s",
        "t_total_s", "residual", "mass_balance_max", "cg_iterations",
        "peak_rss_mb"]


def run(method, solver, mesh, n, case="fvca6-1"):
    cmd = ["/usr/bin/time", "-f", "PEAK_RSS_KB %M", BIN, "bench", "darcy", "--case", case, "--mesh", mesh,
           "--n", str(n), "--method", method, "--solver", solver, "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        return {"failed": p.stderr.strip().splitlines()[0] if p.stderr.strip() else "exit %d" % p.returncode}
    r = json.loads(p.stdout)
    rss = [l for l in p.stderr.splitlines() if l.startswith("PEAK_RSS_KB")][0].split()[1]
    r["peak_rss_mb"] = int(rss) / 1024.0
    r["solver"] = solver
    r["cg_iterations"] = r["info"]["cg_iterations"]
    return r


def sweep(spec, name, quick):
    rows = []
    for entry in spec:
        case, (method, solver, mesh, ns) = ("fvca6-1", entry) if len(entry) == 4 else (entry[0], entry[1:])
        for n in (ns[:2] if quick else ns):
            r = run(method, solver, mesh, n, case)
            if "failed" in r:
                print("%s %s %s n=%d FAILED: %s" % (method, solver, mesh, n, r["failed"]), flush=True)
                continue
            rows.append(r)
            print("%s %s %s n=%d cells=%d err_p=%.3e err_flux=%.3e t=%.2f s rss=%.0f MB cg=%d" % (
                method, solver, mesh, n, r["cells"], r["err_p"], r["err_flux"], r["t_total_s"],
                r["peak_rss_mb"], r["cg_iterations"]), flush=True)
    with open(os.path.join(OUT, name), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=KEYS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def main():
    quick = "--quick" in sys.argv
    os.makedirs(OUT, exist_ok=True)
    sweep(FVCA5_TRI, "fvca5_tri.csv", quick)
    if "--fvca5-only" in sys.argv:
        return
    sweep(WORK_PRECISION, "workprecision.csv", quick)
    sweep(SCALING, "scaling.csv", quick)


if __name__ == "__main__":
    main()
