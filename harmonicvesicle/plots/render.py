"""Simulated movies: the equatorial sections of a run drawn as phase-contrast microscope frames.

Stage: a consumer of a run file (with its modes, ``output.modes = true``). Each record's equatorial
section r(pi/2, phi) (:func:`harmonicvesicle.observe.section.equatorial_radius`, the 3D origin at the frame
centre, x along the columns = the flow direction, y up = against the rows) is drawn as

    I(x) = I0 (1 + g x/L) [1 + P(d(x))] + noise,

* d the signed distance to the contour (negative inside), taken along the local normal,
  d = (rho - r(phi)) / sqrt(1 + (r'/r)^2) (exact on the contour, first order off it);
* P the edge profile (:func:`edge_profile`): a step of depth ``contrast`` (the darker interior of a
  vesicle with a denser inner solution) blurred by a Gaussian point-spread function of ``blur_px``,
  plus the phase-contrast halo, a bright Gaussian ring of height ``halo`` just outside the membrane,
  blurred by the same function;
* uneven illumination, a linear gradient g across the frame width L (``illumination``);
* pixel noise: Gaussian, standard deviation ``noise`` times the background I0 (a camera's read and
  shot noise at a few thousand photo-electrons per pixel), then quantised to 16 bits with I0 = 20000
  counts.

Extra objects (``neighbours``: discs (x_um, y_um, radius_um) drawn with the same profile) put another
vesicle or a bead in the frame. The stack is written as an ImageJ TIFF with the pixel size and the
frame interval in its metadata, atomically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harmonicvesicle.errors import ParameterError

__all__ = ["RenderSettings", "edge_profile", "render_contours", "render_run", "write_stack", "BACKGROUND_COUNTS"]

BACKGROUND_COUNTS = 20000.0


@dataclass(frozen=True)
class RenderSettings:
    """What the simulated microscope looks like (see the module docstring)."""

    pixel_size_um: float = 0.2
    size_px: int = 512
    noise: float = 0.02            # pixel noise, standard deviation / background
    blur_px: float = 1.5           # Gaussian point-spread function, standard deviation
    contrast: float = 0.4          # interior darker by this fraction of the background
    halo: float = 0.3              # height of the bright halo outside (fraction of the background)
    halo_offset_px: float = 2.0    # distance of the halo's crest outside the membrane
    halo_width_px: float = 1.5     # its Gaussian width before the blur
    illumination: float = 0.2      # linear change of the background across the frame
    seed: int = 0

    def __post_init__(self):
        checks = (("--pixel-size", self.pixel_size_um, 1e-4, 100.0), ("--noise", self.noise, 0.0, 1.0),
                  ("--blur", self.blur_px, 0.3, 20.0), ("--contrast", self.contrast, 0.01, 0.95),
                  ("--halo", self.halo, 0.0, 2.0), ("--halo-offset", self.halo_offset_px, 0.0, 50.0),
                  ("--halo-width", self.halo_width_px, 0.2, 50.0), ("--illumination", self.illumination, 0.0, 1.0))
        for name, v, lo, hi in checks:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ParameterError(name, v, f"{lo:g} .. {hi:g}")
        if not (isinstance(self.size_px, int) and 32 <= self.size_px <= 8192):
            raise ParameterError("--size", self.size_px, "an integer 32 .. 8192 pixels")


def edge_profile(d, settings: RenderSettings, extra_blur_px: float = 0.0):
    """P(d): the drawn intensity relative to the background across the membrane (d in px, negative inside),
    blurred by the point-spread function and, with ``extra_blur_px``, by a further Gaussian (the analysis's
    smoothing; the blurs add in quadrature along the normal)."""
    from scipy.special import erf

    d = np.asarray(d, dtype=np.float64)
    s = math.sqrt(settings.blur_px ** 2 + extra_blur_px ** 2)
    step = -settings.contrast * 0.5 * (1.0 - erf(d / (math.sqrt(2.0) * s)))
    wh = math.sqrt(settings.halo_width_px ** 2 + s ** 2)
    halo = settings.halo * (settings.halo_width_px / wh) * np.exp(-0.5 * ((d - settings.halo_offset_px) / wh) ** 2)
    return step + halo


class _Grid:
    """Pixel geometry of a square frame: polar coordinates of every pixel centre about the frame centre (um)."""

    def __init__(self, st: RenderSettings, centre_um=(0.0, 0.0)):
        n = st.size_px
        p = st.pixel_size_um
        c = (np.arange(n) + 0.5 - n / 2.0) * p
        self.x = np.broadcast_to(c[None, :] - centre_um[0], (n, n))
        self.y = np.broadcast_to(-c[:, None] - centre_um[1], (n, n))      # y up: against the rows
        self.rho = np.hypot(self.x, self.y)
        self.phi = np.mod(np.arctan2(self.y, self.x), 2 * np.pi)
        self.xs = np.broadcast_to(c[None, :], (n, n))
        self.illum = 1.0 + st.illumination * c[None, :] / (n * p)


def render_contours(radius_phi, settings: RenderSettings, *, neighbours=(), rng=None, grid=None, centre_um=(0.0, 0.0)):
    """One frame (uint16, size x size) of a contour r(phi_j) [um] sampled at phi_j = 2 pi j/M about the frame
    centre (+ ``centre_um``), with discs ``neighbours`` [(x, y, radius) in um from the frame centre]."""
    st = settings
    g = grid or _Grid(st, centre_um)
    r = np.asarray(radius_phi, dtype=np.float64)
    d = signed_distance(r, g, st.pixel_size_um)
    prof = edge_profile(d, st)
    for (xn, yn, rn) in neighbours:
        dn = (np.hypot(g.x - xn + 0.0, g.y - yn + 0.0) - rn) / st.pixel_size_um
        prof = prof + edge_profile(dn, st)
    img = BACKGROUND_COUNTS * g.illum * (1.0 + prof)
    if st.noise > 0:
        rng = rng if rng is not None else np.random.default_rng(st.seed)
        img = img + rng.normal(0.0, st.noise * BACKGROUND_COUNTS, img.shape)
    return np.clip(np.rint(img), 0, 65535).astype(np.uint16)


def signed_distance(radius_phi, grid, pixel_size_um: float, band_px: float = 12.0):
    """Signed distance [px] of every pixel centre to the closed contour r(phi_j) (negative inside).

    First d = (rho - r(phi)) / sqrt(1 + (r'/r)^2) (exact on the contour); within ``band_px`` of it the
    foot point is then found by Newton steps on |X - C(phi)|^2 (C(phi) = r(phi) e_r, its derivatives from
    the Fourier series of the samples), so that the drawn edge profile is the same across the membrane
    everywhere along it, whatever the curvature."""
    g = grid
    r = np.asarray(radius_phi, dtype=np.float64)
    M = r.size
    k = np.fft.rfftfreq(M, 1.0 / M)
    rf = np.fft.rfft(r)
    fine = 8 * M
    scale = fine / M
    rr = np.fft.irfft(rf, fine) * scale
    d1 = np.fft.irfft(1j * k * rf, fine) * scale
    d2 = np.fft.irfft(-(k ** 2) * rf, fine) * scale

    def at(tab, phi):
        pos = np.mod(phi, 2 * np.pi) / (2 * np.pi) * fine
        i0 = np.floor(pos).astype(np.int64)
        f = pos - i0
        i0 %= fine
        return tab[i0] * (1 - f) + tab[(i0 + 1) % fine] * f

    rp, drp = at(rr, g.phi), at(d1, g.phi)
    d = (g.rho - rp) / np.sqrt(1.0 + (drp / rp) ** 2) / pixel_size_um
    near = np.abs(d) < band_px
    X, Y = g.x[near], g.y[near]
    phi = g.phi[near]
    for _ in range(4):
        c, s = np.cos(phi), np.sin(phi)
        R, R1, R2 = at(rr, phi), at(d1, phi), at(d2, phi)
        cx, cy = R * c, R * s
        tx, ty = R1 * c - R * s, R1 * s + R * c
        ax, ay = (R2 - R) * c - 2 * R1 * s, (R2 - R) * s + 2 * R1 * c
        ex, ey = X - cx, Y - cy
        f1 = -(ex * tx + ey * ty)
        f2 = tx * tx + ty * ty - (ex * ax + ey * ay)
        step = np.where(f2 > 0, f1 / np.where(f2 > 0, f2, 1.0), 0.0)
        phi = phi - np.clip(step, -0.2, 0.2)
    c, s = np.cos(phi), np.sin(phi)
    R = at(rr, phi)
    dist = np.hypot(X - R * c, Y - R * s) / pixel_size_um
    sign = np.sign(d[near])
    out = d.copy()
    out[near] = sign * dist
    return out


def blank_frame(settings: RenderSettings, *, neighbours=(), rng=None):
    """A frame without the vesicle (background, illumination, noise, optional other objects)."""
    st = settings
    g = _Grid(st)
    prof = np.zeros((st.size_px, st.size_px))
    for (xn, yn, rn) in neighbours:
        prof = prof + edge_profile((np.hypot(g.x - xn, g.y - yn) - rn) / st.pixel_size_um, st)
    img = BACKGROUND_COUNTS * g.illum * (1.0 + prof)
    if st.noise > 0:
        rng = rng if rng is not None else np.random.default_rng(st.seed)
        img = img + rng.normal(0.0, st.noise * BACKGROUND_COUNTS, img.shape)
    return np.clip(np.rint(img), 0, 65535).astype(np.uint16)


def run_sections(run_path, realization: int = 0, every: int = 1, max_frames: int | None = None, n_phi: int = 512):
    """(times [s], sections r(pi/2, phi) [um] (n, n_phi), sample interval [s]) of a run file with modes."""
    import xarray as xr

    from harmonicvesicle.observe import equatorial_radius, uniform_phi
    from harmonicvesicle.plots.report import load_run

    ds = load_run(run_path)
    if not all(v in ds for v in ("modes", "mode_l", "mode_m")):
        raise ParameterError("RUN", str(run_path), None,
                             f"{run_path} holds no mode amplitudes: rendering needs the shape, not only theta and "
                             "A_q; run the scene with output.modes = true")
    if not (isinstance(realization, int) and 0 <= realization < ds.sizes["realization"]):
        raise ParameterError("--realization", realization, f"0 .. {ds.sizes['realization'] - 1}")
    if not (isinstance(every, int) and every >= 1):
        raise ParameterError("--every", every, "an integer >= 1")
    u = ds["modes"].transpose("realization", "time", "mode").values[realization, ::every]
    t = ds["time"].values[::every]
    if max_frames is not None:
        if not (isinstance(max_frames, int) and max_frames >= 1):
            raise ParameterError("--max-frames", max_frames, "an integer >= 1")
        u, t = u[:max_frames], t[:max_frames]
    lm = np.stack([ds["mode_l"].values, ds["mode_m"].values], axis=1).astype(np.int64)
    r0 = float(ds.attrs["r0_um"])
    ok = np.all(np.isfinite(u), axis=1)
    sec = np.full((u.shape[0], n_phi), np.nan)
    if np.any(ok):
        sec[ok] = equatorial_radius(lm, u[ok], uniform_phi(n_phi), r0)
    dt = float(t[1] - t[0]) if t.size > 1 else float(ds["time"].values[0])
    if isinstance(ds, xr.Dataset):
        ds.close()
    return t, sec, dt


def render_sections(sections, settings: RenderSettings, *, neighbours=(), progress=None):
    """Frames (n, size, size) uint16 of sections (n, M) [um]; a non-finite section gives a frame without the
    vesicle (a run's realisation that stopped)."""
    st = settings
    half = 0.5 * st.size_px * st.pixel_size_um
    big = np.nanmax(sections) if np.any(np.isfinite(sections)) else 0.0
    if big + 3 * st.blur_px * st.pixel_size_um >= half:
        raise ParameterError("--size", st.size_px, None,
                             f"the vesicle ({big:.3g} um at most from its centre) does not fit in {st.size_px} pixels "
                             f"of {st.pixel_size_um:g} um: raise --size or --pixel-size")
    rng = np.random.default_rng(st.seed)
    grid = _Grid(st)
    out = np.empty((sections.shape[0], st.size_px, st.size_px), dtype=np.uint16)
    for i, r in enumerate(sections):
        if np.all(np.isfinite(r)):
            out[i] = render_contours(r, st, neighbours=neighbours, rng=rng, grid=grid)
        else:
            out[i] = blank_frame(st, neighbours=neighbours, rng=rng)
        if progress is not None:
            progress(i)
    return out


def write_stack(frames, path, *, pixel_size_um: float, frame_interval_s: float, overwrite: bool = False,
                description: str = "") -> Path:
    """An ImageJ TIFF stack (TYX, uint16) with the pixel size (um) and frame interval (s), written atomically."""
    import tifffile

    from harmonicvesicle.io import atomic_write

    path = Path(path)
    if path.exists() and not overwrite:
        raise ParameterError("-o", str(path), None, f"{path} exists; pass --overwrite to replace it")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ParameterError("-o", str(path), None, f"cannot write {path}: directory {parent} does not exist")
    meta = {"unit": "um", "finterval": float(frame_interval_s), "axes": "TYX"}
    if description:
        meta["Info"] = description

    def write(tmp):
        tifffile.imwrite(tmp, np.asarray(frames), imagej=True, resolution=(1.0 / pixel_size_um, 1.0 / pixel_size_um),
                         metadata=meta)

    return atomic_write(path, write, fsync=True)


def render_run(run_path, out_path, settings: RenderSettings = RenderSettings(), *, realization: int = 0,
               every: int = 1, max_frames: int | None = None, neighbours=(), overwrite: bool = False):
    """``harmonicvesicle render``: the run's sections as a TIFF stack. Returns (path, number of frames, interval)."""
    out = Path(out_path)
    if out.exists() and not overwrite:
        raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
    t, sec, dt = run_sections(run_path, realization, every, max_frames)
    frames = render_sections(sec, settings, neighbours=neighbours)
    info = (f"harmonicvesicle render of {Path(run_path).name}: realisation {realization}, every {every} record(s), "
            f"first frame at t = {t[0]:g} s; noise {settings.noise:g}, blur {settings.blur_px:g} px, contrast "
            f"{settings.contrast:g}, halo {settings.halo:g}, illumination {settings.illumination:g}")
    write_stack(frames, out, pixel_size_um=settings.pixel_size_um, frame_interval_s=dt, overwrite=overwrite,
                description=info)
    return out, frames.shape[0], dt, float(t[0])
