"""The noise-free transient into trembling after an abrupt change of the flow: exact hydrodynamics against the
spectral model's leading and second orders, by the same scene and the same settling rules.

The scene is study 5's forward switch (studies/transients.py) at q_max 4: Delta 0.64, lambda 1, r0 10 um,
kappa 25 kT, eta 10 mPa s, 295 K, the four-roll mill at S = 30, a tank-treading segment (Lambda 0.7) of
--tt-periods flow periods from the prolate start, then trembling (Lambda 1.45) for --tr-periods periods of its
own flow; noise free, exact geometry, one realisation. Three scenes differ in model.hydrodynamics alone
("leading", "second", "exact"); the exact one steps by accuracy (model.stokes_time_tolerance = --time-tolerance,
time order 2: a transient is a dynamic quantity, and the first-order step moved the exact TU edge by 0.3 in
Lambda), its grid chosen by model.stokes_tolerance = --tolerance. Each run's theta over the trembling segment is
read by study 5's rules (``transients.settling_times``: rule A, the start of the first one-period window from
which on every window gets the segment's final regime; the first entry and the flicker; rule B, the band rule),
in flow periods P = 2 pi/omega of the new flow; the tank-treading segment's own final regime says whether the
switch started from TT.

    python studies/exact_transient.py [--tt-periods 3] [--tr-periods 12] [--time-tolerance 1e-3]

writes studies/results/exact_edges/switch_transient.md and .csv (the csv's first line is the command); the runs'
files go to studies/results/exact_edges/runs/ (not committed; a finished file is reused, --overwrite reruns).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import exact_tt_edge as ete  # noqa: E402
import transients as tr  # noqa: E402
from study_sweeps import write_commented_csv  # noqa: E402

OUT = ete.OUT
ORDERS = ete.ORDERS
S = tr.S_SWITCH
Q_MAX = 4


def scene_dict(hydro: str, tt_periods: float, tr_periods: float, sample_s: float, tolerance: float,
               time_tolerance: float, name: str) -> dict:
    """The switch TT (Lambda 0.7) -> TR (Lambda 1.45) at S 30 for one hydrodynamic order; segments of whole
    samples."""
    def dur(label, periods):
        return float(max(2, round(periods * tr.flow_period(S, tr.LAMBDA_OF[label]) / sample_s)) * sample_s)

    model = {"q_max": Q_MAX, "noise": False, "hydrodynamics": hydro, "energy": "exact"}
    if hydro == "exact":
        model.update(stokes_tolerance=tolerance, stokes_time_order=2, stokes_time_tolerance=time_tolerance)
    return {"name": name,
            "vesicle": {"radius_um": tr.RADIUS_UM, "excess_area": tr.EXCESS_AREA,
                        "viscosity_contrast": tr.VISCOSITY_CONTRAST, "bending_rigidity_kT": tr.KAPPA_KT},
            "medium": {"viscosity_mPa_s": tr.ETA_MPA_S, "temperature_K": tr.TEMPERATURE_K},
            "flow": [{"duration_s": dur("TT", tt_periods), "S": S, "Lambda": tr.LAMBDA_OF["TT"], "label": "TT"},
                     {"duration_s": dur("TR", tr_periods), "S": S, "Lambda": tr.LAMBDA_OF["TR"], "label": "TR"}],
            "model": model, "run": {"sample_interval_s": sample_s, "chunk_samples": 20},
            "output": {"path": name + ".nc"}}


def run_name(hydro, tt_periods, tr_periods, sample_s, tolerance, time_tolerance) -> str:
    tag = f"_tol{tolerance:g}_dt-tol{time_tolerance:g}" if hydro == "exact" else ""
    return f"transient_TT{tt_periods:g}_TR{tr_periods:g}_dt{sample_s:g}_q{Q_MAX}_{hydro}" + tag


def settle(path: Path, d: dict) -> dict:
    """Study 5's settling numbers of the trembling segment of a run file, in flow periods of the new flow."""
    import xarray as xr

    dt = float(d["run"]["sample_interval_s"])
    t_tt = d["flow"][0]["duration_s"]
    P = tr.flow_period(S, tr.LAMBDA_OF["TR"])
    with xr.open_dataset(path) as ds:
        t, th = ds["time"].values, ds["theta"].values[0]
    before, after = th[t <= t_tt + 1e-9 * dt], th[t > t_tt + 1e-9 * dt]
    st = tr.settling_times(after, dt, P)
    return {"tt_final": tr.NAMES[tr.final_regime(before)], "tr_final": tr.NAMES[st["final"]],
            "settle_P": st["settle"] / P, "first_P": st["first"] / P, "flicker": st["flicker"],
            "band_P": st["band"] / P, "theta_rms_late": float(np.std(after[after.size // 2:])),
            "segment_P": after.size * dt / P}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tt-periods", type=float, default=3.0, help="flow periods of the tank-treading segment")
    ap.add_argument("--tr-periods", type=float, default=12.0, help="flow periods of the trembling segment")
    ap.add_argument("--sample-s", type=float, default=2.0, help="sample interval (s)")
    ap.add_argument("--tolerance", type=float, default=1e-2, help="model.stokes_tolerance of the exact run")
    ap.add_argument("--time-tolerance", type=float, default=1e-3, help="model.stokes_time_tolerance of the exact run")
    ap.add_argument("--orders", nargs="+", default=list(ORDERS), choices=ORDERS)
    ap.add_argument("--name", default="switch_transient")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    command = " ".join(["python studies/exact_transient.py", *(sys.argv[1:] if argv is None else argv)])
    rows = []
    for h in a.orders:
        name = run_name(h, a.tt_periods, a.tr_periods, a.sample_s, a.tolerance, a.time_tolerance)
        d = scene_dict(h, a.tt_periods, a.tr_periods, a.sample_s, a.tolerance, a.time_tolerance, name)
        path = OUT / "runs" / (name + ".nc")
        r = ete.run_point(d, path, a.overwrite)         # its wall_s: NaN for a reused file
        rows.append({"hydrodynamics": h, **settle(path, d), "hydrodynamics_attr": r["hydrodynamics_attr"],
                     "wall_s": r["wall_s"]})
        print(rows[-1], flush=True)
    write(rows, a, command)


def write(rows, a, command):
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_commented_csv(out / (a.name + ".csv"), rows, command)
    P = tr.flow_period(S, tr.LAMBDA_OF["TR"])
    lines = ["# The noise-free transient into trembling: exact hydrodynamics against the two orders", "",
             f"Written by `{command}` (protocol in the script's docstring): Delta {tr.EXCESS_AREA:g}, mill at S "
             f"{S:g}, q_max {Q_MAX}, noise free, exact geometry; TT (Lambda {tr.LAMBDA_OF['TT']:g}) for "
             f"{a.tt_periods:g} flow periods, then TR (Lambda {tr.LAMBDA_OF['TR']:g}, P = 2 pi/omega = {P:.1f} s) "
             f"for {a.tr_periods:g}; samples every {a.sample_s:g} s. Times in P of the trembling flow.", "",
             "| order | TT segment's regime | TR segment's final regime | rule A (P) | first entry (P) | flicker | "
             "rule B (P) | late theta rms (rad) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['hydrodynamics']} | {r['tt_final']} | {r['tr_final']} | {r['settle_P']:.2f} | "
                     f"{r['first_P']:.2f} | {r['flicker']:.2f} | {r['band_P']:.2f} | {r['theta_rms_late']:.3f} |")
    lines += ["", "Runs: " + "; ".join(f"{r['hydrodynamics']}: {r['hydrodynamics_attr']}" for r in rows), ""]
    (out / (a.name + ".md")).write_text("\n".join(lines))


if __name__ == "__main__":
    main()
