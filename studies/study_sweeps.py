"""Helpers shared by the sweep-based studies (studies/ingredients.py, studies/phase_collapse.py).

Each study point is a spectral sweep (:mod:`harmonicvesicle.sweeps.spectral`) given as a dictionary, run
through :func:`harmonicvesicle.sweeps.spectral.run_spectral_sweep` into a netCDF file. A finished file is
reused (the study's data are its files; pass ``--overwrite`` to a study to recompute them); an interrupted
one is resumed from its partial store.

The edges are read off the sweep file by one rule for every model and variant (noisy points):

* TT edge: the smallest Lambda at which the fraction of time in TT (the experiments' rule on windows of
  theta) falls through 1/2, linear between grid points;
* TU edge: the smallest Lambda at which the fraction of time in TU rises through 1/2, linear likewise.

Noise-free points (an attractor search) have no time fractions; there the edge is the midpoint between the
last grid point of the class below and the first of the class above, with half the grid step as its
uncertainty, for the rule on theta (``regime_empirical``) and for the dynamical class (``regime``).
"""

from __future__ import annotations

import copy
import csv
import math
import os
from pathlib import Path

import numpy as np

from harmonicvesicle.observe.regimes import TT, TU  # noqa: E402

TT_J, TR_J, TU_J = 0, 1, 2        # indices of the regime_class dimension (TT, TR, TU)

ZERO_AMPLITUDE_UM = 1e-9          # below this a mean contour harmonic is zero (round-off of a symmetric section)
BASE_VESICLE = {"radius_um": 10.0, "viscosity_contrast": 1.0, "bending_rigidity_kT": 25.0}
BASE_MEDIUM = {"viscosity_mPa_s": 10.0, "temperature_K": 295.0}


def experimental_tt_edge() -> float:
    """The experiments' flat TT boundary (docs/physics.md section 5)."""
    return 1.32


def experimental_tu_edge(S: float) -> float:
    """The experiments' TR/TU divider Lambda = 1.32 + 0.3 S^0.35 (S > 0.75)."""
    return 1.32 + 0.3 * S ** 0.35 if S > 0.75 else math.nan


def sweep_dict(*, name: str, excess_area: float, S, lambdas, model: dict, vesicle: dict | None = None,
               shear: bool = False, ensemble: int = 4, flow_periods: float = 10.0, seed: int = 1,
               window_periods: float = 1.0) -> dict:
    """A spectral sweep over S (a number or a list) x Lambda, as the sweep file's TOML would read."""
    ves = {**BASE_VESICLE, **(vesicle or {}), "excess_area": float(excess_area)}
    noise = bool(model.get("noise", True))
    d = {"model": "spectral",
         "scene": {"name": name, "vesicle": ves, "medium": dict(BASE_MEDIUM), "model": dict(model),
                   "run": {"ensemble": int(ensemble), "seed": int(seed), "regime_window_periods": window_periods}
                   if noise else {"seed": int(seed)}},
         "axes": {}, "fixed": {}}
    if shear:
        d["flow"] = "shear"
        d["scene"]["vesicle"].pop("viscosity_contrast")     # in shear a Lambda axis moves lambda
    if np.ndim(S) == 0:
        d["fixed"]["S"] = float(S)
    else:
        d["axes"]["S"] = [float(x) for x in S]
    d["axes"]["Lambda"] = [float(x) for x in lambdas]
    if noise:
        d["duration"] = {"flow_periods": float(flow_periods)}
    return d


def run_sweep(d: dict, out: Path, *, overwrite: bool = False, workers: int = 2, log=print):
    """The sweep's dataset: read from ``out`` if it is there (and not ``overwrite``), else computed into it."""
    import xarray as xr

    from harmonicvesicle.sweeps import partial_dir, run_spectral_sweep, spectral_sweep_from_dict

    out = Path(out)
    if out.exists() and not overwrite:
        with xr.open_dataset(out) as ds:
            return ds.load()
    sw = spectral_sweep_from_dict(copy.deepcopy(d), source=str(out.name))
    out.parent.mkdir(parents=True, exist_ok=True)
    resume = partial_dir(out).exists() and not overwrite
    ds = run_spectral_sweep(sw, out, resume=resume, overwrite=overwrite, workers=workers, log=log)
    return ds.load()


def crossing(x, y, level=0.5, rising=True) -> float:
    """Smallest x at which y crosses ``level`` (rising or falling), linear between samples; NaN if never.

    Non-finite samples are skipped. A series that starts beyond the level has no crossing inside the grid
    (NaN): the edge is below the grid."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    s = (y - level) if rising else (level - y)
    for i in range(1, x.size):
        if s[i - 1] < 0 <= s[i]:
            return float(x[i - 1] + (x[i] - x[i - 1]) * (-s[i - 1]) / (s[i] - s[i - 1]))
    return math.nan


def label_edge(x, labels, below, above) -> tuple:
    """Noise free: (midpoint, half step) between the last point of class set ``below`` before the first
    point of class set ``above``; (NaN, NaN) if the grid holds no such change."""
    x = np.asarray(x, float)
    for i in range(1, x.size):
        if int(labels[i - 1]) in below and int(labels[i]) in above:
            return 0.5 * (x[i - 1] + x[i]), 0.5 * (x[i] - x[i - 1])
    return math.nan, math.nan


def line_fit(x, y) -> dict:
    """Least-squares line y = a + b x with the standard errors of a and b from the residuals (n >= 3)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = x.size
    if n < 2:
        return {"n": n, "intercept": math.nan, "slope": math.nan, "intercept_se": math.nan, "slope_se": math.nan}
    A = np.vstack([np.ones(n), x]).T
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    if n > 2:
        res = y - A @ coef
        s2 = float(res @ res) / (n - 2)
        cov = s2 * np.linalg.inv(A.T @ A)
        se = np.sqrt(np.diag(cov))
    else:
        se = (math.nan, math.nan)
    return {"n": n, "intercept": float(coef[0]), "slope": float(coef[1]), "intercept_se": float(se[0]),
            "slope_se": float(se[1])}


def noisy_metrics(ds, S=None, tt_share=0.8, moving_share=0.8) -> dict:
    """Edges, TT line and A_3 contrast of a noisy sweep along Lambda (at S, if the sweep has an S axis).

    TT line: theta_mean over the points with at least ``tt_share`` of the time in TT, below the TT edge.
    A_3 (A_5) contrast: mean <A_3> over the points with at least ``moving_share`` of the time in TR or TU,
    over the mean over the TT points (per-point <A_q> are means over the realisations)."""
    sel = ds if S is None else ds.sel(S=S)
    L = sel["Lambda"].values
    tf = sel["time_fraction"].values            # (Lambda, class)
    tt, tu = tf[:, TT_J], tf[:, TU_J]
    tt_edge = crossing(L, tt, 0.5, rising=False)
    tu_edge = crossing(L, tu, 0.5, rising=True)
    below = L < tt_edge if math.isfinite(tt_edge) else np.ones(L.size, dtype=bool)
    is_tt = (tt >= tt_share) & below
    moving = (tf[:, TR_J] + tf[:, TU_J]) >= moving_share
    fit = line_fit(L[is_tt], sel["theta_mean"].values[is_tt])
    A = sel["A_mean"]
    out = {"tt_edge": tt_edge, "tu_edge": tu_edge, "tt_points": int(is_tt.sum()), "moving_points": int(moving.sum()),
           "fit": fit, "n_stopped": int(np.nansum(sel["n_stopped"].values)),
           "n_realizations": int(np.nansum(sel["n_realizations"].values))}
    for q in (2, 3, 4, 5):
        a = A.sel(q=q).values
        m_tt = float(np.nanmean(a[is_tt])) if is_tt.any() else math.nan
        m_mv = float(np.nanmean(a[moving])) if moving.any() else math.nan
        out[f"A{q}_tt"] = m_tt
        out[f"A{q}_moving"] = m_mv
        # an exactly vanishing harmonic (no odd modes: the section is point-symmetric) has no contrast
        out[f"A{q}_contrast"] = m_mv / m_tt if m_tt > ZERO_AMPLITUDE_UM else math.nan
    return out


def noise_free_metrics(ds, S=None) -> dict:
    """Edges (rule on theta and dynamical class) and TT line of a noise-free sweep along Lambda."""
    sel = ds if S is None else ds.sel(S=S)
    L = sel["Lambda"].values
    rule = sel["regime_empirical"].values
    dyn = sel["regime"].values
    out = {}
    for key, lab in (("rule", rule), ("dyn", dyn)):
        e, h = label_edge(L, lab, {TT}, {x for x in range(-1, 5) if x != TT})
        u, hu = label_edge(L, lab, {x for x in range(-1, 5) if x != TU}, {TU})
        out[f"{key}_tt_edge"], out[f"{key}_tt_edge_half_step"] = e, h
        out[f"{key}_tu_edge"], out[f"{key}_tu_edge_half_step"] = u, hu
    is_tt = (dyn == TT) & ((L < out["dyn_tt_edge"]) | ~np.isfinite(out["dyn_tt_edge"]))
    out["fit"] = line_fit(L[is_tt], sel["theta_mean"].values[is_tt])
    out["tt_points"] = int(is_tt.sum())
    a3 = sel["A_mean"].sel(q=3).values
    out["A3_max"] = float(np.nanmax(np.abs(a3))) if np.any(np.isfinite(a3)) else math.nan
    return out


def start(out, log):
    """A study's output folder (created) and its log (print, flushed, by default)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out, log or (lambda m: print(m, flush=True))


def study_main(doc: str, default_out: Path, run, argv=None):
    """The command line of a sweep study: --quick, --out, --overwrite, --workers; calls run(quick, out, ...)."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the few-point check of the conclusion (a test)")
    ap.add_argument("--out", default=None, help=f"output folder (default {default_out}; with --quick its quick/)")
    ap.add_argument("--overwrite", action="store_true", help="recompute sweep files that exist")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    return run(a.quick, default_out_dir(a.out, default_out, a.quick), a.overwrite, a.workers)


def default_out_dir(out, default, quick: bool) -> str:
    """The output folder: as given, else the study's results folder, or its quick/ subfolder with --quick (so that
    a quick run never replaces or mixes with the committed results)."""
    if out:
        return str(out)
    return str(Path(default) / "quick") if quick else str(default)


def write_commented_csv(path, rows, command: str, fieldnames=None) -> None:
    """A study's csv with its command as the first line, ``# <command>`` (what ``commented_csv`` reads back)."""
    with open(path, "w", newline="") as fh:
        fh.write(f"# {command}\n")
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if fieldnames is None else fieldnames)
        w.writeheader()
        w.writerows(rows)


def commented_csv(path) -> tuple[str, list[dict]]:
    """(the command, the rows) of a study's csv whose first line is ``# <command>``."""
    with open(path, newline="") as fh:
        lines = fh.readlines()
    if lines and lines[0].startswith("#"):
        return lines[0][1:].strip(), list(csv.DictReader(lines[1:]))
    return "", list(csv.DictReader(lines))


def fmt(x, f="{:.3f}") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f.format(x)


def cores_note() -> str:
    return f"{os.cpu_count()} cores"
