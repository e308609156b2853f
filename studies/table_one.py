"""The source's Table I setting in one table: the trembling windows of the reduced models, of the spectral model
at each hydrodynamic order and of exact hydrodynamics, each with the rule that reads it.

Stage: a study that assembles committed results (run on demand; it computes only the Noguchi-Gompper rows, about
5 s). Shear at chi = 10 (S = 7 pi chi / (3 sqrt 3 Delta): 211.6, 98.4, 42.3 at Delta 0.2, 0.43, 1.0), Lambda moved
through the viscosity contrast. Three rules, never mixed within a comparison:

* **Hopf -> first TU** (dynamical; noise-free models with a linearisation): the Hopf point of the psi < 0 fixed
  point to the first tumbling Lambda. Reduced models and the q_max 2 and l = 2, 4 spectral models
  (studies/second_order_window.py, studies/trembling_window.py, studies/spin_window.py); the l = 2, 4 leading
  order from its sweep's dynamical classes (attractor search) on a grid of 0.1: first TR point to first TU point.
* **grid labels** (noise free, any solver): at each grid point the run's own regime (the experiments' rule on
  windows of theta); the window is from the midpoint after the last TT point to the midpoint before the first TU
  point (half a grid step each way). Exact hydrodynamics and, by the same scene and rule, the spectral model's
  leading and second orders at q_max 4 with exact geometry (studies/exact_tt_edge.py --shear-contrasts ...).
* **experiments' rule with noise**: where the time fraction in TR is the largest (q_max 6 with odd modes and
  noise; studies/trembling_window.py).

The literature rows are those the project's notes quote (docs/physics.md, "Trembling windows of the source
paper"): the 14-ODE models (l = 2, 4) of Farutin et al. and Vlahovska et al. at Delta 0.43, read off finite
integrations. The Noguchi-Gompper rows are at the source's own (chi, Delta), with the leading-order limit of that
model by the Hopf rule (its published coefficient functions could not be obtained: docs/reduced.md).

Usage: python studies/table_one.py [--out studies/results/table_one]
Writes table_one.md and table_one.csv (first line: the command).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from second_order_window import S_of  # noqa: E402  (S = 7 pi chi / (3 sqrt 3 Delta))

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
COMMAND = "python studies/table_one.py"
DELTAS = (0.2, 0.43, 1.0)
CHI = 10.0
# what the docs quote from the source's Table I (docs/physics.md): 14-ODE windows at chi 10, Delta 0.43
LITERATURE = (("14-ODE model, Farutin et al. (l = 2, 4, second order)", 0.43, 1.83, 2.6),
              ("14-ODE model, Vlahovska et al. (l = 2, 4, second order)", 0.43, 2.0, 2.2))
# the exact-hydrodynamics grid studies at chi = 10 (studies/exact_tt_edge.py), by Delta
# per Delta the exact-edge studies at chi = 10, the main grid first, then its extensions (their points merged)
EXACT_FILES = {0.2: (RESULTS / "exact_edges" / "exact_shear_d0.2_chi10.csv",
                     RESULTS / "exact_edges" / "exact_shear_d0.2_chi10_tu.csv"),
               0.43: (RESULTS / "exact_edges" / "exact_shear_d0.43_chi10.csv",
                      RESULTS / "exact_edges" / "exact_shear_d0.43_chi10_tu.csv"),
               1.0: (RESULTS / "exact_edges" / "exact_shear_d1_chi10.csv",
                     RESULTS / "exact_edges" / "exact_shear_d1_chi10_tu.csv")}
TREMBLING = {"LTV": "LTV", "KFM": "KFM", "DBPVM": "DBPVM",
             "spectral q_max 2, leading order": "spectral q_max 2, leading order",
             "spectral l = 2, 4 (14 modes), noise free": "spectral l = 2, 4, leading order"}
SPIN = {"DBPVM + spin column": "DBPVM + the reduction's spin column",
        "spectral q_max 2, second order": "spectral q_max 2, second order with the spin",
        "spectral l = 2, 4, second order": "spectral l = 2, 4, second order with the spin"}
NOISY = {"spectral q_max 6, odd modes, noise": "spectral q_max 6, odd modes, noise, leading order",
         "spectral q_max 6, odd modes, noise, second order": "spectral q_max 6, odd modes, noise, second order"}


def _csv(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


def _f(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def reduced_and_spectral_rows() -> list[dict]:
    rows = []
    tw = _csv(RESULTS / "trembling_window" / "trembling_window.csv")
    for r in tw:
        d = float(r["excess_area"])
        if r["model"] in TREMBLING:
            grid = r["model"].startswith("spectral l = 2, 4")
            rows.append(dict(delta=d, model=TREMBLING[r["model"]], order="leading" if "second" not in r["model"]
                             else "second", rule="first TR -> first TU point, dynamical classes, grid 0.1" if grid
                             else "Hopf -> first TU",
                             lo=_f(r["dyn_lo"]), hi=_f(r["dyn_hi"]), source="trembling_window/trembling_window.csv"))
        if r["model"] in NOISY:
            rows.append(dict(delta=d, model=NOISY[r["model"]], order="second" if "second" in r["model"] else "leading",
                             rule="experiments' rule, noise", lo=_f(r["rule_lo"]), hi=_f(r["rule_hi"]),
                             source="trembling_window/trembling_window.csv"))
    for r in _csv(RESULTS / "spin_window" / "spin_window.csv"):
        if r["model"] in SPIN:
            rows.append(dict(delta=float(r["excess_area"]), model=SPIN[r["model"]],
                             order="leading" if r["model"].startswith("DBPVM") else "second (spin)",
                             rule="Hopf -> first TU" if r["lower_edge"] == "Hopf" else
                             f"{r['lower_edge']} -> first TU", lo=_f(r["hopf_Lambda"]), hi=_f(r["tumbling_Lambda"]),
                             source="spin_window/spin_window.csv"))
    for name, d, lo, hi in LITERATURE:
        rows.append(dict(delta=d, model=name, order="second (spin)", rule="finite integrations (the source)", lo=lo,
                         hi=hi, source="docs/physics.md"))
    return rows


def grid_window(lams, regimes) -> dict:
    """The window by grid labels: lo the midpoint after the last TT point (its error half that step), hi the
    midpoint before the first TU point that follows a TT or TR point (likewise). Where the grid starts beyond TT,
    lo is its first point with the bound "<"; where it never reaches TU, hi is its last point with ">"
    (failed runs, regime -2, skipped)."""
    pts = sorted((lv, r) for lv, r in zip(lams, regimes) if r != -2)
    out = {"lo": math.nan, "lo_err": math.nan, "lo_bound": "", "hi": math.nan, "hi_err": math.nan, "hi_bound": ""}
    if not pts:
        return out
    if pts[0][1] != 0:
        out.update(lo=pts[0][0], lo_bound="<")
    for (a, ra), (b, rb) in zip(pts, pts[1:]):
        if ra == 0 and rb != 0 and not out["lo_bound"] and math.isnan(out["lo"]):
            out.update(lo=0.5 * (a + b), lo_err=0.5 * (b - a))
        if ra in (0, 1, 3) and rb == 2:
            out.update(hi=0.5 * (a + b), hi_err=0.5 * (b - a))
            break
    if math.isnan(out["hi"]) and pts[-1][1] != 2:
        out.update(hi=pts[-1][0], hi_bound=">")
    return out


def exact_rows() -> list[dict]:
    rows = []
    for d, paths in EXACT_FILES.items():
        paths = [p for p in paths if p.exists()]
        if not paths:
            continue
        data = {p: _csv(p) for p in paths}
        for order in ("leading", "second", "exact"):
            used = [p for p in paths if any(r["hydrodynamics"] == order for r in data[p])]
            pts = [(float(r["Lambda"]), int(r["regime"])) for p in used for r in data[p] if r["hydrodynamics"] == order]
            if not pts:
                continue
            w = grid_window([p[0] for p in pts], [p[1] for p in pts])
            grid = ", ".join(f"{L:.2f}:{'TT TR TU'.split()[g] if 0 <= g <= 2 else g}" for L, g in sorted(pts))
            rows.append(dict(delta=d, model=f"spectral q_max 4, exact geometry, {order} order" if order != "exact"
                             else "exact hydrodynamics (boundary integrals), q_max 4 read-back",
                             order=order, rule="grid labels", **w,
                             source=" + ".join(f"exact_edges/{p.name}" for p in used) + f" ({grid})"))
    return rows


def noguchi_gompper_rows() -> list[dict]:
    from harmonicvesicle.reduced.noguchi_gompper import TABLE_I_ROWS, quasi_spherical_window

    rows = []
    grid = np.arange(1.40, 1.80, 0.005)
    for chi, d, _, _, (lo, hi) in TABLE_I_ROWS:
        S = S_of(chi, d)
        hopf, first_tu, _ = quasi_spherical_window(S, grid)
        rows.append(dict(delta=d, model=f"Noguchi-Gompper, the source's row (chi {chi:g})", order="-",
                         rule="the source's reading", lo=lo, hi=hi, source="docs/reduced.md"))
        rows.append(dict(delta=d, model=f"Noguchi-Gompper, leading-order limit (chi {chi:g}, S {S:.1f})",
                         order="leading", rule="Hopf -> first TU (grid 0.005)", lo=hopf, hi=first_tu,
                         source="harmonicvesicle.reduced.noguchi_gompper"))
    return rows


def window_cell(x) -> str:
    return "-" if not math.isfinite(x) else f"{x:.3f}"


def window_edge(r: dict, k: str) -> str:
    """One end of a row's window ("lo" or "hi") as the table prints it: the value with its error, or the bound."""
    x, e, b = r[k], r.get(k + "_err", math.nan), r.get(k + "_bound", "")
    if b:
        return f"{b} {x:.2f}"
    return window_cell(x) + (f" +- {e:.2f}" if isinstance(e, float) and math.isfinite(e) else "")


def write(out: Path, rows: list, ng: list):
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table_one.csv", "w", newline="") as fh:
        fh.write(f"# {COMMAND}\n")
        w = csv.DictWriter(fh, fieldnames=["delta", "model", "order", "rule", "lo", "lo_err", "lo_bound", "hi",
                                           "hi_err", "hi_bound", "source"], restval="")
        w.writeheader()
        w.writerows(rows + ng)

    cell, edge = window_cell, window_edge

    def width(r):
        return "-" if r.get("lo_bound") or r.get("hi_bound") else cell(r["hi"] - r["lo"])

    lines = [f"`{COMMAND}`", "", "# The trembling window at chi = 10 in shear, every model in one table", "",
             "Shear at chi = 10 (S 211.6, 98.4, 42.3 at Delta 0.2, 0.43, 1.0), Lambda moved through the viscosity "
             "contrast; noise free unless the rule says noise. Rules (the module docstring): *Hopf -> first TU* "
             "(linearisation and integration), *grid labels* (each grid point's own regime by the experiments' "
             "rule, the window between the midpoints), *experiments' rule, noise* (where TR holds most of the "
             "time). Windows read by different rules are not compared with each other; the exact-hydrodynamics "
             "rows are compared with the spectral orders of the same scene and rule (q_max 4, exact geometry).", ""]
    for d in DELTAS:
        sel = [r for r in rows if abs(r["delta"] - d) < 1e-9]
        lines += [f"## Delta {d:g} (S {S_of(CHI, d):.1f})", "", "| model | hydrodynamics | rule | TR window (Lambda) "
                  "| width | from |", "|---|---|---|---|---:|---|"]
        for r in sel:
            lines.append(f"| {r['model']} | {r['order']} | {r['rule']} | {edge(r, 'lo')} to {edge(r, 'hi')} "
                         f"| {width(r)} | {r['source']} |")
        if not any(p.exists() for p in EXACT_FILES.get(d, ())):
            lines.append("| exact hydrodynamics | exact | - | not computed | - | - |")
        lines.append("")
    lines += ["## The Noguchi-Gompper rows at the source's own settings", "",
              "| model | Delta | rule | TR window (Lambda) | from |", "|---|---:|---|---|---|"]
    for r in ng:
        lines.append(f"| {r['model']} | {r['delta']:g} | {r['rule']} | {edge(r, 'lo')} to {edge(r, 'hi')} "
                     f"| {r['source']} |")
    (out / "table_one.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(RESULTS / "table_one"))
    a = ap.parse_args(argv)
    rows = reduced_and_spectral_rows() + exact_rows()
    rows.sort(key=lambda r: r["delta"])
    write(Path(a.out), rows, noguchi_gompper_rows())
    print((Path(a.out) / "table_one.md").read_text())


if __name__ == "__main__":
    main()
