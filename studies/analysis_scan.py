"""The run's analysis on a phase-diagram scan, as a physicist would use it: periods, intermittency, cost.

    python studies/analysis_scan.py [--duration 32000] [--out studies/results/analysis_scan.md]

Eight points Lambda = 0.8 .. 2.6 at S = 3, excess area 0.64 (r0 = 10 um, lambda = 1, kappa = 25 kT,
eta = 10 mPa s, 295 K: a Lambda scan at fixed excess area is a four-roll-mill scan, omega/s = 1.41 ..
4.59, not a shear scan), q_max = 6 with noise and odd modes, 4 realisations per point, one segment per
point, every default (the accuracy-chosen step, the sample interval tied to the flow, skip fraction 0.2,
windows of 2 flow periods). Per realisation: the regime, the fractions of time in TT/TR/TU from the
windows, the switches, the period with its method; for TU the period (2 x duration / turns of theta's
winding) against an independent count of the wraps of the measured theta (2 x time from the first to the
last wrap / (wraps - 1)), the significance-tested spectral estimate (halved frequency) and what the old
rule gave (Burg's highest peak of A_2, halved). Cost: plan (kernel and accuracy pilots), integration,
observation (theta, A_q of every sample), analysis, writing; the analysis and the observation as
fractions of the run. About 3 minutes on 2 cores (kernels cached).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import harmonicvesicle.solvers.registry as integ  # noqa: E402
import harmonicvesicle.runtime.loop as loop  # noqa: E402
import harmonicvesicle.runtime.run as run  # noqa: E402
from harmonicvesicle.analysis import PERIOD_METHODS, PERIOD_REASONS, summarize_stretch  # noqa: E402
from harmonicvesicle.analysis.legacy_burg import dominant_frequency  # noqa: E402  (the old rule, needs statsmodels)
from harmonicvesicle.observe.regimes import REGIME_NAMES  # noqa: E402
from harmonicvesicle.config.scene import scene_from_dict  # noqa: E402

LAMBDAS = np.linspace(0.8, 2.6, 8)


class Timers:
    def __init__(self):
        self.t = {"plan": 0.0, "integrate": 0.0, "observe": 0.0, "analyse": 0.0}
        self.in_plan = False
        self.steps = 0


def instrument(timers: Timers):
    """Wrap make_plan, the steppers, the loop's observers and the analysis of harmonicvesicle.runtime.run with
    timers."""
    orig_plan, orig_obs, orig_an = run.make_plan, loop.observe_records, run.analyse

    def make_plan(*a, **k):
        timers.in_plan = True
        t0 = time.perf_counter()
        try:
            return orig_plan(*a, **k)
        finally:
            timers.t["plan"] += time.perf_counter() - t0
            timers.in_plan = False

    def observe(*a, **k):
        t0 = time.perf_counter()
        try:
            return orig_obs(*a, **k)
        finally:
            timers.t["observe"] += time.perf_counter() - t0

    def analyse(*a, **k):
        t0 = time.perf_counter()
        try:
            return orig_an(*a, **k)
        finally:
            timers.t["analyse"] += time.perf_counter() - t0

    run.make_plan, loop.observe_records, run.analyse = make_plan, observe, analyse
    for name, st in list(integ.STEPPERS.items()):
        def advance(*a, _st=st, **k):
            t0 = time.perf_counter()
            try:
                return _st.advance(*a, **k)
            finally:
                if not timers.in_plan:
                    timers.t["integrate"] += time.perf_counter() - t0
        integ.STEPPERS[name] = integ.Stepper(**{**st.__dict__, "advance": advance})


def scene(Lam: float, duration: float, path: str):
    return scene_from_dict({
        "name": f"analysis scan Lambda = {Lam:.3f}",
        "vesicle": {"radius_um": 10.0, "excess_area": 0.64, "viscosity_contrast": 1.0, "bending_rigidity_kT": 25.0},
        "medium": {"viscosity_mPa_s": 10.0, "temperature_K": 295.0},
        "flow": [{"duration_s": duration, "S": 3.0, "Lambda": float(Lam)}],
        "model": {"q_max": 6, "odd_modes": True, "noise": True},
        "run": {"ensemble": 4, "seed": 11},
        "output": {"path": path, "q_obs": 8},
    })


def wrap_count_period(theta: np.ndarray, dt: float) -> float:
    """Independent of the unwrapping: the jumps of the measured theta by more than pi/2 between samples are
    the wraps; 2 x (time from the first to the last wrap)/(wraps - 1)."""
    d = np.diff(theta)
    idx = np.nonzero(np.abs(d) > np.pi / 2)[0]
    signs = -np.sign(d[idx])                  # a jump down is a turn up, and vice versa
    net = int(abs(signs.sum()))
    if net < 3:
        return math.nan
    main = np.sign(signs.sum())
    idx = idx[signs == main]                  # wraps in the sense of the rotation
    return 2.0 * (idx[-1] - idx[0]) * dt / (idx.size - 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=32000.0, help="segment duration [s] (default 32000)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "analysis_scan.md"))
    args = ap.parse_args(argv)
    import xarray as xr

    timers = Timers()
    instrument(timers)
    t0 = time.perf_counter()               # one-time costs (imports, compiled kernels), kept out of the table
    rng = np.random.default_rng(0)
    th = (np.arange(400) * 0.2 + 0.05 * rng.standard_normal(400) + np.pi / 2) % np.pi - np.pi / 2
    summarize_stretch(th, np.abs(1 + 0.1 * rng.standard_normal((400, 9))), 1.0, window=50.0)
    warm = time.perf_counter() - t0
    rows, cost, tu = [], [], []
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for Lam in LAMBDAS:
            for k in timers.t:
                timers.t[k] = 0.0
            sc = scene(Lam, args.duration, os.path.join(tmp, f"L{Lam:.3f}.nc"))
            t0 = time.perf_counter()
            path = run.run_scene(sc)
            wall = time.perf_counter() - t0
            with xr.open_dataset(path) as ds:
                ds = ds.load()
            dt = sc.run.sample_interval_s
            g = sc.segment_groups()[0]
            step = float(json.loads(ds.attrs["step_s"])[0])
            n_samples, n_real = ds.sizes["time"], ds.sizes["realization"]
            t = ds["time"].values
            sel = (t > g["start_s"] + sc.run.analysis_skip_fraction * (g["end_s"] - g["start_s"]) + 1e-9)
            cost.append(dict(Lam=Lam, wall=wall, step=step, dt=dt, n_samples=n_samples, n_real=n_real, **timers.t))
            for e in range(n_real):
                reg = int(ds["regime"].values[e, 0])
                fr = ds["regime_fraction"].values[e, 0]
                th = ds["theta"].values[e, sel]
                a2 = ds["A"].values[e, sel, 2]
                f_burg = dominant_frequency(a2, dt)
                burg = (2.0 if reg == 2 else 1.0) / f_burg if math.isfinite(f_burg) else math.nan
                r = dict(Lam=Lam, omega_over_s=g["vorticity_per_s"] / g["strain_rate_per_s"], e=e, regime=reg,
                         fr=fr, switches=int(ds["regime_switches"].values[e, 0]),
                         period=float(ds["period"].values[e, 0]), spread=float(ds["period_spread"].values[e, 0]),
                         method=PERIOD_METHODS[int(ds["period_method"].values[e, 0])],
                         reason=PERIOD_REASONS[int(ds["period_reason"].values[e, 0])],
                         winding=float(ds["period_winding"].values[e, 0]),
                         spectral=float(ds["period_spectral"].values[e, 0]),
                         turns=float(ds["axis_turns"].values[e, 0]), burg=burg, wraps=wrap_count_period(th, dt),
                         neg=bool(ds["steady_negative_inclination"].values[e, 0]),
                         theta_mean=float(ds["theta_mean"].values[e, 0]), theta_rms=float(ds["theta_rms"].values[e, 0]))
                rows.append(r)
                if reg == 2:
                    tu.append(r)
            print(f"Lambda {Lam:.3f}: {wall:.1f} s, regimes "
                  f"{[REGIME_NAMES[int(x)] for x in ds['regime'].values[:, 0]]}", flush=True)
    total = time.perf_counter() - t_all
    write_report(Path(args.out), rows, cost, tu, total, args.duration, warm)
    print(f"wrote {args.out} ({total:.0f} s)")


def _f(x, fmt="{:.0f}"):
    return "-" if not math.isfinite(x) else fmt.format(x)


def write_report(out: Path, rows, cost, tu, total, duration, warm=0.0):
    out.parent.mkdir(parents=True, exist_ok=True)
    dev = [abs(r["period"] / r["wraps"] - 1) for r in tu if math.isfinite(r["wraps"])]
    dev_spec = [abs(r["spectral"] / r["period"] - 1) for r in tu if math.isfinite(r["spectral"])]
    dev_burg = [abs(r["burg"] / r["period"] - 1) for r in tu if math.isfinite(r["burg"])]
    L = ["# The run's analysis on a phase-diagram scan", "",
         "`python studies/analysis_scan.py` (this file; "
         f"{total:.0f} s on this 2-core machine, shared, kernels cached). Eight points Lambda = 0.8..2.6 at "
         "S = 3, excess area 0.64 (r0 = 10 um, lambda = 1, kappa = 25 kT, eta = 10 mPa s, 295 K), q_max 6, noise, "
         f"odd modes, 4 realisations, one segment of {duration:.0f} s per point, every default (accuracy-chosen "
         "step, sample interval tied to the flow, analysis after the first 20 %, windows of 2 flow periods "
         "2 pi/omega). A Lambda scan at fixed excess area and viscosity contrast is a four-roll-mill scan: "
         "omega/s = Lambda 8 sqrt(30 pi)/((23 lambda + 32) sqrt(Delta)) runs from "
         f"{rows[0]['omega_over_s']:.2f} to {rows[-1]['omega_over_s']:.2f} (simple shear is omega/s = 1 only).", "",
         "## TU periods", "",
         "`period` in TU is one revolution of the major axis (2 pi, the experiments' halved A_2 frequency) from "
         "the winding of theta: 2 x duration / turns (turns of the axis by pi over the analysis window). "
         "Checked against an independent count of the wraps of the measured theta (jumps by more than pi/2 "
         "between samples: 2 x time from the first to the last wrap / (wraps - 1)), against the "
         "significance-tested spectral estimate (multitaper peak of theta or A_2 against the local red-noise "
         "floor, halved frequency) and against the old rule (Burg's highest peak of A_2, halved).", "",
         f"* `period` vs the wrap count: largest deviation {100 * max(dev):.2f} % over the {len(dev)} TU "
         f"realisations (target 3 %: {'met' if max(dev) < 0.03 else 'NOT met'}).",
         f"* spectral estimate vs `period`: median {100 * np.median(dev_spec):.1f} %, largest "
         f"{100 * max(dev_spec):.1f} % (the spectral peak is the rotation rate while tumbling; the winding "
         "period includes the pauses of intermittent realisations).",
         f"* the old rule vs `period`: median {100 * np.median(dev_burg):.0f} %, largest "
         f"{100 * max(dev_burg):.0f} %; {sum(d > 0.1 for d in dev_burg)} of {len(dev_burg)} off by more than "
         "10 % (red noise wins the highest Burg peak).", "",
         "| Lambda | omega/s | real. | period [s] | spread [s] | turns | wrap count [s] | dev. | spectral [s] | "
         "old Burg [s] | TT/TR/TU time | switches |",
         "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
    for r in tu:
        L.append(f"| {r['Lambda'] if 'Lambda' in r else r['Lam']:.3f} | {r['omega_over_s']:.2f} | {r['e']} | "
                 f"{_f(r['period'])} | {_f(r['spread'])} | {r['turns']:.1f} | {_f(r['wraps'])} | "
                 f"{_f(100 * (r['period'] / r['wraps'] - 1), '{:+.2f} %')} | {_f(r['spectral'])} | {_f(r['burg'])} | "
                 f"{'/'.join(_f(x, '{:.2f}') for x in r['fr'])} | {r['switches']} |")
    L += ["", "## Every point and realisation", "",
          "Regime by the rule over the whole window; `period` with how it was obtained (TU: winding; TR: "
          "spectral peak) or why it is missing; the winding period (whatever the regime; NaN below one "
          "revolution); fractions of time from the windows.", "",
          "| Lambda | real. | regime | <theta> | rms | period [s] | how / why | winding [s] | spectral [s] | "
          "TT/TR/TU time | switches |", "|---:|---:|---|---:|---:|---:|---|---:|---:|---|---:|"]
    for r in rows:
        name = REGIME_NAMES[r["regime"]] + (" (steady, negative)" if r["neg"] else "")
        how = r["method"] if r["reason"] == "measured" else r["reason"]
        L.append(f"| {r['Lam']:.3f} | {r['e']} | {name} | {r['theta_mean']:.3f} | {r['theta_rms']:.3f} | "
                 f"{_f(r['period'])} | {how} | {_f(r['winding'])} | {_f(r['spectral'])} | "
                 f"{'/'.join(_f(x, '{:.2f}') for x in r['fr'])} | {r['switches']} |")
    tot = {k: sum(c[k] for c in cost) for k in ("wall", "plan", "integrate", "observe", "analyse")}
    L += ["", "## Cost", "",
          "Wall seconds per point (`run_scene`, 4 realisations): plan (kernel load and the accuracy pilots of "
          "the step), integration, observation (theta and A_q of every sample: the equatorial section, its "
          "centroid and Fourier series), analysis (`run.analyse`: the statistics, periods, windows, ensemble "
          "summaries), the rest (writing the partial and the final file). One-time costs (imports, compiled "
          f"kernels of the analysis: {warm:.1f} s) are paid before the first point and not in the table.", "",
          "| Lambda | step [s] | sample interval [s] | samples | plan | integrate | observe | analyse | rest | "
          "total | analysis / run | observation / integration |",
          "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in cost:
        rest = c["wall"] - c["plan"] - c["integrate"] - c["observe"] - c["analyse"]
        L.append(f"| {c['Lam']:.3f} | {c['step']:.4g} | {c['dt']:g} | {c['n_samples']} | {c['plan']:.2f} | "
                 f"{c['integrate']:.2f} | {c['observe']:.2f} | {c['analyse']:.2f} | {rest:.2f} | {c['wall']:.2f} | "
                 f"{100 * c['analyse'] / c['wall']:.1f} % | {100 * c['observe'] / c['integrate']:.1f} % |")
    rest = tot["wall"] - tot["plan"] - tot["integrate"] - tot["observe"] - tot["analyse"]
    L.append(f"| all | | | | {tot['plan']:.1f} | {tot['integrate']:.1f} | {tot['observe']:.1f} | "
             f"{tot['analyse']:.1f} | {rest:.1f} | {tot['wall']:.1f} | {100 * tot['analyse'] / tot['wall']:.1f} % | "
             f"{100 * tot['observe'] / tot['integrate']:.1f} % |")
    obs_us = 1e6 * tot["observe"] / sum(c["n_samples"] * c["n_real"] for c in cost)
    step_us = 1e6 * tot["integrate"] / sum(c["n_samples"] * c["dt"] / c["step"] * c["n_real"] for c in cost)
    spp = [c["dt"] / c["step"] for c in cost]
    L += ["", f"Observation {obs_us:.0f} us per sample and realisation, integration {step_us:.0f} us per step and "
              f"realisation (exp_heun, q_max 6). At the old default sample interval, 0.1 s, the step (fitted into "
              f"the sample interval) is at most 0.1 s, so every step would be followed by an observation costing "
              f"{obs_us / step_us:.1f} steps; at the default tied to the flow ({cost[0]['dt']:g} s here, "
              f"{min(spp):.0f} to {max(spp):.0f} steps per sample) it is the fraction in the last column.", ""]
    out.write_text("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
