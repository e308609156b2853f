"""The tumbling period of exact hydrodynamics against the spectral model's leading and second orders, noise free,
by the same scene and the same rule: the exact reference of the findings' "TU periods -> 2 pi/omega" row.

At each Lambda of a four-roll-mill grid at fixed S the three scenes of :mod:`exact_tt_edge` (they differ in
model.hydrodynamics alone; Delta, lambda 1, kappa 25 kT, r0 10 um, q_max, noise free, exact geometry, the prolate
start along x, one segment of --t-kappa t_kappa) are run (or their files in studies/results/exact_edges/runs/
reused: the same names as exact_tt_edge's) and, where a run tumbles, its period is read two ways:

* rule: the run's own analysis (the file's ``period``: one revolution of the major axis from the winding of theta,
  2 x the analysed duration / the half turns; the first 20 % of the segment left out), the same rule the noisy
  studies quote;
* slope: an independent estimate from the same theta(t): the least-squares slope of the unwrapped 2 theta over
  the analysed part, period = 4 pi / |slope| (a mean rotation rate rather than a count of turns).

Each is divided by the flow period 2 pi/omega of the segment (omega from the file's
``segment_vorticity_per_s``). The number of revolutions analysed is given with each ratio; a run with fewer than
4 samples per half turn of the axis is marked undersampled instead (the records are --step-tk t_kappa apart). The
exact runs step at the sample interval (first order in time), so a tumbling period, unlike a steady TT shape,
depends on --step-tk: rerun with a smaller step (and a shorter --t-kappa, the same number of steps) to see by how
much; runs of another --t-kappa or --step-tk are other files.

    python studies/exact_tu_period.py [--delta 0.64] [--S 10] [--lambdas 1.7 1.8 1.9 2.0 2.2 3.0 4.0] [--q-max 4]

writes studies/results/exact_edges/NAME.md and NAME.csv (default NAME exact_tu_period_d<Delta>_S<S>; the csv's
first line is the command).

    python studies/exact_tu_period.py --summary

reads every exact_tu_period_*.csv there and writes exact_tu_period_summary.md: per (S, Lambda) the exact ratio at
each step, its first-order extrapolation to a zero step from the two finest (2 P(dt) - P(2 dt), with the last
change as its uncertainty) and the leading and second orders' ratios (their own accuracy-chosen steps; the mean
over the files of each run length, which agree to 0.001-0.006 where the length is the same).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

import exact_tt_edge as ete
import study_sweeps as ss

ANALYSED_FROM = 0.2         # the run analysis leaves out the first 20 % of a segment
# theta is pi-periodic: its winding is read only when a half turn of the axis spans several samples (at fewer the
# unwrap and the rule alias); such a cell says "undersampled" and the sample interval (--step-tk) must shrink
MIN_SAMPLES_PER_HALF_TURN = 4.0


def periods_of(path: Path) -> dict:
    """The regime, the rule's and the slope's periods over 2 pi/omega, and the revolutions analysed, of one run."""
    import xarray as xr

    with xr.open_dataset(path) as ds:
        regime = int(ds["regime"].values.ravel()[0])
        omega = float(ds["segment_vorticity_per_s"].values.ravel()[0])
        t0 = float(ds["segment_start_s"].values.ravel()[0])
        t1 = float(ds["segment_end_s"].values.ravel()[0])
        T = 2.0 * math.pi / abs(omega)
        rule = float(ds["period"].values.ravel()[0])
        t = ds["time"].values
        th = ds["theta"].values.reshape(-1, t.size)[0]
    keep = (t >= t0 + ANALYSED_FROM * (t1 - t0)) & np.isfinite(th)
    slope = math.nan
    if regime == 2 and keep.sum() > 3:
        phase = np.unwrap(2.0 * th[keep])
        rate = np.polyfit(t[keep], phase, 1)[0]
        slope = 4.0 * math.pi / abs(rate) if rate != 0 else math.nan
    analysed = (1.0 - ANALYSED_FROM) * (t1 - t0)
    dt = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    return {"regime": regime, "flow_period_s": T, "rule_ratio": rule / T if regime == 2 else math.nan,
            "slope_ratio": slope / T, "revolutions": analysed / rule if regime == 2 and rule > 0 else math.nan,
            "samples_per_half_turn": 0.5 * rule / dt if regime == 2 and rule > 0 else math.nan}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--delta", type=float, default=0.64)
    ap.add_argument("--S", type=float, default=10.0)
    ap.add_argument("--lambdas", type=float, nargs="+", default=[1.7, 1.8, 1.9, 2.0, 2.2, 3.0, 4.0])
    ap.add_argument("--q-max", type=int, default=4)
    ap.add_argument("--t-kappa", type=float, default=15.0, help="length of each run (t_kappa)")
    ap.add_argument("--tolerance", type=float, default=1e-2, help="model.stokes_tolerance of the exact runs")
    ap.add_argument("--step-tk", type=float, default=0.1, help="the exact runs' step and every run's sample interval")
    ap.add_argument("--orders", nargs="+", default=list(ete.ORDERS), choices=ete.ORDERS)
    ap.add_argument("--name", default=None)
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--out", default=str(ete.OUT))
    ap.add_argument("--summary", action="store_true",
                    help="only the step series of the committed runs: exact_tu_period_summary.md")
    return ap


def main(argv=None):
    a = parser().parse_args(argv)
    if a.summary:
        print(summary(Path(a.out)))
        return
    command = "python studies/exact_tu_period.py " + " ".join(sys.argv[1:] if argv is None else argv)
    name = a.name or f"exact_tu_period_d{a.delta:g}_S{a.S:g}"
    rows = []
    for Lam in sorted(a.lambdas):
        for h in a.orders:
            # runs at another step are other files (exact_tt_edge's --run-tag dt<step>)
            run = ete.run_name(a.delta, a.S, f"L{Lam:g}", a.q_max, h, a.tolerance, a.t_kappa,
                               run_tag="" if a.step_tk == 0.1 else f"dt{a.step_tk:g}")
            d = ete.scene_dict(a.delta, a.S, Lam, a.q_max, h, a.t_kappa, a.tolerance, a.step_tk, run)
            path = ete.OUT / "runs" / (run + ".nc")
            try:
                r = ete.run_point(d, path, a.overwrite)
                r.update(periods_of(path))
            except Exception as exc:           # a failed run is a result, not the study's end
                r = {"regime": -2, "hydrodynamics_attr": f"failed: {type(exc).__name__}: {exc}".splitlines()[0][:300],
                     "rule_ratio": math.nan, "slope_ratio": math.nan, "revolutions": math.nan,
                     "samples_per_half_turn": math.nan, "wall_s": math.nan}
            rows.append({"delta": a.delta, "S": a.S, "Lambda": round(Lam, 6), "q_max": a.q_max, "hydrodynamics": h,
                         "regime": r["regime"], "rule_ratio": r["rule_ratio"], "slope_ratio": r["slope_ratio"],
                         "revolutions": r["revolutions"], "samples_per_half_turn": r["samples_per_half_turn"],
                         "hydrodynamics_attr": r.get("hydrodynamics_attr", ""),
                         "wall_s": r.get("wall_s", math.nan)})
            print(json.dumps(rows[-1]), flush=True)
    write(rows, a, name, command)


def step_series(folder: Path) -> dict:
    """(S, Lambda) -> {"exact": {step_tk: rule ratio}, "leading": [(t_kappa, ratio)], "second": [...]} from the
    csvs in folder, and under "commands" each file's (name, command); a file's step and run length are its
    command line read by this script's own parser (its defaults where the line gives none)."""
    out = {"commands": []}
    for f in sorted(folder.glob("exact_tu_period_*.csv")):
        cmd, rows = ss.commented_csv(f)
        out["commands"].append((f.name, cmd))
        given = parser().parse_args(cmd.split()[2:])
        step, length = given.step_tk, given.t_kappa
        for r in rows:
            if int(r["regime"]) != 2 or not float(r["samples_per_half_turn"]) >= MIN_SAMPLES_PER_HALF_TURN:
                continue
            key = (float(r["S"]), float(r["Lambda"]))
            cell = out.setdefault(key, {"exact": {}, "leading": [], "second": []})
            if r["hydrodynamics"] == "exact":
                cell["exact"][step] = float(r["rule_ratio"])
            else:
                cell[r["hydrodynamics"]].append((length, float(r["rule_ratio"])))
    return out


def extrapolated(exact: dict) -> tuple:
    """First order in the step: from the two finest steps dt < dt2, P0 = P(dt) + (P(dt) - P(dt2)) dt/(dt2 - dt),
    with |P0 - P(dt)| as its uncertainty; NaN with fewer than two steps."""
    steps = sorted(exact)
    if len(steps) < 2:
        return math.nan, math.nan
    dt, dt2 = steps[0], steps[1]
    p0 = exact[dt] + (exact[dt] - exact[dt2]) * dt / (dt2 - dt)
    return p0, abs(p0 - exact[dt])


def summary(folder: Path) -> str:
    """Write exact_tu_period_summary.md in folder (from its csvs) and return its text."""
    text = render_summary(folder)
    (folder / "exact_tu_period_summary.md").write_text(text)
    return text


def render_summary(folder: Path) -> str:
    series = step_series(folder)
    lines = ["`python studies/exact_tu_period.py --summary`", "",
             "# The tumbling period of exact hydrodynamics: the step series", "",
             "TU period over 2 pi/omega by the run's rule (Delta 0.64, mill, lambda 1, q_max 4, noise free, exact "
             "geometry), from every `exact_tu_period_*.csv` here. The exact runs step at the sample interval "
             "(first order in time): their ratio at each step (t_kappa), and the first-order extrapolation to "
             "a zero step from the two finest (uncertainty: its distance from the finest). The spectral orders "
             "choose their own steps; their ratios are the mean over the files of each run length (spread in "
             "round brackets, the run length in square brackets: a deterministic run may settle elsewhere later).", "",
             "| S | Lambda | exact at step (t_kappa): ratio | exact, step -> 0 | leading | second |",
             "|---:|---:|---|---:|---:|---:|"]
    commands = series.pop("commands")
    for (S, L), c in sorted(series.items()):
        ex = ", ".join(f"{dt:g}: {v:.4f}" for dt, v in sorted(c["exact"].items(), reverse=True))
        p0, u = extrapolated(c["exact"])

        def mean(v):            # per run length: a deterministic run of another length may end elsewhere
            by = {}
            for length, x in v:
                by.setdefault(length, []).append(x)
            return "-" if not v else ", ".join(
                f"{np.mean(x):.4f}" + (f" ({np.ptp(x):.4f})" if len(x) > 1 else "") + f" [{length:g} t_kappa]"
                for length, x in sorted(by.items()))
        lines.append(f"| {S:g} | {L:g} | {ex or '-'} | {'-' if not math.isfinite(p0) else f'{p0:.3f} +- {u:.3f}'} "
                     f"| {mean(c['leading'])} | {mean(c['second'])} |")
    lines += ["", "The runs, one command per file:", ""]
    lines += [f"* `{cmd}` ({name})" for name, cmd in commands]
    return "\n".join(lines) + "\n"


def write(rows, a, name, command):
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ss.write_commented_csv(out / (name + ".csv"), rows, command)
    lines = ["# The tumbling period: exact hydrodynamics against the leading and second orders", "",
             f"Written by `{command}` (protocol in the script's docstring): Delta {a.delta:g}, S {a.S:g}, mill, "
             f"lambda 1, q_max {a.q_max}, noise free, exact geometry, {a.t_kappa:g} t_kappa per run. Each cell: the "
             "run's regime and, in TU, its period over 2 pi/omega by the run's rule / by the slope of the unwrapped "
             "2 theta, and the revolutions analysed.", "",
             "| Lambda | " + " | ".join(a.orders) + " |", "|---|" + "---|" * len(a.orders)]
    for L in sorted({r["Lambda"] for r in rows}):
        cells = []
        for h in a.orders:
            r = next(x for x in rows if x["Lambda"] == L and x["hydrodynamics"] == h)
            c = ete.REGIME_NAMES.get(r["regime"], str(r["regime"]))
            if r["regime"] == 2 and r["samples_per_half_turn"] < MIN_SAMPLES_PER_HALF_TURN:
                c += f" undersampled ({r['samples_per_half_turn']:.1f} samples per half turn)"
            elif r["regime"] == 2:
                c += f" {r['rule_ratio']:.3f} / {r['slope_ratio']:.3f} ({r['revolutions']:.1f} rev.)"
            cells.append(c)
        lines.append(f"| {L:g} | " + " | ".join(cells) + " |")
    both = [(r["rule_ratio"], r["slope_ratio"]) for r in rows
            if r["regime"] == 2 and r["samples_per_half_turn"] >= MIN_SAMPLES_PER_HALF_TURN]
    if both:
        dev = max(abs(x - y) for x, y in both)
        lines += ["", f"The two readings differ by at most {dev:.4f} over the {len(both)} tumbling runs."]
    failed = [x for x in rows if x["regime"] == -2]
    if failed:
        lines += ["", "Failed runs: " + "; ".join(f"Lambda {x['Lambda']:g} {x['hydrodynamics']}: "
                                                  f"{x['hydrodynamics_attr']}" for x in failed)]
    with open(out / (name + ".md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
