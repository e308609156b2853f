"""Trembling windows at chi = 10 in shear: reduced models, the l = 2, 4 truncation, and the noisy q_max 6 model.

Stage: a study on top of the reduced models and the spectral sweeps (run on demand; --quick is a test).

Shear (omega/s = 1) at chi = 10, excess area 0.2, 0.43 and 1.0; Lambda moves the viscosity contrast,
Lambda = (23 lambda + 32) sqrt(Delta) / (8 sqrt(30 pi)), and S = 7 pi chi / (3 sqrt(3) Delta). Two windows
per model, by two rules applied alike:

* the dynamical window (noise-free models): from the Hopf point of the psi < 0 fixed point (where the
  trembling cycle is born) to the first tumbling. The reduced models and the spectral q_max 2 model (leading
  and second order) are studies/second_order_window.py's (read from its csv files, not recomputed here). The
  l = 2, 4 truncation without odd modes (q_max 4, 14 modes: the mode set of the literature's 14-ODE model,
  derived here by the project's codegen) is computed here by the noise-free spectral sweep (attractor search):
  from the first trembling cycle to the first tumbling on the grid;
* the rule window (every model): where the experiments' rule on the inclination says TR. Reduced models: the
  rule on psi(t) over 40 tau after 200 tau (the attractor), on a grid of step 0.02 in Lambda. The l = 2, 4
  truncation: the rule on the noise-free theta (``regime_empirical``). The model with odd modes and noise
  (q_max 6, kappa 25 kT), with leading- and with second-order hydrodynamics: from where the TT time fraction
  falls through 1/2 to where the TU fraction rises through 1/2 (4 realisations x 10 flow periods per point,
  windows of one flow period).

Energy: exact geometry for every spectral run (valid at every excess area; at Delta = 0.2 and S = 212 the
cubic expansion, which the validity map trusts at moderate S, lost most realisations to the energy monitor);
the reduced models are what they are (cubic-order theories), outside that map at 0.43 and 1.0, marked there.

The published window of the literature's 14-ODE (l = 2, 4) model is not reproduced here: no copy of its
numbers could be checked. The same mode set is computed instead.

Usage::

    python studies/trembling_window.py --quick    # Delta 0.43 only, coarse grids, q_max 4 noisy (about 1 min)
    nice -n 5 python studies/trembling_window.py   # the committed results

Writes ``trembling_window.md``, ``trembling_window.csv``, ``trembling_window.png`` and the sweep files to
``--out`` (default studies/results/trembling_window).
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

import study_sweeps as ss  # noqa: E402
from harmonicvesicle.observe.section import regime_from_inclination  # noqa: E402
from harmonicvesicle.config.parameters import Lambda1, Lambda2  # noqa: E402
from harmonicvesicle.reduced import ClassifyOptions, model_parameters, solve  # noqa: E402
from harmonicvesicle.reduced.models import polar_to_sphere  # noqa: E402
from harmonicvesicle.observe.regimes import TR, TT, TU, UNDETERMINED  # noqa: E402

CHI = 10.0
# exact geometry for every spectral run: at Delta 0.2 the cubic expansion (the validity map's choice at S of
# order 10) loses most realisations to the energy monitor at S = 7 pi chi/(3 sqrt(3) Delta) = 212
ENERGY = "exact"
DELTAS = (0.2, 0.43, 1.0)
WINDOW_CSV = {0.2: "window_delta0.2.csv", 0.43: "window.csv", 1.0: "window_delta1.csv"}
STORED = HERE / "results" / "second_order_window"
REDUCED = ("ltv", "kfm", "dbpvm")
LATE = (200.0, 40.0)
NF_LAMBDAS = tuple(np.round(np.arange(1.0, 2.01, 0.1), 3))
NF_T_MAX_FACTOR = 60.0       # tau: a point not identified by then is undetermined (slow spirals near the Hopf point)
NOISY_LAMBDAS = tuple(np.round(np.arange(0.8, 3.01, 0.1), 3))
QUICK_NOISY = (0.9, 1.5, 2.3)
# the noisy q_max 6 model with leading- and second-order hydrodynamics (noise with second order: Delta 0.2-1.0 at
# q_max 6 is inside the mobility validity map); --quick runs the first only
NOISY_HYDRODYNAMICS = ("leading", "second")
# with second order the noisy window does not close on NOISY_LAMBDAS: the grid goes on in a file of its own
NOISY_EXT_LAMBDAS = tuple(np.round(np.arange(3.2, 5.01, 0.2), 3))


def contrast_of(Lam, Delta):
    return (Lam * 8 * math.sqrt(30 * math.pi) / math.sqrt(Delta) - 32) / 23


def S_of(Delta, chi=CHI):
    return 7 * math.pi * chi / (3 * math.sqrt(3) * Delta)


def reduced_rule(model: str, Delta: float, Lam: float) -> int:
    """The experiments' rule on psi(t) of a reduced model in shear at chi = 10 (the attractor window)."""
    lam = contrast_of(Lam, Delta)
    S = S_of(Delta)
    p = model_parameters(model, S, Lam, Delta, Lambda1(lam), Lambda2(lam))
    w_tau = S * Lam / 2.0                     # shear: s = omega
    dt = min(1.0, 2.0 * math.pi) / w_tau / 20.0
    skip, stat = LATE
    t = dt * np.arange(int(math.ceil((skip + stat) / dt)) + 1)
    o = ClassifyOptions()
    r = solve(p, polar_to_sphere(o.Theta0, o.psi0), t)
    if not r.success:
        return UNDETERMINED
    return int(regime_from_inclination(r.psi[t > skip + 1e-12]))


def rule_window(labels, grid) -> tuple:
    """(first Lambda not TT, first Lambda TU) on the grid: the rule's TR band is between them."""
    lo = next((x for x, c in zip(grid, labels) if c != TT), math.nan)
    hi = next((x for x, c in zip(grid, labels) if c == TU), math.nan)
    return lo, hi


def stored_windows(Delta) -> dict:
    path = STORED / WINDOW_CSV[Delta]
    out = {}
    if path.exists():
        with open(path) as fh:
            for r in csv.DictReader(fh):
                # the stored second order predates the spin (studies/spin_window.py has the windows with it)
                name = r["model"] + (", before the spin" if "second order" in r["model"] else "")
                out[name] = (float(r["hopf_Lambda"]), float(r["tumbling_Lambda"]))
    return out


def nf_sweep(Delta) -> dict:
    d = ss.sweep_dict(name=f"trembling window, l = 2, 4 noise free, Delta {Delta:g}", excess_area=Delta, S=1.0,
                      lambdas=NF_LAMBDAS, shear=True,
                      model={"q_max": 4, "noise": False, "energy": ENERGY})
    d["fixed"] = {"chi": CHI}
    d["numerics"] = {"t_max_factor": NF_T_MAX_FACTOR}
    return d


def noisy_sweep(Delta, quick, hydrodynamics="leading", lambdas=None) -> dict:
    order = "" if hydrodynamics == "leading" else f", {hydrodynamics} order"
    hydro = {} if hydrodynamics == "leading" else {"hydrodynamics": hydrodynamics}     # leading: the default
    lambdas = lambdas or (QUICK_NOISY if quick else NOISY_LAMBDAS)
    d = ss.sweep_dict(name=f"trembling window, q_max {4 if quick else 6} with noise{order}, Delta {Delta:g}",
                      excess_area=Delta, S=1.0, lambdas=lambdas, shear=True,
                      model={"q_max": 4 if quick else 6, "odd_modes": True, "out_of_plane": True, "noise": True,
                             "energy": ENERGY, **hydro},
                      ensemble=2 if quick else 4, flow_periods=4 if quick else 10)
    d["fixed"] = {"chi": CHI}
    return d


def run(quick: bool, out: str, overwrite=False, workers=2, log=None) -> dict:
    out, log = ss.start(out, log)
    t0 = time.perf_counter()
    rows = []
    deltas = (0.43,) if quick else DELTAS
    grid = np.round(np.arange(1.0, 2.4001, 0.1 if quick else 0.02), 4)
    for D in deltas:
        inside = D <= 0.2
        st = stored_windows(D)
        for m in REDUCED:
            labels = [reduced_rule(m, D, float(L)) for L in grid]
            lo, hi = rule_window(labels, grid)
            dyn = st.get(m.upper(), (math.nan, math.nan))
            rows.append({"excess_area": D, "model": m.upper(), "dyn_lo": dyn[0], "dyn_hi": dyn[1], "rule_lo": lo,
                         "rule_hi": hi, "grid_step": float(grid[1] - grid[0]), "inside_validity": inside})
        for name, (a, b) in st.items():
            if name.startswith("spectral"):
                rows.append({"excess_area": D, "model": name, "dyn_lo": a, "dyn_hi": b, "rule_lo": math.nan,
                             "rule_hi": math.nan, "grid_step": math.nan, "inside_validity": inside})
        log(f"Delta {D:g}: reduced models done ({time.perf_counter() - t0:.0f} s)")
        if not quick:         # about a minute per point at S = 100: the full mode only
            _noise_free_rows(D, out, overwrite, workers, log, rows)
        q = 4 if quick else 6
        for hydro in NOISY_HYDRODYNAMICS[:1] if quick else NOISY_HYDRODYNAMICS:
            tag = "" if hydro == "leading" else f"_{hydro}"
            ds = ss.run_sweep(noisy_sweep(D, quick, hydro), out / f"noisy_q{q}{tag}_delta{D:g}.nc",
                              overwrite=overwrite, workers=workers, log=log)
            if hydro != "leading" and not quick:
                ext = ss.run_sweep(noisy_sweep(D, quick, hydro, NOISY_EXT_LAMBDAS),
                                   out / f"noisy_q{q}{tag}_ext_delta{D:g}.nc", overwrite=overwrite, workers=workers,
                                   log=log)
                ds = _along_lambda(ds, ext)
            m = ss.noisy_metrics(ds)
            rows.append({"excess_area": D, "model": f"spectral q_max {q}, odd modes, noise"
                         + ("" if hydro == "leading" else f", {hydro} order"),
                         "dyn_lo": math.nan, "dyn_hi": math.nan, "rule_lo": m["tt_edge"], "rule_hi": m["tu_edge"],
                         "grid_step": float(ds["Lambda"].values[1] - ds["Lambda"].values[0]),
                         "inside_validity": True, "stopped": m["n_stopped"], "grid_top": float(ds["Lambda"].values[-1])})
        log(f"Delta {D:g}: spectral sweeps done ({time.perf_counter() - t0:.0f} s)")
    total = time.perf_counter() - t0
    write(out, rows, quick, total)
    return {"rows": rows, "total_s": total}


def _noise_free_rows(D, out, overwrite, workers, log, rows):
    """The l = 2, 4 truncation noise free: dynamical and rule windows on the sweep grid."""
    ds = ss.run_sweep(nf_sweep(D), out / f"nf_q4_delta{D:g}.nc", overwrite=overwrite, workers=workers,
                      log=log)
    L = ds["Lambda"].values
    dyn = ds["regime"].values
    lo = next((x for x, c in zip(L, dyn) if c == TR), math.nan)
    hi = next((x for x, c in zip(L, dyn) if c == TU), math.nan)
    rule = ds["regime_empirical"].values
    rlo, rhi = rule_window(rule, L)
    rows.append({"excess_area": D, "model": "spectral l = 2, 4 (14 modes), noise free", "dyn_lo": lo,
                 "dyn_hi": hi, "rule_lo": rlo, "rule_hi": rhi, "grid_step": float(L[1] - L[0]),
                 "inside_validity": True, "undetermined": int(np.sum(dyn == UNDETERMINED)), "grid_top": float(L[-1]),
                 "rule_lo_at_grid_start": bool(rule[0] != TT)})


def write(out, rows, quick, total):
    keys = ["excess_area", "model", "dyn_lo", "dyn_hi", "rule_lo", "rule_hi", "grid_step", "inside_validity",
            "stopped", "undetermined", "grid_top", "rule_lo_at_grid_start"]
    with open(out / "trembling_window.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    F = ss.fmt
    L = ["# Trembling windows at chi = 10, shear" + (" (quick mode)" if quick else ""), "",
         "Lambda moves the viscosity contrast. Dynamical window: Hopf point (birth of the trembling cycle) to "
         "the first tumbling (noise-free models; the reduced models' and q_max 2 rows from "
         "studies/second_order_window.py). Rule window: where the experiments' rule on the inclination says TR "
         "(reduced models: grid step 0.02 on the attractor; l = 2, 4: the noise-free theta on the sweep grid, "
         "step 0.1, so its edges are uncertain by 0.1 and '<=' marks a window already open at the grid's first "
         "point; with noise: the time fractions through 1/2, 4 realisations x 8 windows per point, uncertain by "
         "about 0.1 (lower) and 0.2 (upper edge); with second order the grid goes on from 3.2 to 5.0 at step 0.2, "
         "where the TU fraction rises slowly and scatters by up to 0.2 between points: those upper edges are "
         "uncertain by about 0.3). A row marked * is outside the validity map (a cubic-order "
         "theory above Delta 0.2).", "",
         "| Delta | model | dynamical TR window | width | rule TR window | width |", "|---:|---|---|---:|---|---:|"]
    for r in rows:
        star = "" if r["inside_validity"] or not r["model"].isupper() else " *"
        if r.get("stopped"):
            star += f" (stopped realisations: {r['stopped']})"
        if r.get("undetermined"):
            star += f" (undetermined points: {r['undetermined']})"
        dw = r["dyn_hi"] - r["dyn_lo"]
        rw = r["rule_hi"] - r["rule_lo"]
        L.append(f"| {r['excess_area']:g} | {r['model']}{star} | {_window(r['dyn_lo'], r['dyn_hi'])} | {F(dw)} | "
                 f"{'<= ' if r.get('rule_lo_at_grid_start') else ''}{_window(r['rule_lo'], r['rule_hi'], r.get('grid_top'))}"
                 f" | {'>= ' if r.get('rule_lo_at_grid_start') else ''}{F(rw)} |")
    import xarray as xr

    comp = 0.0
    for f in sorted(Path(out).glob("*.nc")):
        with xr.open_dataset(f) as ds:
            comp += float(ds.attrs.get("compute_time_s", 0.0))
    L += ["", f"The spectral sweeps took {comp:.0f} s to compute (the sum of the files' `compute_time_s`, 2 workers "
          f"on a shared {ss.cores_note()} machine); this invocation took {total:.0f} s (the reduced models' rule scans "
          "and reading the existing sweep files)."]
    (out / "trembling_window.md").write_text("\n".join(L) + "\n")
    _plot(out, rows)


def _along_lambda(a, b):
    """Two sweeps of one model on adjacent Lambda grids as one (the per-point variables; b's grid above a's)."""
    import xarray as xr

    per_point = [v for v in a.data_vars if "Lambda" in a[v].dims and v in b.data_vars]
    return xr.concat([a[per_point], b[per_point]], dim="Lambda", coords="minimal", compat="override")


def _window(lo, hi, top=None) -> str:
    """'lo-hi'; an upper edge beyond the grid reads 'lo - beyond top', a rule window not open on the grid 'TT to the
    grid's end'; no window '-'."""
    if not math.isfinite(lo):
        return f"TT to the grid's end, {top:g}" if top is not None and math.isfinite(top) else "-"
    if not math.isfinite(hi):
        return f"{lo:.3f} - beyond {top:g}" if top is not None and math.isfinite(top) else f"{lo:.3f} - ?"
    return f"{lo:.3f}-{hi:.3f}"


def _plot(out, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.45 * len(rows) + 1.5))
    y = 0
    ticks, labels = [], []
    for r in rows:
        if math.isfinite(r["dyn_lo"]) and math.isfinite(r["dyn_hi"]):
            ax.plot([r["dyn_lo"], r["dyn_hi"]], [y, y], "-", lw=6, color="C0", alpha=0.7)
        if math.isfinite(r["rule_lo"]) and math.isfinite(r["rule_hi"]):
            ax.plot([r["rule_lo"], r["rule_hi"]], [y + 0.25, y + 0.25], "-", lw=3, color="C3")
        ticks.append(y)
        labels.append(f"Delta {r['excess_area']:g}: {r['model']}")
        y += 1
    ax.set_yticks(ticks, labels, fontsize=7)
    ax.set(xlabel="Lambda", title="TR windows at chi = 10, shear (thick: dynamical; thin red: the rule)")
    fig.tight_layout()
    fig.savefig(out / "trembling_window.png", dpi=110)
    plt.close(fig)


def main(argv=None):
    ss.study_main(__doc__, HERE / "results" / "trembling_window", run, argv)


if __name__ == "__main__":
    main()
