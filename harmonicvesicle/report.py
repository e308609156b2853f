"""Report of a finished run: figures as in the experiments and a short text summary.

Stage: report (reads the netCDF file the run wrote; knows nothing of the integrator).

Figures (PNG, in the output directory):

* ``timeline.png``: theta(t) and A_2, A_3, A_4 (t) of realisation 0, flow segments shaded and labelled
  with their regime by the experiments' rule;
* ``spectra.png``: per segment, the fluctuation spectrum <(A_q - <A_q>)^2> beside the thermal
  prediction eps(q) with the segment's mean tension and the exact projection of the 3D spectrum;
* ``contours.png``: equatorial contours of realisation 0 at a few times of each segment.

Text: ``summary.txt`` with, per segment and realisation, the regime, mean and rms theta and the period.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

REGIME_NAMES = {-1: "undetermined", 0: "TT", 1: "TR", 2: "TU"}
SEGMENT_COLORS = ["#4477aa22", "#ee773322", "#22883322", "#aa337722", "#66ccee22"]


def _segments(ds):
    starts = ds["segment_start_s"].values
    ends = ds["segment_end_s"].values
    return list(zip(starts, ends))


def summary_text(ds) -> str:
    scene = json.loads(ds.attrs.get("scene", "{}"))
    lines = [f"harmonicvesicle run report: {scene.get('name') or ds.attrs.get('title', '')}",
             f"complete: {'yes' if int(ds.attrs.get('complete', 0)) else 'NO (partial file)'}",
             f"vesicle: r0 = {scene.get('vesicle', {}).get('radius_um')} um, excess area "
             f"{scene.get('vesicle', {}).get('excess_area')}, lambda = {scene.get('vesicle', {}).get('viscosity_contrast')}, "
             f"kappa = {scene.get('vesicle', {}).get('bending_rigidity_kT')} kT; "
             f"q_max = {scene.get('model', {}).get('q_max')}, noise = {scene.get('model', {}).get('noise')}, "
             f"{ds.sizes.get('realization', 1)} realisation(s)", ""]
    header = f"{'segment':>7} {'t [s]':>15} {'S':>8} {'Lambda':>7} {'real.':>5} {'regime':>12} " \
             f"{'<theta>':>8} {'rms':>7} {'period [s]':>11}"
    lines.append(header)
    for j, (a, b) in enumerate(_segments(ds)):
        for e in range(ds.sizes.get("realization", 1)):
            reg = int(ds["regime"].values[e, j]) if "regime" in ds else -1
            lines.append(f"{j:>7} {a:7.1f}-{b:<7.1f} {float(ds['segment_S'].values[j]):8.3g} "
                         f"{float(ds['segment_Lambda'].values[j]):7.3g} {e:>5} {REGIME_NAMES.get(reg, reg):>12} "
                         f"{float(ds['theta_mean'].values[e, j]):8.3f} {float(ds['theta_rms'].values[e, j]):7.3f} "
                         f"{float(ds['period'].values[e, j]):11.4g}")
    if "realization_status" in ds:
        st = ds["realization_status"].values
        if np.any(st != 0):
            lines += ["", f"realisations that stopped early (status): {[int(x) for x in st]}",
                      ds.attrs.get("status", "")]
    return "\n".join(lines) + "\n"


def write_report(path: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> list[Path]:
    """Write the figures and summary.txt for the run file ``path``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import xarray as xr

    path = Path(path)
    out = Path(out_dir) if out_dir else path.with_suffix("").parent / (path.stem + "_report")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    segs = _segments(ds)
    t = ds["time"].values
    # timeline
    fig, axs = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    th = ds["theta"].values[0]
    A = ds["A"].values[0]
    axs[0].plot(t, th, "k-", lw=0.6)
    axs[0].set_ylabel("theta [rad]")
    axs[0].set_ylim(-math.pi / 2, math.pi / 2)
    for q, c in ((2, "C0"), (3, "C1"), (4, "C2")):
        if q < A.shape[1]:
            axs[1].plot(t, A[:, q], color=c, lw=0.6, label=f"A_{q}")
    axs[1].set_ylabel("A_q [um]")
    axs[1].set_xlabel("t [s]")
    axs[1].legend(fontsize=8, loc="upper right")
    for j, (a, b) in enumerate(segs):
        for ax in axs:
            ax.axvspan(a, b, color=SEGMENT_COLORS[j % len(SEGMENT_COLORS)], lw=0)
        reg = int(ds["regime"].values[0, j]) if "regime" in ds else -1
        axs[0].text(0.5 * (a + b), 1.35, f"{REGIME_NAMES.get(reg, '?')}  (Lambda {float(ds['segment_Lambda'].values[j]):.2f})",
                    ha="center", fontsize=9)
    fig.suptitle("theta(t) and A_q(t) of realisation 0 (segments shaded, regime by the experiments' rule)",
                 fontsize=10)
    fig.tight_layout()
    written.append(_save(fig, out / "timeline.png"))
    plt.close(fig)
    # spectra
    n_seg = len(segs)
    fig, axs = plt.subplots(1, n_seg, figsize=(4 * n_seg, 3.6), squeeze=False)
    q = ds["q"].values
    for j in range(n_seg):
        ax = axs[0, j]
        sel = q >= 2
        ax.loglog(q[sel], ds["A_fluctuation"].values[j, sel], "ko", ms=3, label="simulated a_q^2")
        if "eps_thermal" in ds and np.any(np.isfinite(ds["eps_thermal"].values[j, sel])):
            ax.loglog(q[sel], ds["eps_thermal"].values[j, sel], "C0-", label="eps(q), mean tension")
        for var, style, label in (("eps_projected", "C1--", "thermal 3D spectrum projected"),
                                  ("eps_projected_simulated", "C2:", "simulated 3D spectrum projected")):
            if var in ds:
                y = np.where(ds[var].values[j, sel] > 0, ds[var].values[j, sel], np.nan)   # 0 beyond q_max
                if np.any(np.isfinite(y)):
                    ax.loglog(q[sel], y, style, label=label)
        reg = int(ds["regime"].values[0, j]) if "regime" in ds else -1
        ax.set_title(f"segment {j}: {REGIME_NAMES.get(reg, '?')}, sigma = {float(ds['tension_mean'].values[j]):.3g}",
                     fontsize=9)
        ax.set_xlabel("q")
        if j == 0:
            ax.set_ylabel("um^2")
            ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(_save(fig, out / "spectra.png"))
    plt.close(fig)
    # contours
    if "contour_radius" in ds:
        rad = ds["contour_radius"].values        # (segment, snapshot, phi), realisation 0
        phi = ds["contour_phi"].values
        fig, axs = plt.subplots(1, n_seg, figsize=(3.2 * n_seg, 3.4), squeeze=False,
                                subplot_kw={"aspect": "equal"})
        for j in range(n_seg):
            ax = axs[0, j]
            for k in range(rad.shape[1]):
                r = rad[j, k]
                if np.all(np.isfinite(r)):
                    ax.plot(np.append(r * np.cos(phi), r[0]), np.append(r * np.sin(phi), 0.0), lw=0.8)
            ax.axhline(0, color="0.8", lw=0.5)
            ax.axvline(0, color="0.8", lw=0.5)
            reg = int(ds["regime"].values[0, j]) if "regime" in ds else -1
            ax.set_title(f"segment {j}: {REGIME_NAMES.get(reg, '?')}", fontsize=9)
        fig.suptitle("equatorial contours of realisation 0 (flow along x; um)", fontsize=10)
        fig.tight_layout()
        written.append(_save(fig, out / "contours.png"))
        plt.close(fig)
    txt = out / "summary.txt"
    txt.write_text(summary_text(ds))
    written.append(txt)
    return written


def _save(fig, path: Path) -> Path:
    tmp = path.with_name("." + path.name + ".part.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    return path
