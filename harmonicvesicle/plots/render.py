"""Simulated movies: the equatorial sections of a run drawn as phase-contrast microscope frames.

Stage: a consumer of a run file (with its modes, ``output.modes = true``). Each record's equatorial
section r(pi/2, phi) (:func:`harmonicvesicle.observe.section.equatorial_radius`, the 3D origin at the frame
centre, x along the columns = the flow direction, y up = against the rows) is drawn as

    I(x) = I0 (1 + g x/L) [1 + (G_s * O)(x)] + noise,

* O the object: a step of depth ``contrast`` inside the contour (the darker interior of a vesicle with a denser
  inner solution) plus the phase-contrast halo, a bright Gaussian ring of height ``halo`` and width
  ``halo_width_px`` at ``halo_offset_px`` outside the membrane (a function of the distance to the contour along
  its normal);
* G_s the optics' point-spread function, a 2-D Gaussian of standard deviation s = ``blur_px``, convolved with the
  object over the plane (as a microscope blurs it: a curved edge moves toward its centre of curvature, which the
  analysis's blur correction undoes) and sampled at the pixel centres (no pixel box). How
  (:func:`render_contours`): on a grid ``ss`` times finer than the pixels, O is drawn already blurred in 2-D by a
  sub-pixel s0 = min(0.5, s/2) px (:func:`_local_blur`: the straight profile blurred by s0 at the distance
  shifted toward the centre of curvature by (s0^2/2) k' and its width times 1 - s0^2 k'^2/4, k' the curvature of
  the parallel curve through the point; exact to second order in s0 k'), which leaves it smooth enough to sample
  (ss chosen so that the aliasing is below exp(-12)), then convolved with the 2-D Gaussian of sqrt(s^2 - s0^2)
  (separable) and taken at the pixel centres. A straight edge's profile is :func:`edge_profile`; a disc's is the
  2-D convolution of its object to below 1e-5 of the background from 8 px radius on
  (``tests/integration/test_render_blur.py``);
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
    """P(d): the drawn intensity relative to the background across a straight membrane (d in px, negative inside),
    blurred by the point-spread function and, with ``extra_blur_px``, by a further Gaussian (the analysis's
    smoothing; the blurs add in quadrature). Across a curved membrane the frame's profile is this one shifted
    toward the centre of curvature by (s^2/2) k to first order in the curvature k (the 2-D blur)."""
    d = np.asarray(d, dtype=np.float64)
    return _object_profile(d, settings, math.sqrt(settings.blur_px ** 2 + extra_blur_px ** 2))


def _object_profile(d, settings: RenderSettings, s):
    """The object's profile (step + halo) across a straight membrane, blurred along the normal by s px (a number or
    an array like d)."""
    from scipy.special import erfc

    st = settings
    step = -st.contrast * 0.5 * erfc(d / (math.sqrt(2.0) * s))
    wh = np.sqrt(st.halo_width_px ** 2 + np.square(s))
    halo = st.halo * (st.halo_width_px / wh) * np.exp(-0.5 * ((d - st.halo_offset_px) / wh) ** 2)
    return step + halo


def _presmoothing(blur_px: float):
    """(s0, ss, s1): the sub-pixel blur drawn with the object (:func:`_local_blur`), the supersampling factor and
    the 2-D blur that completes it (s0^2 + s1^2 = blur_px^2). The sampled grid of spacing 1/ss aliases the product
    of the object's spectrum (at most exp(-k^2 s0^2/2)) and the kernel's (exp(-k^2 s1^2/2)) at k = 2 pi ss by at
    most exp(-(2 pi ss)^2 s0^2 s1^2 / (2 blur^2)): ss is the least with that below exp(-12)."""
    s0 = min(0.5, blur_px / 2.0)
    s1 = math.sqrt(blur_px ** 2 - s0 ** 2)
    ss = max(1, math.ceil(math.sqrt(24.0) * blur_px / (2.0 * math.pi * s0 * s1)))
    return s0, ss, s1


class _Grid:
    """Pixel geometry of a square frame: polar coordinates of every pixel centre about the frame centre (um), and
    those of the supersampled grid (padded by the blur kernel's reach) the object is drawn on."""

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
        self.s0, self.ss, self.s1 = _presmoothing(st.blur_px)
        self.pad = math.ceil(5.0 * self.s1) + 1
        m = (n + 2 * self.pad) * self.ss
        u = 0.5 - self.pad + np.arange(m) / self.ss                       # sample points, px: pixel n at ss (n + pad)
        cu = (u - n / 2.0) * p
        self.sub_x = np.broadcast_to(cu[None, :] - centre_um[0], (m, m))
        self.sub_y = np.broadcast_to(-cu[:, None] - centre_um[1], (m, m))
        self.sub_rho = np.hypot(self.sub_x, self.sub_y)
        self.sub_phi = np.mod(np.arctan2(self.sub_y, self.sub_x), 2 * np.pi)

    def blur(self, obj):
        """The supersampled object convolved with the 2-D Gaussian of s1 (separable, the sampled kernel normalised,
        reaching 5 s1) and taken at the pixel centres (n, n)."""
        from scipy.ndimage import gaussian_filter1d

        n, ss, a = self.x.shape[0], self.ss, self.ss * self.pad
        rows = gaussian_filter1d(obj, self.s1 * ss, axis=0, mode="constant", truncate=5.0)[a:a + n * ss:ss]
        return gaussian_filter1d(rows, self.s1 * ss, axis=1, mode="constant", truncate=5.0)[:, a:a + n * ss:ss]


def _band_px(st: RenderSettings, s0: float) -> tuple[float, float]:
    """(inside, outside): beyond these distances from the contour [px] the object blurred by s0 is its constant
    (inside -contrast, outside 0) to below 1e-9 of the background: the step's erfc within 6.5 s0, the halo's Gaussian
    within wh sqrt(2 ln(halo/1e-9)) of its crest, plus s0 for the curvature shift."""
    wh = math.sqrt(st.halo_width_px ** 2 + s0 ** 2)
    reach = wh * math.sqrt(2.0 * math.log(max(st.halo, 1e-9) / 1e-9))
    step = 6.5 * s0
    return max(step, reach - st.halo_offset_px) + s0, max(step, st.halo_offset_px + reach) + s0


def _local_blur(d, k, st: RenderSettings, s0: float):
    """The object's profile at signed distances d [px] from a contour of curvature k [1/px] at the foot point, blurred
    in 2-D by s0: a point at distance d lies on the parallel curve of curvature k' = k/(1 + k d), and the distance to
    the contour of the point moved by a 2-D Gaussian of s0 is d + s0^2 k'/2 on average with the variance
    s0^2 (1 - s0^2 k'^2/2), Gaussian to second order in s0 k' (for a circle, rho' = |rho e + xi|, expanded), so the
    blurred profile is the straight one of that width at the shifted distance. (1 + k d is kept above 1/4: nearer to
    the centre of curvature the profile is the interior's constant.)"""
    kp = k / np.maximum(1.0 + k * d, 0.25)
    return _object_profile(d + 0.5 * s0 ** 2 * kp, st, s0 * np.sqrt(np.maximum(1.0 - 0.5 * (s0 * kp) ** 2, 0.5)))


def _object(radius_phi, st: RenderSettings, g: _Grid, neighbours=()):
    """The object O on the supersampled grid, blurred in 2-D by s0 (:func:`_local_blur`): the contour's within
    :func:`_band_px` of it, the discs' everywhere."""
    s0 = g.s0
    if radius_phi is None:
        obj = np.zeros(g.sub_x.shape)
    else:
        d, kappa, near = _distance_and_curvature(radius_phi, g.sub_x, g.sub_y, g.sub_rho, g.sub_phi,
                                                 st.pixel_size_um, _band_px(st, s0))
        obj = np.where(d < 0, -st.contrast, 0.0)
        obj[near] = _local_blur(d[near], kappa[near], st, s0)
    for (xn, yn, rn) in neighbours:
        dn = (np.hypot(g.sub_x - xn + 0.0, g.sub_y - yn + 0.0) - rn) / st.pixel_size_um
        obj = obj + _local_blur(dn, st.pixel_size_um / max(rn, 1e-12), st, s0)
    return obj


def render_contours(radius_phi, settings: RenderSettings, *, neighbours=(), rng=None, grid=None, centre_um=(0.0, 0.0)):
    """One frame (uint16, size x size) of a contour r(phi_j) [um] sampled at phi_j = 2 pi j/M about the frame
    centre (+ ``centre_um``), with discs ``neighbours`` [(x, y, radius) in um from the frame centre]: the object
    blurred by the 2-D Gaussian PSF (module docstring)."""
    st = settings
    g = grid or _Grid(st, centre_um)
    prof = g.blur(_object(np.asarray(radius_phi, dtype=np.float64), st, g, neighbours))
    return _to_counts(prof, st, g, rng)


def _to_counts(prof, st: RenderSettings, g: _Grid, rng):
    img = BACKGROUND_COUNTS * g.illum * (1.0 + prof)
    if st.noise > 0:
        rng = rng if rng is not None else np.random.default_rng(st.seed)
        img = img + rng.normal(0.0, st.noise * BACKGROUND_COUNTS, img.shape)
    return np.clip(np.rint(img), 0, 65535).astype(np.uint16)


def _distance_and_curvature(radius_phi, X, Y, rho, phi, pixel_size_um: float, band_px: float):
    """(d [px], k [1/px], near): the signed distance of the points (X, Y) [um] to the closed contour r(phi_j)
    (negative inside), the contour's curvature at the foot point (positive where convex) and the mask of the
    points within ``band_px`` of it (a number, or (inside, outside)).

    First d = (rho - r(phi)) / sqrt(1 + (r'/r)^2) (exact on the contour); within ``band_px`` of it the
    foot point is then found by Newton steps on |X - C(phi)|^2 (C(phi) = r(phi) e_r, its derivatives from
    the Fourier series of the samples), so that the drawn edge profile is the same across the membrane
    everywhere along it, whatever the curvature."""
    r = np.asarray(radius_phi, dtype=np.float64)
    M = r.size
    k = np.fft.rfftfreq(M, 1.0 / M)
    rf = np.fft.rfft(r)
    fine = 8 * M
    scale = fine / M
    rr = np.fft.irfft(rf, fine) * scale
    d1 = np.fft.irfft(1j * k * rf, fine) * scale
    d2 = np.fft.irfft(-(k ** 2) * rf, fine) * scale

    tabs = np.stack([rr, d1, d2], axis=1)                  # (fine, 3): one gather per point

    def at(ph):
        pos = ph * (fine / (2 * np.pi))
        i0 = np.floor(pos)
        f = (pos - i0)[:, None]
        i0 = i0.astype(np.int64) % fine
        return (tabs[i0] * (1 - f) + tabs[(i0 + 1) % fine] * f).T

    # d is computed only in the annulus where it can lie within the band: |d| >= |rho - r(phi)| / max sqrt(1 + (r'/r)^2)
    inner, outer = (band_px, band_px) if np.isscalar(band_px) else band_px
    stretch = float(np.max(np.sqrt(1.0 + (d1 / rr) ** 2)))
    cand = (rho > rr.min() - inner * pixel_size_um * stretch) & (rho < rr.max() + outer * pixel_size_um * stretch)
    out = np.where(rho < rr.min(), -2.0 * inner, 2.0 * outer)
    rp, drp, _ = at(phi[cand])
    out[cand] = (rho[cand] - rp) / np.sqrt(1.0 + (drp / rp) ** 2) / pixel_size_um
    near = (out > -inner) & (out < outer)
    Xn, Yn = X[near], Y[near]
    ph = phi[near]
    for _ in range(4):
        c, s = np.cos(ph), np.sin(ph)
        R, R1, R2 = at(np.mod(ph, 2 * np.pi))
        cx, cy = R * c, R * s
        tx, ty = R1 * c - R * s, R1 * s + R * c
        ax, ay = (R2 - R) * c - 2 * R1 * s, (R2 - R) * s + 2 * R1 * c
        ex, ey = Xn - cx, Yn - cy
        f1 = -(ex * tx + ey * ty)
        f2 = tx * tx + ty * ty - (ex * ax + ey * ay)
        step = np.clip(np.where(f2 > 0, f1 / np.where(f2 > 0, f2, 1.0), 0.0), -0.2, 0.2)
        ph = ph - step
        if step.size == 0 or np.max(np.abs(step)) < 1e-13:     # converged (quadratically) to the foot points
            break
    c, s = np.cos(ph), np.sin(ph)
    R, R1, R2 = at(np.mod(ph, 2 * np.pi))
    dist = np.hypot(Xn - R * c, Yn - R * s) / pixel_size_um
    out[near] = np.sign(out[near]) * dist
    kappa = (R ** 2 + 2 * R1 ** 2 - R * R2) / (R ** 2 + R1 ** 2) ** 1.5 * pixel_size_um
    return out, _scatter(kappa, near), near


def _scatter(values, mask):
    out = np.zeros(mask.shape)
    out[mask] = values
    return out


def signed_distance(radius_phi, grid, pixel_size_um: float, band_px: float = 12.0):
    """Signed distance [px] of every pixel centre of ``grid`` to the closed contour r(phi_j) (negative inside);
    Newton steps to the foot point within ``band_px`` (:func:`_distance_and_curvature`)."""
    g = grid
    return _distance_and_curvature(radius_phi, g.x, g.y, g.rho, g.phi, pixel_size_um, band_px)[0]


def blank_frame(settings: RenderSettings, *, neighbours=(), rng=None, grid=None):
    """A frame without the vesicle (background, illumination, noise, optional other objects)."""
    st = settings
    g = grid or _Grid(st)
    prof = g.blur(_object(None, st, g, neighbours)) if neighbours else np.zeros((st.size_px, st.size_px))
    return _to_counts(prof, st, g, rng)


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
            out[i] = blank_frame(st, neighbours=neighbours, rng=rng, grid=grid)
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
