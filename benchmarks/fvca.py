#!/usr/bin/env python3
"""The whole FVCA5 / FVCA6 benchmark on the official meshes, regenerating docs/fvca.md.

    cargo build --release
    python3 benchmarks/fvca.py [--mesh-dir ../shared/data/fvca] [--quick]

Runs `seepage bench fvca` for every test, on every family the benchmark
assigns to it, with RT0 (simplicial families only), MVEM and TPFA (the baseline
that is known to fail on full tensors), every level in the folder. Writes one
CSV per table under benchmarks/out/fvca/ and rewrites docs/fvca.md below its marker line
(the prose above it is kept). --quick runs the first three levels only.
"""
import argparse
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
OUT = os.path.join(ROOT, "benchmarks", "out", "fvca")
DOC = os.path.join(ROOT, "docs", "fvca.md")
MARKER = "<!-- Everything below is written by benchmarks/fvca.py. -->"

# (test, families); the families are those of `FvcaTest::families`.
TESTS = [
    ("fvca5-1.1", ["mesh1", "mesh4_1", "mesh4_2"]),
    ("fvca5-1.2", ["mesh1", "mesh3"]),
    ("fvca5-2-1e5", ["mesh1"]),
    ("fvca5-2-1e6", ["mesh1"]),
    ("fvca5-3", ["mesh2"]),
    ("fvca5-4", ["mesh5", "mesh5_reg"]),
    ("fvca5-5", ["mesh2"]),
    ("fvca5-6", ["mesh6", "mesh7"]),
    ("fvca5-7", ["mesh6"]),
    ("fvca5-8", ["mesh8"]),
    ("fvca5-9", ["mesh9"]),
    ("fvca6-1", ["tet", "hexa", "dkershaw", "bls", "dbls"]),
    ("fvca6-2", ["bls", "dbls"]),
    ("fvca6-3", ["hexa"]),
    ("fvca6-5", ["hexa", "bls"]),
]
SIMPLICIAL = {"mesh1", "tet"}


def run(test, family, method, mesh_dir, quick):
    """The markdown table `seepage bench fvca` prints (CSV beside it), or the refusal."""
    cmd = [BIN, "bench", "fvca", "--test", test, "--family", family, "--method", method,
           "--mesh-dir", mesh_dir, "--csv",
           os.path.join(OUT, "%s_%s_%s.csv" % (test, family, method))]
    if quick:
        cmd += ["--levels", "1-3"]
    if test == "fvca5-4" and family == "mesh5":
        cmd += ["--reference"]
    t = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t
    if p.returncode != 0:
        msg = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else "exit %d" % p.returncode
        print("  %s %s %s: refused: %s" % (test, family, method, msg), file=sys.stderr)
        return "#### %s on %s with %s\n\nRefused: `%s`\n" % (test, family, method.upper(), msg)
    print("  %s %s %s: %.1f s" % (test, family, method, wall), file=sys.stderr)
    return p.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh-dir", default=os.path.join(ROOT, "..", "shared", "data", "fvca"))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    t0 = time.time()
    sections = []
    for test, families in TESTS:
        tables = [run(test, family, method, args.mesh_dir, args.quick)
                  for family in families
                  for method in (["rt0"] if family in SIMPLICIAL else []) + ["mvem", "tpfa"]]
        sections.append("\n### %s\n\n" % test + "\n".join(tables))
    with open(DOC) as f:
        text = f.read()
    if MARKER not in text:
        sys.exit("docs/fvca.md has no marker line: %s" % MARKER)
    head = text.split(MARKER)[0]
    body = "\n\nGenerated %s by `python3 benchmarks/fvca.py%s` in %.0f s (wall, 2 shared cores).\n" % (
        time.strftime("%Y-%m-%d"), " --quick" if args.quick else "", time.time() - t0)
    body += "".join(sections)
    with open(DOC + ".tmp", "w") as f:
        f.write(head + MARKER + body)
    os.replace(DOC + ".tmp", DOC)
    print("wrote %s" % DOC, file=sys.stderr)


if __name__ == "__main__":
    main()
