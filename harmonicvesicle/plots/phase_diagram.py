"""Phase diagrams of the sweeps: the regime map of a reduced-model sweep and of a spectral sweep (noise free, or
the time fractions of a noisy one), the experiments' dividers.

Stage: plots (after the sweeps; it reads their datasets). May import: numpy, matplotlib (lazily, Agg),
observe and io through their packages, and the sweeps' public names; the sweeps never import it (the cli
calls it)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from harmonicvesicle.io import atomic_write
from harmonicvesicle.observe import REGIME_COLORS, REGIME_FLAG_MEANINGS, TR, TT, TU, UNDETERMINED


def experimental_dividers(S):
    """docs/physics.md section 5: TT below Lambda = 1.32 (all S); TR/TU near Lambda = 1.32 + 0.3 S^0.35 (S > 0.75)."""
    S = np.asarray(S, dtype=float)
    return np.full_like(S, 1.32), np.where(S > 0.75, 1.32 + 0.3 * S ** 0.35, np.nan)


# ------------------------------------------------------------------ reduced-model sweeps
def plot_sweep(ds, path: str | os.PathLike, *, empirical: bool = False):
    """Phase diagram (2 axes) or regime/psi profile (1 axis) with the computed boundaries."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap

    axes = json.loads(ds.attrs["axes"])
    var = "regime_empirical" if empirical else "regime"
    codes = [-1, 0, 1, 2, 3]
    names = REGIME_FLAG_MEANINGS.split()
    cmap = ListedColormap([REGIME_COLORS[c] for c in codes])
    norm = BoundaryNorm(np.arange(-1.5, 4.5, 1.0), cmap.N)
    fig, ax = plt.subplots(figsize=(10, 5.5))
    markers = {"tt": ("k", "TT boundary (stable psi>0, Theta>0 fixed point)"),
               "negative_psi": ("m", "boundary of stable psi<0 fixed points"),
               "theta_negative": ("c", "boundary of stable psi>0, Theta<0 fixed points")}
    if len(axes) == 2:
        x, y = axes
        X = ds[x].values
        Y = ds[y].values
        Z = ds[var].transpose(y, x).values
        ax.pcolormesh(X, Y, Z, cmap=cmap, norm=norm, shading="nearest")
        if ds[x].attrs.get("spacing") == "log":
            ax.set_xscale("log")
        if ds[y].attrs.get("spacing") == "log":
            ax.set_yscale("log")
        for kind, (c, label) in markers.items():
            kx, ky = f"boundary_{kind}_{x}", f"boundary_{kind}_{y}"
            if kx in ds and ds[kx].size:
                ax.plot(ds[kx].values, ds[ky].values, ".", color=c, ms=1.5, label=label)
        for kind, style, label in (("hopf", "w-", "Hopf line (trace = 0)"),
                                   ("saddle_node", "y-", "saddle-node line (det = 0)")):
            if f"{kind}_line_S" in ds and ds[f"{kind}_line_S"].size:
                Ss, Ls = ds[f"{kind}_line_S"].values, ds[f"{kind}_line_Lambda"].values
                sel = (Ls >= Y.min()) & (Ls <= Y.max()) if y == "Lambda" else (Ls >= X.min()) & (Ls <= X.max())
                px, py = (Ss, Ls) if x == "S" else (Ls, Ss)
                ax.plot(px[sel], py[sel], style[0] + ".", ms=1.0, label=label)
        ax.set_xlabel(f"{x} [{ds[x].attrs['units']}]")
        ax.set_ylabel(f"{y} [{ds[y].attrs['units']}]")
    else:
        x = axes[0]
        X = ds[x].values
        R = ds[var].values
        ax.plot(X, ds["psi_mean"].values, "k-", lw=1, label="mean psi")
        ax.fill_between(X, ds["psi_mean"] - ds["psi_rms"], ds["psi_mean"] + ds["psi_rms"], color="k", alpha=0.15,
                        label="mean +- rms")
        for i in range(X.size):
            lo = X[i] if i == 0 else 0.5 * (X[i - 1] + X[i])
            hi = X[i] if i == X.size - 1 else 0.5 * (X[i] + X[i + 1])
            ax.axvspan(lo, hi, color=REGIME_COLORS[int(R[i])], alpha=0.35, lw=0)
        for kind, (c, label) in markers.items():
            kx = f"boundary_{kind}_{x}"
            if kx in ds:
                for v in ds[kx].values:
                    ax.axvline(v, color=c, lw=1)
        if ds[x].attrs.get("spacing") == "log":
            ax.set_xscale("log")
        ax.set_xlabel(f"{x} [{ds[x].attrs['units']}]")
        ax.set_ylabel("psi [rad]")
    from matplotlib.patches import Patch

    handles = [Patch(color=REGIME_COLORS[c], label=n) for c, n in zip(codes, names)]
    h2, l2 = ax.get_legend_handles_labels()
    ax.legend(handles=handles + h2, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), markerscale=6)
    fixed = json.loads(ds.attrs["fixed_parameters"])
    ax.set_title(f"{ds.attrs['model'].upper()} ({'empirical rule' if empirical else 'dynamical'}); "
                 + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()), fontsize=9)
    fig.tight_layout()
    path = Path(path)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130, format=path.suffix[1:] or "png"))
    finally:
        plt.close(fig)
    return path


# ------------------------------------------------------------------ spectral sweeps
def plot_spectral_sweep(ds, path, *, dividers: bool = False):
    """Regime map (noise free) or, with noise, the time fractions blended and per class, with dividers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = json.loads(ds.attrs["axes"])
    noise = bool(int(ds.attrs.get("noise", 1)))
    title = f"spectral model ({'with noise' if noise else 'noise free'}); {ds.attrs['flow_kind']}"
    fixed = json.loads(ds.attrs["fixed_parameters"])
    if fixed:
        title += "; " + ", ".join(f"{k} = {v}" for k, v in fixed.items())
    if len(axes) == 2:
        x, y = axes
        if noise:
            fig = _fractions_2d(ds, x, y, title, dividers)
        else:
            fig = _regimes_2d(ds, x, y, title, dividers)
    else:
        fig = _profile_1d(ds, axes[0], noise, title)
    fig.tight_layout()
    path = Path(path)
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130, format=path.suffix[1:] or "png"))
    finally:
        plt.close(fig)
    return path


def _draw_dividers(ax, ds, x, y, dividers):
    if not dividers or {x, y} != {"S", "Lambda"}:
        return
    Sv = ds["S"].values
    Sf = np.geomspace(Sv.min(), Sv.max(), 200) if ds["S"].attrs.get("spacing") == "log" else \
        np.linspace(Sv.min(), Sv.max(), 200)
    tt, tu = experimental_dividers(Sf)
    for L, style, lab in ((tt, "k--", "experiments: TT/TR, Lambda = 1.32"),
                          (tu, "k-", "experiments: TR/TU, Lambda = 1.32 + 0.3 S^0.35")):
        px, py = (Sf, L) if x == "S" else (L, Sf)
        ax.plot(px, py, style, lw=1.5, label=lab)


def _setup(ax, ds, x, y):
    if ds[x].attrs.get("spacing") == "log":
        ax.set_xscale("log")
    if ds[y].attrs.get("spacing") == "log":
        ax.set_yscale("log")
    ax.set_xlabel(f"{x} [{ds[x].attrs.get('units', '1')}]")
    ax.set_ylabel(f"{y} [{ds[y].attrs.get('units', '1')}]")


def _fractions_2d(ds, x, y, title, dividers):
    """Noisy, two axes: the time fractions blended (letters: the most frequent regime), and one map per class."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb
    from matplotlib.patches import Patch

    names = REGIME_FLAG_MEANINGS.split()
    X, Y = ds[x].values.astype(float), ds[y].values.astype(float)
    fig, axs = plt.subplots(2, 2, figsize=(12, 10))
    frac = ds["time_fraction"].transpose(y, x, "regime_class").values
    rgb = np.zeros(frac.shape[:2] + (3,))
    cols = [np.array(to_rgb(REGIME_COLORS[c])) for c in (TT, TR, TU)]
    f = np.nan_to_num(frac)
    tot = f.sum(axis=-1, keepdims=True)
    f = np.where(tot > 0, f / np.where(tot > 0, tot, 1), 0)
    for j in range(3):
        rgb += f[..., j, None] * cols[j]
    rgb[tot[..., 0] == 0] = to_rgb(REGIME_COLORS[-1])
    ax = axs[0, 0]
    ax.pcolormesh(X, Y, rgb, shading="nearest")
    reg = ds["regime"].transpose(y, x).values
    rf = ds["realization_fraction"].transpose(y, x, "regime_class").values
    for iy in range(Y.size):
        for ix in range(X.size):
            c = int(reg[iy, ix])
            lab = {TT: "T", TR: "R", TU: "U"}.get(c, "?")
            share = np.nanmax(rf[iy, ix]) if np.any(np.isfinite(rf[iy, ix])) else np.nan
            ax.text(X[ix], Y[iy], lab if not np.isfinite(share) or share >= 0.999 else f"{lab}{share:.1f}"[0:4],
                    ha="center", va="center", fontsize=5.5, color="k")
    _setup(ax, ds, x, y)
    _draw_dividers(ax, ds, x, y, dividers)
    ax.set_title("time fractions blended (TT blue, TR orange, TU green);\nletter: most frequent "
                 "realisation regime, with its share where not unanimous", fontsize=8)
    handles = [Patch(color=REGIME_COLORS[c], label=names[c + 1]) for c in (TT, TR, TU, UNDETERMINED)]
    h2, l2 = ax.get_legend_handles_labels()
    ax.legend(handles=handles + h2, fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3)
    for ax, (j, c) in zip((axs[0, 1], axs[1, 0], axs[1, 1]), enumerate((TT, TR, TU))):
        m = ax.pcolormesh(X, Y, frac[..., j], shading="nearest", vmin=0, vmax=1, cmap="viridis")
        fig.colorbar(m, ax=ax, fraction=0.046)
        _setup(ax, ds, x, y)
        _draw_dividers(ax, ds, x, y, dividers)
        ax.set_title(f"fraction of time in {names[c + 1]}", fontsize=9)
    fig.suptitle(title, fontsize=9)
    return fig


def _regimes_2d(ds, x, y, title, dividers):
    """Noise free, two axes: the regime map."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    names = REGIME_FLAG_MEANINGS.split()
    X, Y = ds[x].values.astype(float), ds[y].values.astype(float)
    fig, ax = plt.subplots(figsize=(10, 5.5))
    codes = [-1, 0, 1, 2, 3]
    cmap = ListedColormap([REGIME_COLORS[c] for c in codes])
    norm = BoundaryNorm(np.arange(-1.5, 4.5, 1.0), cmap.N)
    ax.pcolormesh(X, Y, ds["regime"].transpose(y, x).values, cmap=cmap, norm=norm, shading="nearest")
    _setup(ax, ds, x, y)
    _draw_dividers(ax, ds, x, y, dividers)
    handles = [Patch(color=REGIME_COLORS[c], label=n) for c, n in zip(codes, names)]
    h2, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + h2, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(title, fontsize=9)
    return fig


def _profile_1d(ds, x, noise, title):
    """One axis: theta (mean +- rms) over the regime bands, and the fractions (noisy) or the period."""
    import matplotlib.pyplot as plt

    names = REGIME_FLAG_MEANINGS.split()
    ds = ds.sortby(x)
    X = ds[x].values.astype(float)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    a1.plot(X, ds["theta_mean"].values, "k-", lw=1, label="mean theta")
    a1.fill_between(X, ds["theta_mean"] - ds["theta_rms"], ds["theta_mean"] + ds["theta_rms"], color="k",
                    alpha=0.15, label="mean +- rms")
    R = ds["regime"].values
    for i in range(X.size):
        lo = X[i] if i == 0 else 0.5 * (X[i - 1] + X[i])
        hi = X[i] if i == X.size - 1 else 0.5 * (X[i] + X[i + 1])
        a1.axvspan(lo, hi, color=REGIME_COLORS[int(R[i])], alpha=0.35, lw=0)
    a1.set_ylabel("theta [rad]")
    a1.legend(fontsize=7)
    if noise:
        for j, c in enumerate((TT, TR, TU)):
            a2.plot(X, ds["time_fraction"].values[:, j], "-o", ms=3, color=REGIME_COLORS[c],
                    label=f"time in {names[c + 1]}")
            a2.plot(X, ds["realization_fraction"].values[:, j], ":s", ms=3, color=REGIME_COLORS[c],
                    label=f"realisations in {names[c + 1]}")
        a2.set_ylabel("fraction")
        a2.set_ylim(-0.02, 1.02)
    else:
        a2.plot(X, ds["period"].values, "k.-", label="period [tau]")
        a2.set_ylabel("period [tau]")
    a2.legend(fontsize=7)
    if ds[x].attrs.get("spacing") == "log":
        a2.set_xscale("log")
    a2.set_xlabel(f"{x} [{ds[x].attrs.get('units', '1')}]")
    fig.suptitle(title, fontsize=9)
    return fig
