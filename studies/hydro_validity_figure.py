"""The hydrodynamic validity map as one figure, drawn from the committed results of the studies
(nothing is recomputed):

(a) the relative error of the modes' rates of the spectral model's leading and second orders against the
    boundary integrals, against Delta (``studies/results/stokes_rates/stokes_rates.csv``, written by
    ``python studies/stokes_rates.py``), with the expansion's slopes 1/2 and 1 for reference;
(b) the tank-treading angle's error relative to pi/4 - theta (simple shear, chi 1, lambda 1) of the leading
    formula and the spectral orders at q_max 2 and 4 against the settled exact angle at the finest grid degree
    run at each Delta (``studies/results/stokes_tt/``, ``python studies/stokes_tt_inclination.py``), and the
    exact angle's change from the next coarser degree (the solver's own uncertainty, dotted);
(c) the TT angle against Lambda at Delta 0.64, S 10 in the mill of the leading, second and exact
    hydrodynamics (``studies/results/exact_edges/exact_tt_edge.csv``, ``python studies/exact_tt_edge.py``)
    beside the experiments' line 0.83 - 0.56 Lambda, and each order's TT edge;
(d) the TT and TU edges of the three against Delta at S 10 in the mill (``exact_edges_d*_S10.csv`` in the same
    folder, each written by ``python studies/exact_tt_edge.py --delta D --lambdas ... --name ...``, the command
    in its first line), beside the experiments' TT line 1.32 and TR/TU line 1.32 + 0.3 S^0.35;
(e) the TT and TU edges of the three in simple shear at chi = 10 with lambda moving (``exact_shear_d*_chi10*.csv``,
    read by ``table_one.exact_rows``), beside the reduced models' Hopf line and the experiments' TT line.

    python studies/hydro_validity_figure.py

writes studies/results/hydro_validity/hydro_validity.png and hydro_validity.md (the numbers drawn).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from exact_tt_edge import edge, tu_edge as study_tu_edge   # the edge rules of the study that wrote the results
from table_one import exact_rows as shear_chi10_rows, window_edge   # the chi = 10 shear windows, as table_one prints

RES = Path(__file__).resolve().parent / "results"
OUT = RES / "hydro_validity"

# (Delta, file of the finest degree, file of the next coarser degree) for panel (b): the references of
# docs/stokes.md's two tank-treading tables
TT_REFERENCES = [
    (0.02, "stokes_tt_p8_d002", "stokes_tt"),
    (0.05, "stokes_tt_p10_small", "stokes_tt_p8"),
    (0.1, "stokes_tt_p10_small", "stokes_tt_p8"),
    (0.2, "stokes_tt_map_p12", "stokes_tt_map_p10"),
    (0.4, "stokes_tt_map_p10", "stokes_tt_map_p8"),
    (0.64, "stokes_tt_map_p12", "stokes_tt_map_p10"),
]
TT_COLUMNS = [("theta_leading_formula", "leading formula"), ("theta_leading_q4", "leading q_max 4"),
              ("theta_second_q2", "second q_max 2"), ("theta_second_q4", "second q_max 4")]
EXPERIMENTS_LINE = (0.83, -0.56)


def read_csv(path: Path) -> list[dict]:
    with open(path) as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    return list(csv.DictReader(lines))


def row_at(rows: list[dict], delta: float) -> dict:
    for r in rows:
        if abs(float(r["delta"]) - delta) < 1e-9:
            return r
    raise KeyError(delta)


def rates_panel() -> dict:
    rows = read_csv(RES / "stokes_rates" / "stokes_rates.csv")
    out: dict = {}
    for r in rows:
        out.setdefault(float(r["lam"]), []).append(
            (float(r["delta"]), float(r["leading_error"]), float(r["second_error"]),
             float(r["exact_p_plus_2_difference"])))
    return {lam: sorted(v) for lam, v in out.items()}


def tt_panel() -> list[dict]:
    out = []
    for delta, fine, coarse in TT_REFERENCES:
        rf = row_at(read_csv(RES / "stokes_tt" / f"{fine}.csv"), delta)
        rc = row_at(read_csv(RES / "stokes_tt" / f"{coarse}.csv"), delta)
        th = float(rf["theta_exact"])
        dev = math.pi / 4 - th
        entry = {"delta": delta, "theta_exact": th, "solver": abs(th - float(rc["theta_exact"])) / dev,
                 "p": int(rf["p"]), "p_coarse": int(rc["p"])}
        for col, _ in TT_COLUMNS:
            entry[col] = (float(rf[col]) - th) / dev
        out.append(entry)
    return out


def edge_panel() -> dict:
    rows = read_csv(RES / "exact_edges" / "exact_tt_edge.csv")
    out: dict = {}
    for r in rows:
        out.setdefault(r["hydrodynamics"], []).append(
            (float(r["Lambda"]), int(r["regime"]), float(r["theta_mean"])))
    return {k: sorted(v) for k, v in out.items()}


def map_panel() -> dict:
    """{(Delta, S): {order: (TT edge, +-, TU edge, +-), "p": the exact runs' grid degrees}} from the
    exact_edges_d*_S*.csv files (NaN where the grid does not bracket an edge)."""
    import re

    out: dict = {}
    for path in sorted((RES / "exact_edges").glob("exact_edges_d*_S*.csv")):
        rows = read_csv(path)
        key = (float(rows[0]["delta"]), float(rows[0]["S"]))
        per: dict = {}
        degrees = set()
        for r in rows:
            per.setdefault(r["hydrodynamics"], []).append((float(r["Lambda"]), int(r["regime"]), float(r["theta_mean"])))
            m = re.search(r"degree p = (\d+)", r["hydrodynamics_attr"])
            if r["hydrodynamics"] == "exact" and m:
                degrees.add(int(m.group(1)))
        out[key] = {"p": sorted(degrees)}
        for hydro, pts in per.items():
            pts = sorted(pts)
            e = tt_edge(pts) or (math.nan, math.nan)
            u = tu_edge(pts) or (math.nan, math.nan)
            if not math.isfinite(u[0]) and not any(g == 2 for _, g, _ in pts):
                u = (math.inf, pts[-1][0])            # no TU up to the grid's last point
            out[key][hydro] = (*e, *u)
    return dict(sorted(out.items()))


def converged_tu_edges(S: float) -> dict:
    """{Delta: (TU edge, +-)} of the exact runs with the step chosen by accuracy (exact_steptol_d*_S*.csv, the
    study's own TU rule) at this S; the coarse-step map's exact TU edges are lower bounds beside them."""
    out = {}
    for path in sorted((RES / "exact_edges").glob("exact_steptol_d*_S*_tol*.csv")):
        rows = [r for r in read_csv(path) if r["hydrodynamics"] == "exact" and float(r["S"]) == S]
        if rows:
            e = tu_edge(sorted((float(r["Lambda"]), int(r["regime"]), math.nan) for r in rows))
            if e is not None:
                out[float(rows[0]["delta"])] = e
    return dict(sorted(out.items()))


def tt_edge(points) -> tuple[float, float] | None:
    """The TT edge of (Lambda, regime, theta) points by the study's own rule (exact_tt_edge.edge); None if the
    grid does not bracket it."""
    e = edge([p[0] for p in points], [p[1] for p in points])
    return e if math.isfinite(e[0]) else None


def tu_edge(points) -> tuple[float, float] | None:
    """The TU edge by the study's own rule (exact_tt_edge.tu_edge); None if the grid does not bracket it."""
    e = study_tu_edge([p[0] for p in points], [p[1] for p in points])
    return e if math.isfinite(e[0]) else None


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    OUT.mkdir(parents=True, exist_ok=True)
    rates, tt, edges, emap = rates_panel(), tt_panel(), edge_panel(), map_panel()
    fig, axs = plt.subplots(3, 2, figsize=(12, 13.5))
    ax = axs.ravel()
    ax[5].axis("off")

    a = ax[0]
    for lam, mk in zip(sorted(rates), "os^"):
        d = [v[0] for v in rates[lam]]
        a.loglog(d, [v[1] for v in rates[lam]], "C0" + mk + "-", ms=5, label=f"leading, lambda {lam:g}")
        a.loglog(d, [v[2] for v in rates[lam]], "C1" + mk + "-", ms=5, label=f"second, lambda {lam:g}")
    d1 = [v[0] for v in rates[1.0]]
    a.loglog(d1, [v[3] for v in rates[1.0]], "k:", label="solver, p to p + 2")
    d0, l0, s0 = rates[1.0][0][:3]
    a.loglog([d0, 0.64], [l0, l0 * (0.64 / d0) ** 0.5], "C0--", lw=0.8, label="Delta^(1/2)")
    a.loglog([d0, 0.64], [s0, s0 * (0.64 / d0)], "C1--", lw=0.8, label="Delta^1")
    a.set_xlabel("Delta")
    a.set_ylabel("max |du/dt - exact| / max |exact|")
    a.set_title("(a) rates of the modes (q_max 4, shear chi 1)")
    a.legend(fontsize=7)

    b = ax[1]
    ds = [e["delta"] for e in tt]
    for (col, label), c in zip(TT_COLUMNS, ("C0", "C2", "C1", "C3")):
        b.loglog(ds, [abs(e[col]) for e in tt], c + "o-", ms=4, label=label)
    b.loglog(ds, [e["solver"] for e in tt], "k:", label="exact angle: change from the coarser p")
    b.set_xticks(ds)
    b.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    b.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    b.set_xlabel("Delta")
    b.set_ylabel("|theta - theta_exact| / (pi/4 - theta_exact)")
    b.set_title("(b) TT angle in shear (chi 1, lambda 1)")
    b.legend(fontsize=7)

    c = ax[2]
    lines = []
    for hydro, col in (("leading", "C0"), ("second", "C1"), ("exact", "k")):
        pts = edges.get(hydro, [])
        tt_pts = [(lv, th) for lv, g, th in pts if g == 0]
        c.plot([p[0] for p in tt_pts], [p[1] for p in tt_pts], col + "o-", label=hydro)
        e = tt_edge(pts)
        if e is not None:
            c.axvspan(e[0] - e[1], e[0] + e[1], color=col, alpha=0.12)
        lines.append((hydro, pts, e))
    lam = [0.8, 1.32]
    c.plot(lam, [EXPERIMENTS_LINE[0] + EXPERIMENTS_LINE[1] * v for v in lam], "C2--",
           label="experiments 0.83 - 0.56 Lambda")
    c.axvline(1.32, color="C2", lw=0.8, ls=":")
    c.set_xlabel("Lambda")
    c.set_ylabel("TT angle theta (rad)")
    c.set_title("(c) Delta 0.64, S 10, mill: TT angle, TT edges shaded")
    c.legend(fontsize=7)
    dd = ax[3]
    s10 = {d: v for (d, S), v in emap.items() if S == 10.0}
    deltas = list(s10)
    for hydro, col, mk in (("leading", "C0", "o"), ("second", "C1", "s"), ("exact", "k", "D")):
        for k, ls, lab in ((0, "-", "TT edge"), (2, "--", "TU edge")):
            xs = [d for d in deltas if hydro in s10[d] and math.isfinite(s10[d][hydro][k])]
            dd.errorbar(xs, [s10[d][hydro][k] for d in xs], yerr=[s10[d][hydro][k + 1] for d in xs],
                        fmt=col + mk + ls, ms=5, capsize=3,
                        label=f"{hydro}, {lab}" + (" (step 0.1: lower bound)" if (hydro, k) == ("exact", 2) else ""))
    conv = converged_tu_edges(10.0)
    dd.errorbar(list(conv), [v[0] for v in conv.values()], yerr=[v[1] for v in conv.values()], fmt="k*", ms=9,
                capsize=3, label="exact, TU edge (step chosen by accuracy)")
    dd.axhline(1.32, color="C2", lw=1.0, label="experiments' TT line 1.32")
    dd.axhline(1.32 + 0.3 * 10 ** 0.35, color="C2", lw=1.0, ls="--", label="experiments' TR/TU 1.32 + 0.3 S^0.35")
    dd.set_xlabel("Delta")
    dd.set_ylabel("Lambda")
    dd.set_title("(d) edges against Delta, S 10, mill, noise free (grid step 0.1; 0.2 at 1.5)")
    dd.set_ylim(0.8, 2.95)
    dd.legend(fontsize=7, ncol=3, loc="upper center")
    shear = shear_chi10_rows()
    sh = ax[4]
    for order, col, mk, dx in (("leading", "C0", "o", -0.012), ("second", "C1", "s", 0.0), ("exact", "k", "D", 0.012)):
        rs = sorted((r for r in shear if r["order"] == order), key=lambda r: r["delta"])
        for key, fill in (("lo", True), ("hi", False)):
            for r in rs:
                if not math.isfinite(r[key]):
                    continue
                bound = r[key + "_bound"]
                err = r[key + "_err"] if math.isfinite(r[key + "_err"]) else 0.1     # a bound: its arrow
                sh.errorbar(r["delta"] + dx, r[key], yerr=err, fmt=col + mk, ms=6, capsize=3,
                            mfc=col if fill else "white", uplims=bound == "<", lolims=bound == ">")
        sh.plot([], [], col + mk, label=f"{order}: TT edge (filled), TU edge (open); arrows: beyond the grid")
    sh.axhline(2 ** 0.5, color="C4", lw=1.0, ls="-.", label="LTV's Hopf line sqrt 2 (the reduced models 1.41-1.46)")
    sh.axhline(1.32, color="C2", lw=1.0, label="experiments' TT line 1.32")
    sh.set_xlabel("Delta")
    sh.set_ylabel("Lambda")
    sh.set_title("(e) edges in simple shear, chi 10 (Table I), lambda moving, noise free")
    tops = [r[k] + (r[k + "_err"] if math.isfinite(r[k + "_err"]) else 0.1) for r in shear for k in ("lo", "hi")
            if math.isfinite(r[k])]
    sh.set_ylim(0.85, max([3.1] + [t + 0.1 for t in tops]))            # every edge and its bar inside the panel
    ax[5].legend(*sh.get_legend_handles_labels(), fontsize=8, loc="upper left", title="(e)")   # the sixth panel
    fig.tight_layout()
    fig.savefig(OUT / "hydro_validity.png", dpi=110)

    md = ["# The hydrodynamic validity map: the numbers drawn", "",
          "Written by `python studies/hydro_validity_figure.py` from the committed results (the figure: "
          "`hydro_validity.png`).", "", "(b) TT angle in shear, relative error against the exact angle:", "",
          "| Delta | exact (p) | solver (p to coarser) | " + " | ".join(lbl for _, lbl in TT_COLUMNS) + " |",
          "|---" * (3 + len(TT_COLUMNS)) + "|"]
    for e in tt:
        md.append(f"| {e['delta']:g} | {e['theta_exact']:.6f} ({e['p']}) | {e['solver']:.1e} ({e['p_coarse']}) | "
                  + " | ".join(f"{100 * e[col]:+.2f} %" for col, _ in TT_COLUMNS) + " |")
    md += ["", "(c) TT edges at Delta 0.64, S 10, mill (midpoint of the last TT point and the next, +- half "
           "the step):", ""]
    for hydro, pts, e in lines:
        md.append(f"- {hydro}: " + (f"{e[0]:.3f} +- {e[1]:.3f}" if e else "not bracketed by the grid"))
    md += ["", "(d) TT and TU edges against Delta and S, mill, noise free (+- half the grid step; > L: no TU up to the "
           "grid's last point L; - where the grid does not bracket the edge; the figure draws S 10):", "",
           "| Delta | S | p | TT leading | TT second | TT exact | TU leading | TU second | TU exact |", "|---" * 9 + "|"]

    def cell(v):
        if math.isinf(v[0]):
            return f"> {v[1]:g}"
        return f"{v[0]:.2f} +- {v[1]:.2f}" if math.isfinite(v[0]) else "-"
    for (d, S), per in emap.items():
        get = {h: per.get(h, (math.nan,) * 4) for h in ("leading", "second", "exact")}
        ps = per["p"]
        md.append(f"| {d:g} | {S:g} | {'-'.join(str(x) for x in sorted({ps[0], ps[-1]})) if ps else '-'} | "
                  + " | ".join(cell(get[h][0:2]) for h in get) + " | " + " | ".join(cell(get[h][2:4]) for h in get)
                  + " |")
    md += ["", "(e) simple shear at chi = 10 with lambda moving, q_max 4, noise free: the TT edge (lo) and the TU edge "
           "(hi) by grid labels (studies/table_one.py's rule; < and >: beyond the grid's first or last point):", "",
           "| Delta | order | TT edge | TU edge | grid |", "|---|---|---|---|---|"]
    for r in sorted(shear, key=lambda r: (r["delta"], r["order"])):
        md.append(f"| {r['delta']:g} | {r['order']} | {window_edge(r, 'lo')} | {window_edge(r, 'hi')} | {r['source']} |")
    (OUT / "hydro_validity.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
