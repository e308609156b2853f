"""What each effect of a scene adds and what it costs (run on demand).

Runs the default scene (harmonicvesicle.config.scene.default_scene) with one effect changed at a time and
prints a markdown table: truncation (modes), integrator, wall time of the run (kernel compiled and
cached beforehand; the first run of a new truncation adds its derivation and compilation, a few
seconds, once).

Usage: python benchmarks/effects_cost.py [--out benchmarks/results/effects_cost.md]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from harmonicvesicle.runtime import RunFailedError, make_plan, run_scene
from harmonicvesicle.config.scene import default_scene, with_output


def variants():
    s = default_scene()
    m = s.model
    yield "default (noise, odd modes, out of plane, q_max = 8)", s
    yield "no odd modes", replace(s, model=replace(m, odd_modes=False))
    yield "no noise (deterministic; even, z-symmetric modes only)", replace(s, model=replace(m, noise=False))
    yield "q_max = 6", replace(s, model=replace(m, q_max=6))
    yield "q_max = 10", replace(s, model=replace(m, q_max=10))
    yield "ensemble 8 (instead of 2)", replace(s, run=replace(s.run, ensemble=8))
    warn = replace(s.run, energy_error_action="warn")       # report the expansion's error, do not stop
    yield "expanded cubic energy (instead of exact geometry)", replace(s, model=replace(m, energy="expanded"), run=warn)
    yield "expanded quartic energy (q_max = 6)", replace(s, model=replace(m, q_max=6, energy_order=4,
                                                                          energy="expanded"), run=warn)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/results/effects_cost.md")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for label, sc in variants():
            sc = with_output(sc, os.path.join(d, "x.nc"))
            plan = make_plan(sc)                     # derive/compile once, not timed
            outcome = ""
            try:
                run_scene(replace(sc, flow=sc.flow[:1], run=replace(sc.run, chunk_samples=50)),
                          overwrite=True)   # warm the integrator
                t0 = time.perf_counter()
                run_scene(sc, overwrite=True)
            except RunFailedError as exc:
                outcome = f"failed: {str(exc).split(' (')[0]}"
            wall = time.perf_counter() - t0 if not outcome else float("nan")
            key = sc.truncation()
            steps = ", ".join("adaptive" if h != h else f"{h * plan.t_kappa_s:.3g}" for h in plan.steps)
            geo = plan.problem.geometry
            energy = (f"exact ({geo[0].shape[1]} x {geo[1].shape[2]})" if plan.problem.exact
                      else f"expanded, order {key.energy_order}")
            rows.append((label, plan.problem.n_modes, f"q{key.q_max} {'odd' if key.odd else 'even'} "
                         f"{'sym' if key.symmetric_only else 'all'} e{key.energy_order}", energy, plan.stepper, steps,
                         outcome or f"{wall:.2f}"))
            print(rows[-1], flush=True)
    lines = ["| scene variant | modes | truncation | energy (grid) | integrator | step per segment [s] | wall [s] |",
             "|---|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)


if __name__ == "__main__":
    main()
