"""The findings' shape and period rows read from the headline diagrams, one rule for every model: the leading and
second hydrodynamic orders at q_max 6 and the leading order at q_max 8, side by side.

Stage: a study on finished spectral sweep files (run on demand; it computes nothing but these numbers).

Each headline diagram (``harmonicvesicle sweep studies/spectral_phase_diagram*.toml``: Delta 0.64, lambda 1,
kappa 25 kT, noise, exact geometry, odd and out-of-plane modes, four-roll mill, S 4-60 x Lambda 0.6-3.0, 8
realisations of 20 flow periods per point) stores per point the time fractions of TT, TR and TU (the experiments'
rule on windows of one flow period), the mean contour harmonics <A_q> (q 2-5; the first 20 % of the run left
out) and the period of the most frequent regime. The rule here:

* a point belongs to a regime when that regime holds at least ``--purity`` (0.8) of its time;
* a regime's <A_q> is the mean over its points, with the standard error of that mean (the points are independent
  ensembles with their own seeds); a ratio (TR over TT, say) carries the two errors by first-order propagation;
* the TU period ratio is the point's ``period_s`` over 2 pi/omega at the TU points, per Lambda averaged over S,
  and its rank correlation with S (Spearman) at each Lambda with at least 4 TU points.

These are the same observables the experiments' rows name (A_2, A_4 regime independent; A_3, A_5 several times
smaller in TT; TU periods tending to 2 pi/omega, no correlation with chi), from about 30-60 points per regime
instead of study 4's one S.

    python studies/regime_rows.py [--purity 0.8]

writes studies/results/regime_rows/regime_rows.md and regime_rows.csv (first line: the command). A diagram whose
file is missing is left out with a line saying so.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from study_sweeps import write_commented_csv  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
OUT = RESULTS / "regime_rows"
DIAGRAMS = (
    ("leading, q_max 6", "spectral_phase_diagram/spectral_phase_diagram.nc"),
    ("second, q_max 6", "spectral_phase_diagram_second/spectral_phase_diagram_second.nc"),
    ("leading, q_max 8", "spectral_phase_diagram_q8/spectral_phase_diagram_q8.nc"),
)
REGIMES = ("TT", "TR", "TU")
RATIOS = (("TR", "TT"), ("TU", "TT"))


def spearman(x, y) -> float:
    """Spearman's rank correlation (ties by average ranks)."""
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def regime_means(ds, purity: float) -> dict:
    """regime -> (mean <A_q> per q, its standard error per q, number of points)."""
    tf = ds["time_fraction"].values                     # (S, Lambda, class)
    A = ds["A_mean"].values                             # (S, Lambda, q)
    out = {}
    for j, name in enumerate(REGIMES):
        pts = A[tf[:, :, j] >= purity]
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        n = pts.shape[0]
        mean = pts.mean(axis=0) if n else np.full(A.shape[-1], math.nan)
        se = pts.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(A.shape[-1], math.nan)
        out[name] = (mean, se, n)
    return out


def ratio(a, sa, b, sb):
    r = a / b
    return r, abs(r) * math.hypot(sa / a, sb / b)


def tu_periods(ds, purity: float) -> list:
    """Per Lambda: (Lambda, mean period ratio over the TU points, its standard error, points, rank correlation
    with S or NaN)."""
    tf = ds["time_fraction"].values[:, :, 2]
    T = 2.0 * math.pi / np.abs(ds["vorticity_per_s"].values)
    r = ds["period_s"].values / T
    S = ds["S"].values
    rows = []
    for k, L in enumerate(ds["Lambda"].values):
        m = (tf[:, k] >= purity) & np.isfinite(r[:, k])
        n = int(m.sum())
        if n == 0:
            continue
        v = r[m, k]
        rows.append((float(L), float(v.mean()), float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan, n,
                     spearman(S[m], v) if n >= 4 else math.nan))
    return rows


def main(argv=None):
    import xarray as xr

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--purity", type=float, default=0.8, help="the time fraction that makes a point a regime's")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    if not 0.5 < a.purity <= 1.0:
        raise SystemExit(f"regime_rows: --purity {a.purity:g} out of range; allowed: 0.5 < purity <= 1")
    command = " ".join(["python studies/regime_rows.py", *(sys.argv[1:] if argv is None else argv)])
    rows, lines, missing = [], [], []
    for label, rel in DIAGRAMS:
        path = RESULTS / rel
        if not path.exists():
            missing.append(f"{label} (`studies/results/{rel}` not there)")
            continue
        with xr.open_dataset(path) as ds:
            ds.load()
        q = [int(x) for x in ds["q"].values]
        means = regime_means(ds, a.purity)
        lines += ["", f"## {label} (`studies/results/{rel}`)", "",
                  "| regime | points | " + " | ".join(f"<A_{x}> (um)" for x in q) + " |",
                  "|---|---:|" + "---:|" * len(q)]
        for name in REGIMES:
            m, s, n = means[name]
            lines.append(f"| {name} | {n} | " + " | ".join(
                "-" if not math.isfinite(v) else f"{v:.4f} +- {e:.4f}" for v, e in zip(m, s)) + " |")
            for i, x in enumerate(q):
                rows.append({"diagram": label, "kind": "mean", "what": f"A_{x}", "regime": name,
                             "value": m[i], "se": s[i], "points": n})
        lines += ["", "| ratio | " + " | ".join(f"A_{x}" for x in q) + " |", "|---|" + "---:|" * len(q)]
        for hi, lo in RATIOS:
            (mh, sh, nh), (ml, sl, nl) = means[hi], means[lo]
            cells = []
            for i, x in enumerate(q):
                v, e = ratio(mh[i], sh[i], ml[i], sl[i]) if nh > 1 and nl > 1 else (math.nan, math.nan)
                cells.append("-" if not math.isfinite(v) else f"{v:.3f} +- {e:.3f}")
                rows.append({"diagram": label, "kind": "ratio", "what": f"A_{x}", "regime": f"{hi}/{lo}",
                             "value": v, "se": e, "points": min(nh, nl)})
            lines.append(f"| {hi}/{lo} | " + " | ".join(cells) + " |")
        per = tu_periods(ds, a.purity)
        if per:
            lines += ["", "| Lambda | TU period / (2 pi/omega) | TU points | rank correlation with S |",
                      "|---:|---:|---:|---:|"]
            for L, v, e, n, rho in per:
                lines.append(f"| {L:.2f} | {v:.3f} +- {e:.3f} | {n} | {'-' if not math.isfinite(rho) else f'{rho:+.2f}'} |")
                rows.append({"diagram": label, "kind": "tu_period", "what": f"Lambda {L:.2f}", "regime": "TU",
                             "value": v, "se": e, "points": n})
                rows.append({"diagram": label, "kind": "tu_period_rank_S", "what": f"Lambda {L:.2f}",
                             "regime": "TU", "value": rho, "se": math.nan, "points": n})
        else:
            lines += ["", f"No point tumbles for at least {a.purity:g} of its time: no TU periods."]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_commented_csv(out / "regime_rows.csv", rows, command,
                        ["diagram", "kind", "what", "regime", "value", "se", "points"])
    head = [f"`{command}`", "", "# Shape and period rows from the headline diagrams, one rule for every model", "",
            f"A point belongs to a regime when that regime holds at least {a.purity:g} of its time; a regime's <A_q> "
            "is the mean over its points with the standard error of that mean; ratios carry both errors (first "
            "order). TU period: `period_s` over 2 pi/omega at the TU points, per Lambda averaged over S; the rank "
            "correlation (Spearman) with S where at least 4 S tumble. Protocol in the script's docstring."]
    if missing:
        head += ["", "Left out: " + "; ".join(missing) + "."]
    (out / "regime_rows.md").write_text("\n".join(head + lines) + "\n")
    print((out / "regime_rows.md").read_text())


if __name__ == "__main__":
    main()
