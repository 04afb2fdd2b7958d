#!/usr/bin/env python3
"""Cost breakdown of the coupled loop per coupling interval, and the targets
of issue 18 as ratios measured in the same run (the machines are shared):

    cargo build --release
    python3 benchmarks/coupled_costs.py [STEPS_PFC] [STEPS_SUFFUSION]

1. PFC's Darcy box (scenes/pfc_box.toml), STEPS_PFC DEM steps (default
   4000: 40 intervals) in both modes: target pore-network wall time <= 1.3 x
   the conventional one (the network rebuilt on drift, as the scene says;
   also rebuilt at every re-solve, for comparison).
2. The scaled FC = 30 % suffusion scene (scenes/suffusion/fc30_scaled.toml)
   from its settled specimen: STEPS_SUFFUSION steps (default 10000) at the
   scene's schedule (forces every 20 steps, re-solve every 5 intervals) and
   at the paper's (re-solve every interval): target fluid part (porosity,
   tensors, re-solve, forces) <= 20 % of the run.
STEPS_PFC = 0 skips part 1.
Prints one JSON line per run and one with the ratios.
"""
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "seepage")
steps_pfc = sys.argv[1] if len(sys.argv) > 1 else "4000"
steps_suff = sys.argv[2] if len(sys.argv) > 2 else "10000"
FLUID = ("t_porosity_s", "t_pnm_s", "t_solve_s", "t_forces_s")


def couple(scene, steps, out, *extra):
    r = subprocess.run([BIN, "couple", scene, "--steps", steps, "--out", out, "--json", *extra],
                       check=True, capture_output=True, text=True, cwd=ROOT)
    return json.loads(r.stdout.strip().splitlines()[-1])


def report(case, s, per_interval):
    intervals = max(s["steps"] // per_interval, 1)
    fluid = sum(s[k] for k in FLUID)
    row = {"case": case, "steps": s["steps"], "particles": s["particles"], "t_wall_s": s["t_wall_s"],
           "fluid_fraction": fluid / max(fluid + s["t_dem_s"], 1e-300),
           "network_rebuilds": s["drift"]["rebuilds"]}
    for k in ("t_dem_s",) + FLUID + ("t_output_s",):
        row[k[:-2] + "_ms_per_interval"] = 1e3 * s[k] / intervals
    print(json.dumps(row))
    return row


with tempfile.TemporaryDirectory() as tmp:
    ratios = {}
    if steps_pfc != "0":
        pfc = os.path.join(ROOT, "scenes", "pfc_box.toml")
        rows = {m: report(f"pfc-{m}", couple(pfc, steps_pfc, os.path.join(tmp, m), "--mode", m), 100)
                for m in ("conventional", "pnm")}
        # The pnm mode with the network rebuilt at every re-solve instead of on drift.
        every = os.path.join(tmp, "pfc_every.toml")
        open(every, "w").write(open(pfc).read().replace('pnm_rebuild = "drift"', 'pnm_rebuild = "interval"'))
        rows["pnm-every"] = report("pfc-pnm-rebuilt-every-resolve",
                                   couple(every, steps_pfc, os.path.join(tmp, "every"), "--mode", "pnm"), 100)
        ratios = {
            "pfc_pnm_over_conventional_wall": rows["pnm"]["t_wall_s"] / rows["conventional"]["t_wall_s"],
            "pfc_pnm_rebuilt_every_resolve_over_conventional_wall":
                rows["pnm-every"]["t_wall_s"] / rows["conventional"]["t_wall_s"],
            "target_pnm_over_conventional": 1.3,
        }
    # The suffusion specimen: settled once (the scene's [settle]), then both
    # schedules start from it without settling again.
    scene = os.path.join(ROOT, "scenes", "suffusion", "fc30_scaled.toml")
    couple(scene, "0", os.path.join(tmp, "settle"))
    settled = os.path.join(tmp, "settle", "suffusion_fc30_settled.csv")
    text = open(scene).read()
    a, b = text.index("[particles]"), text.index("# Table 2's coefficients")
    text = text[:a] + ('[particles]\nkind = "file"\npath = "%s"\ndensity = 2630.0\n'
                       'container = { cylinder = { radius = 0.025, height = 0.025 } }\n\n' % settled) + text[b:]
    a, b = text.index("[settle]"), text.index("[coupling]")
    text = text[:a] + text[b:]
    scaled = os.path.join(tmp, "scaled.toml")
    open(scaled, "w").write(text)
    paper = os.path.join(tmp, "paper.toml")
    open(paper, "w").write(text.replace("solve_every = 5\npnm_every = 500", "solve_every = 1\npnm_every = 2500"))
    s1 = report("suffusion-fc30-scene-schedule", couple(scaled, steps_suff, os.path.join(tmp, "s1")), 20)
    s2 = report("suffusion-fc30-paper-schedule", couple(paper, steps_suff, os.path.join(tmp, "s2")), 20)
    print(json.dumps({
        **ratios,
        "suffusion_fluid_fraction_scene_schedule": s1["fluid_fraction"],
        "suffusion_fluid_fraction_paper_schedule": s2["fluid_fraction"],
        "target_fluid_fraction": 0.2,
    }))
