"""The (S, Lambda) phase diagram at several excess areas, in shear and in the four-roll mill: collapse or not?

Stage: a study on top of the spectral sweeps and the reduced models (run on demand; --quick is a test).

The experiments find one diagram in (S, Lambda) for every excess area and flow type they sampled: TT below
Lambda = 1.32, TR/TU divider near Lambda = 1.32 + 0.3 S^0.35 (docs/physics.md section 5). Lambda can be
moved two ways: in simple shear (omega/s = 1) by the vesicle (here the viscosity contrast, at fixed excess
area), in a four-roll mill (lambda = 1) by omega/s. If the model's diagram is a function of (S, Lambda)
alone, the scans at one S agree whatever the excess area and the flow type.

What is computed
----------------
* The spectral model with noise, q_max 6, odd and out-of-plane modes, kappa = 25 kT, ``energy = "auto"``
  (the cubic expansion at Delta = 0.2, which the validity map trusts there; exact geometry at 0.64 and
  1.13), at S = 4.7 (the experiments' intermittent point) and 20, Lambda = 0.5..2.7 (10 points), for
  Delta = 0.2, 0.64, 1.13, in shear and in the four-roll mill: 6 sweeps. 4 realisations x 10 flow periods
  per point, the rule on windows of one flow period. Each scan's TT and TU edges by the rule of
  :mod:`studies.study_sweeps` (time fractions through 1/2).
* The committed headline diagram (studies/results/spectral_phase_diagram/spectral_phase_diagram.nc, Delta
  0.64, four-roll mill, 12 values of S, 6 realisations) read with the same rule: the distance of each
  divider from the experiments', per S.
* LTV (Delta independent, noise free) at the same S: the dynamical edges (end of TT, i.e. psi through 0, the
  first tumbling) bisected to 1e-3, and the experiments' rule on its inclination (psi) bisected likewise,
  so that its lines are drawn by both the dynamical classes and the rule the spectral model is read with.
* Collapse: per S and flow type, the spread (max - min) of the edges across the excess areas, and the
  mean absolute difference of the TU time fraction between two scans at equal (S, Lambda).

Usage::

    python studies/phase_collapse.py --quick     # q_max 4, Delta 0.2 and 1.13 in shear, S 4.7, 3 points
    nice -n 5 python studies/phase_collapse.py    # the committed results

Writes ``phase_collapse.md``, ``phase_collapse.csv``, ``phase_collapse.png`` and the sweep files
(``<scan>.nc``) to ``--out`` (default studies/results/phase_collapse); finished sweep files are reused
(``--overwrite`` recomputes).
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

import study_sweeps as ss  # noqa: E402

S_VALUES = (4.7, 20.0)
LAMBDAS = (0.5, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.3, 2.7)
DELTAS = (0.2, 0.64, 1.13)
QUICK_S = (4.7,)
QUICK_LAMBDAS = (0.5, 1.6, 2.7)
QUICK_DELTAS = (0.2, 1.13)
HEADLINE = HERE / "results" / "spectral_phase_diagram" / "spectral_phase_diagram.nc"
MODEL = {"q_max": 6, "odd_modes": True, "out_of_plane": True, "noise": True, "energy": "auto"}


def scans(quick: bool):
    out = []
    for flow in (("shear",) if quick else ("shear", "mill")):
        for d in (QUICK_DELTAS if quick else DELTAS):
            out.append((f"{flow}_delta{d:g}", flow, d))
    return out


def scan_sweep(flow: str, delta: float, quick: bool) -> dict:
    model = dict(MODEL, q_max=4) if quick else dict(MODEL)
    return ss.sweep_dict(name=f"phase collapse: {flow}, Delta = {delta:g}", excess_area=delta,
                         S=list(QUICK_S if quick else S_VALUES), lambdas=QUICK_LAMBDAS if quick else LAMBDAS,
                         model=model, shear=(flow == "shear"), ensemble=2 if quick else 4,
                         flow_periods=4 if quick else 10)


def ltv_edges(S: float, tol: float = 1e-3) -> dict:
    """LTV at S: dynamical end of TT and first tumbling; the rule's TT and TU edges (bisected)."""
    import rule_vs_rule as rvr
    from harmonicvesicle.observe.regimes import TT, TU

    grid = list(np.round(np.arange(0.8, 2.61, 0.05), 4))
    dyn, de = rvr.labels_and_edges(lambda L: rvr.reduced_dynamical("ltv", S, L), grid, tol)
    rule, re_ = rvr.labels_and_edges(lambda L: rvr.reduced_rule("ltv", S, L)[0], grid, tol)

    def first(edges, frm, to):
        """The first bisected change from a class in ``frm`` to one in ``to``."""
        for x, la, lb in edges:
            if la in frm and lb in to:
                return float(x)
        return math.nan

    others = {-1, 1, 2, 3}
    return {"dyn_tt_edge": first(de, {TT}, others), "dyn_tu_edge": first(de, {-1, 0, 1, 3}, {TU}),
            "rule_tt_edge": first(re_, {TT}, others), "rule_tu_edge": first(re_, {-1, 0, 1, 3}, {TU})}


def headline_edges(path=HEADLINE) -> list:
    import xarray as xr

    if not Path(path).exists():
        return []
    rows = []
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    for S in ds["S"].values:
        m = ss.noisy_metrics(ds, S=S)
        rows.append({"S": float(S), "tt_edge": m["tt_edge"], "tu_edge": m["tu_edge"],
                     "d_tt": m["tt_edge"] - ss.experimental_tt_edge(),
                     "d_tu": m["tu_edge"] - ss.experimental_tu_edge(float(S))})
    return rows


def run(quick: bool, out: str, overwrite=False, workers=2, log=None) -> dict:
    out, log = ss.start(out, log)
    t0 = time.perf_counter()
    res = {"scans": {}, "edges": []}
    for name, flow, d in scans(quick):
        t1 = time.perf_counter()
        ds = ss.run_sweep(scan_sweep(flow, d, quick), out / f"{name}.nc", overwrite=overwrite, workers=workers,
                          log=log)
        res["scans"][name] = (flow, d, ds)
        for S in ds["S"].values:
            m = ss.noisy_metrics(ds, S=S)
            lam = ds["viscosity_contrast"].sel(S=S).values
            res["edges"].append({"scan": name, "flow": flow, "excess_area": d, "S": float(S),
                                 "tt_edge": m["tt_edge"], "tu_edge": m["tu_edge"],
                                 "d_tt": m["tt_edge"] - ss.experimental_tt_edge(),
                                 "d_tu": m["tu_edge"] - ss.experimental_tu_edge(float(S)),
                                 "tt_intercept": m["fit"]["intercept"], "tt_slope": m["fit"]["slope"],
                                 "tt_slope_se": m["fit"]["slope_se"], "tt_points": m["tt_points"],
                                 "lambda_min": float(np.min(lam)), "lambda_max": float(np.max(lam)),
                                 "stopped": m["n_stopped"], "realizations": m["n_realizations"]})
        log(f"{name}: {time.perf_counter() - t1:.0f} s")
    res["ltv"] = {S: ltv_edges(S) for S in (QUICK_S if quick else S_VALUES)}
    res["headline"] = [] if quick else headline_edges()
    res["collapse"] = collapse(res)
    res["total_s"] = time.perf_counter() - t0
    write(out, res, quick)
    return res


def collapse(res) -> dict:
    """Per (flow, S): spread of the edges across excess areas ('>=' where an edge lies beyond the grid); per pair
    of scans on the same grid: the mean |difference| of the TU and TT time fractions over (S, Lambda)."""
    out = {"spread": [], "pairs": []}
    by = {}
    for e in res["edges"]:
        by.setdefault((e["flow"], e["S"]), []).append(e)
    top = max(float(ds["Lambda"].values[-1]) for _, _, ds in res["scans"].values())   # the grids' last Lambda
    for (flow, S), es in by.items():
        row = {"flow": flow, "S": S}
        for k in ("tt_edge", "tu_edge"):
            v = [e[k] for e in es]
            fin = [x for x in v if math.isfinite(x)]
            beyond = len(fin) < len(v)
            hi = top if beyond else (max(fin) if fin else math.nan)
            row[k] = (hi - min(fin)) if fin and len(v) > 1 else math.nan
            row[k + "_bound"] = beyond            # an edge beyond the grid: the spread is at least this
        out["spread"].append(row)
    names = list(res["scans"])
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            da, db = res["scans"][a][2], res["scans"][b][2]
            if not (np.allclose(da["S"].values, db["S"].values) and np.allclose(da["Lambda"].values,
                                                                             db["Lambda"].values)):
                continue
            fa, fb = da["time_fraction"].values, db["time_fraction"].values
            (fl_a, d_a, _), (fl_b, d_b, _) = res["scans"][a], res["scans"][b]
            out["pairs"].append({"a": a, "b": b, "same_delta": d_a == d_b, "same_flow": fl_a == fl_b,
                                 "dTU": float(np.nanmean(np.abs(fa[..., ss.TU_J] - fb[..., ss.TU_J]))),
                                 "dTT": float(np.nanmean(np.abs(fa[..., ss.TT_J] - fb[..., ss.TT_J])))})
    return out


def write(out: Path, res: dict, quick: bool):
    F = ss.fmt
    rows = res["edges"]
    with open(out / "phase_collapse.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow(r)
    L = ["# The (S, Lambda) diagram at several excess areas: collapse or not" + (" (quick mode)" if quick else ""),
         "",
         "Spectral model with noise (q_max " + ("4" if quick else "6") + ", odd modes, kappa 25 kT, energy auto), "
         "TT edge where the TT time fraction falls through 1/2, TU edge where the TU fraction rises through "
         "1/2 (linear between grid points; uncertain by about 0.1 from the grid and 4 realisations; '-': not "
         "reached on the grid, i.e. beyond its last Lambda). TT line: theta_mean fitted over the points with >= 80 % of "
         "the time in TT (slope standard error from the residuals). Shear: "
         "omega/s = 1, Lambda moved by lambda; mill: lambda = 1, Lambda moved by omega/s. The experiments: TT edge "
         "1.32 at every S, TU edge 1.32 + 0.3 S^0.35 ("
         + ", ".join(f"{ss.experimental_tu_edge(S):.2f} at S = {S:g}" for S in (QUICK_S if quick else S_VALUES)) + ").",
         "",
         "| scan | flow | Delta | S | lambda range | TT edge | TT - 1.32 | TU edge | TU - exp. | TT line (points) | stopped |",
         "|---|---|---:|---:|---|---:|---:|---:|---:|---|---:|"]
    for r in rows:
        lam = f"{r['lambda_min']:.2f}-{r['lambda_max']:.2f}" if r["flow"] == "shear" else "1"
        se = F(r["tt_slope_se"]) if math.isfinite(r["tt_slope_se"]) else "n/a"
        L.append(f"| {r['scan']} | {r['flow']} | {r['excess_area']:g} | {r['S']:g} | {lam} | {F(r['tt_edge'], '{:.2f}')} "
                 f"| {F(r['d_tt'], '{:+.2f}')} | {F(r['tu_edge'], '{:.2f}')} | {F(r['d_tu'], '{:+.2f}')} | "
                 f"{F(r['tt_intercept'])} {F(r['tt_slope'], '{:+.3f}')} Lambda (+-{se}; {r['tt_points']}) | "
                 f"{r['stopped']}/{r['realizations']} |")
    L += ["", "## LTV at the same S (noise free; dynamical classes and the rule on its inclination)", "",
          "| S | end of TT (dyn.) | first TU (dyn.) | rule TT edge | rule TU edge | exp. TU |",
          "|---:|---:|---:|---:|---:|---:|"]
    for S, e in res["ltv"].items():
        L.append(f"| {S:g} | {F(e['dyn_tt_edge'])} | {F(e['dyn_tu_edge'])} | {F(e['rule_tt_edge'])} | "
                 f"{F(e['rule_tu_edge'])} | {ss.experimental_tu_edge(S):.3f} |")
    if res["headline"]:
        L += ["", "## The headline diagram (Delta 0.64, four-roll mill, 6 realisations), per S", "",
              "| S | TT edge | TT - 1.32 | TU edge | TU - (1.32 + 0.3 S^0.35) |", "|---:|---:|---:|---:|---:|"]
        for r in res["headline"]:
            L.append(f"| {r['S']:.2f} | {F(r['tt_edge'], '{:.2f}')} | {F(r['d_tt'], '{:+.2f}')} | "
                     f"{F(r['tu_edge'], '{:.2f}')} | {F(r['d_tu'], '{:+.2f}')} |")
    c = res["collapse"]
    L += ["", "## Collapse", "", "Spread of the edges across the excess areas at one S and flow ('>=': an edge beyond "
          "the grid, counted at its last Lambda):", "", "| flow | S | TT edge spread | TU edge spread |",
          "|---|---:|---:|---:|"]
    for r in c["spread"]:
        L.append(f"| {r['flow']} | {r['S']:g} | {'>= ' if r['tt_edge_bound'] else ''}{F(r['tt_edge'], '{:.2f}')} | "
                 f"{'>= ' if r['tu_edge_bound'] else ''}{F(r['tu_edge'], '{:.2f}')} |")
    L += ["", "Mean |difference| of the time fractions between two scans over their common (S, Lambda) grid (two "
          "independent estimates of one fraction differ by about 0.1 where it is near 1/2, by 0 where it is 0 or 1):",
          "", "| scan | scan | same | mean abs d(TU fraction) | mean abs d(TT fraction) |", "|---|---|---|---:|---:|"]
    for r in sorted(c["pairs"], key=lambda r: (not r["same_delta"], not r["same_flow"], r["dTU"])):
        same = "Delta" if r["same_delta"] else ("flow" if r["same_flow"] else "-")
        L.append(f"| {r['a']} | {r['b']} | {same} | {F(r['dTU'])} | {F(r['dTT'])} |")
    comp = sum(float(ds.attrs.get("compute_time_s", math.nan)) for _, _, ds in res["scans"].values())
    L += ["", f"Computing the sweeps took {comp:.0f} s (the sum of the files' `compute_time_s`, 2 workers on a "
          f"shared {ss.cores_note()} machine); this invocation took {res['total_s']:.0f} s (sweep files that existed "
          "are read, not recomputed)."]
    (out / "phase_collapse.md").write_text("\n".join(L) + "\n")
    _plot(out, res)


def _plot(out: Path, res: dict):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    Ss = sorted({e["S"] for e in res["edges"]})
    fig, ax = plt.subplots(1, len(Ss), figsize=(6 * len(Ss), 4.5), squeeze=False)
    for j, S in enumerate(Ss):
        a = ax[0, j]
        colors = {d: f"C{i}" for i, d in enumerate(sorted({d for _, d, _ in res["scans"].values()}))}
        for name, (flow, d, ds) in res["scans"].items():
            if S not in ds["S"].values:
                continue
            tf = ds["time_fraction"].sel(S=S).values
            ls = "-" if flow == "shear" else "--"
            a.plot(ds["Lambda"].values, tf[:, ss.TU_J], ls, color=colors[d], marker="o", ms=4, lw=2,
                   label=f"TU, {flow}, Delta {d:g}")
            a.plot(ds["Lambda"].values, tf[:, ss.TT_J], ls, color=colors[d], marker="s", ms=3, lw=1, alpha=0.6,
                   label=f"TT, {flow}, Delta {d:g}")
        a.axvline(1.32, color="k", ls=":", label="experiments TT edge 1.32")
        a.axvline(ss.experimental_tu_edge(S), color="k", ls="-.", label="experiments TR/TU")
        e = res["ltv"].get(S)
        if e:
            a.axvline(e["dyn_tt_edge"], color="grey", lw=3, alpha=0.4, label="LTV end of TT")
            a.axvline(e["dyn_tu_edge"], color="grey", lw=1, alpha=0.8, label="LTV first TU")
        a.axhline(0.5, color="k", lw=0.5)
        a.set(xlabel="Lambda", ylabel="fraction of time", title=f"S = {S:g}")
        a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "phase_collapse.png", dpi=110)
    plt.close(fig)


def main(argv=None):
    ss.study_main(__doc__, HERE / "results" / "phase_collapse", run, argv)


if __name__ == "__main__":
    main()
