#!/usr/bin/env python3
"""Stability sweeps: anisotropy ratio 1..1e6 and coefficient jumps 1..1e6.

    cargo build --release && python3 benchmarks/stability.py

Writes benchmarks/out/stability.md (Markdown tables of errors, residuals,
mass balance and CG iterations; a refused solve is listed with its message).
"""
import json
import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
OUT = os.path.join(ROOT, "benchmarks", "out")

RATIOS = [1, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6]
SWEEPS = [
    ("anisotropy", "aniso-rot", [("tri", 64, "rt0", "hybrid-cholesky"), ("quad-distorted", 64, "mvem", "hybrid-cholesky"),
                                 ("quad-distorted", 64, "tpfa", "hybrid-cholesky")]),
    ("anisotropy", "aniso-rot-3d", [("hex", 16, "mvem", "hybrid-cholesky"), ("hex", 16, "mvem", "amg-cg"),
                                    ("tet", 12, "rt0", "amg-cg")]),
    ("jump", "layered", [("quad", 64, "mvem", "hybrid-cholesky"), ("tri", 64, "rt0", "hybrid-cholesky"),
                         ("quad", 64, "tpfa", "hybrid-cholesky"), ("quad-distorted", 64, "mvem", "amg-cg")]),
]


def run(case, mesh, n, method, solver, contrast):
    cmd = [BIN, "bench", "darcy", "--case", case, "--mesh", mesh, "--n", str(n), "--method", method,
           "--solver", solver, "--contrast", str(contrast), "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        return {"failed": p.stderr.strip()}
    return json.loads(p.stdout)


def main():
    os.makedirs(OUT, exist_ok=True)
    md = []
    for kind, case, configs in SWEEPS:
        md.append("\n### %s, %s sweep\n" % (case, kind))
        md.append("| mesh | n | method | solver | %s | err_p | err_flux | residual | mass balance | CG iterations |" % kind)
        md.append("|---|---|---|---|---|---|---|---|---|---|")
        for mesh, n, method, solver in configs:
            for c in RATIOS:
                r = run(case, mesh, n, method, solver, c)
                if "failed" in r:
                    line = "| %s | %d | %s | %s | %.0e | refused: %s |  |  |  |  |" % (
                        mesh, n, method, solver, c, r["failed"].replace("|", "/"))
                else:
                    line = "| %s | %d | %s | %s | %.0e | %.2e | %.2e | %.1e | %.1e | %d |" % (
                        mesh, n, method, solver, c, r["err_p"], r["err_flux"], r["residual"],
                        r["mass_balance_max"], r["info"]["cg_iterations"])
                md.append(line)
                print(line, flush=True)
    with open(os.path.join(OUT, "stability.md"), "w") as f:
        f.write("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
