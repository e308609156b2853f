"""Measured vesicles: microscope frames and contour files through the project's own observers.

Stage: a front end beside the run. It turns a movie of the equatorial section (multi-page TIFF, a
folder of frames, or another format an installed imageio plugin reads) or a file of contour points
into the records a run writes (theta(t), A_q(t) about the centroid), analyses them with the run's
own analysis (:func:`harmonicvesicle.runtime.run.analyse`: the experiments' regime rule, mean and
fluctuation spectra, periods, intermittency) and writes a file with the layout of a run
(:class:`harmonicvesicle.io.writer.RunWriter`), so that ``harmonicvesicle report`` and every study read it.

Geometry and conventions
------------------------
* Image axes: x along the columns (the flow direction), y up, i.e. against the rows
  (``y = -row * pixel``); theta is counter-clockwise from x, as in a run. ``--y-down`` flips y for a
  camera mounted the other way.
* Contour detection (:func:`detect_contour`), per frame:

  1. flat field: the frame is block-averaged (``block`` x ``block`` pixels) and a smooth background,
     a cubic polynomial in x and y, is fitted to the blocks with every object (blocks further than 4
     robust standard deviations from the fit, dilated) masked out, a few passes; the frame is divided by
     it, so that uneven illumination (a tilted lamp, vignetting) leaves a flat field n = I/B - 1;
  2. polarity: the interior is darker than the background (phase contrast with a denser inner
     solution) or brighter; ``auto`` takes the sign of the larger object area;
  3. candidates: the connected dark (or bright) regions of the block-averaged field; the vesicle is
     chosen by the **selection rule**: with a seed point, the region that contains it; without, the
     largest region whose centroid lies within ``central_fraction`` (1/3) of the smaller frame side from
     the frame centre. A neighbouring object elsewhere in the frame is therefore never taken;
  4. the sub-pixel contour: in a window around the region, n is smoothed by a Gaussian of
     ``smoothing_px`` (1 px) and cut at half the interior contrast, -c/2, by marching squares
     (:func:`skimage.measure.find_contours`); among the closed contours the same rule chooses again.
     The phase-contrast halo (a bright ring outside) lies above the background and does not cross the
     level; a small dark speck is smaller than the vesicle and is not chosen. The vertices are then
     refined by Newton steps on the cubic spline of the smoothed field (marching squares interpolates
     linearly, a bias of up to 0.1 px on a blurred edge);
  5. the radius about the polygon's centroid at ``n_phi`` uniform angles (exact ray-polygon
     intersections); a contour that is not star-shaped about its centroid is not a vesicle section.

* The contour is the half-contrast level, not the membrane itself: where a halo or an asymmetric edge
  profile puts that level off the membrane, the contour is the membrane moved along its normal by a
  constant d0 (about -1 px for the default render), which changes A_0 by d0 and the other A_q only at
  second order (about 2 A_2^2 d0/R^2 for A_4).
* A frame without a closed contour that the rule accepts (no vesicle, the vesicle cut by the frame
  border, not star-shaped, an unreadable frame) is **recorded as missing**: its theta and A_q are NaN,
  ``frame_missing`` is 1 and ``frame_status`` says why. It is never dropped nor interpolated. The
  statistics of a segment use its finite frames; the period (winding of theta, spectral test),
  which needs uniform sampling, uses the longest stretch of consecutive finite frames
  (``period_frames``).
* The contour-noise floor. White pixel noise of standard deviation sigma (in units of the local
  background), smoothed by the Gaussian of width s (px), moves the contour along its normal by
  delta = dn/g (g the slope of the smoothed field across the edge, per px); along the contour delta has
  the correlation sigma^2/(4 pi s^2 g^2) exp(-ds^2/(4 s^2)). The two-sided coefficient r_q of a contour
  of radius R (px) therefore gets the variance

      V_q = p^2 sigma^2 I / (8 pi^(5/2) s g^2) exp(-(q s/R)^2)     [um^2, p the pixel size]

  with I the integral of ds/rho^2 along the contour (2 pi/R for a circle of radius R), independent of the shape's own r_q, so ``<A_q^2>`` measured = ``<A_q^2>`` true + V_q. The analysis
  records the prediction from the measured pixel noise and edge slope (``contour_noise_floor_predicted``)
  and an estimate from the spectrum alone (:func:`estimate_noise_floor`: a q^-beta tail, beta >= 3, plus
  the floor's shape fitted to ``<A_q^2>`` at q >= max(6, q_obs/2), ``contour_noise_floor``).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from harmonicvesicle import __version__
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.measured.noise import contour_length_factor, estimate_noise_floor, predicted_noise_floor
from harmonicvesicle.measured.records import MeasuredRecords
from harmonicvesicle.measured.settings import (FRAME_OK, FRAME_STATUS, IMAGE_SUFFIXES, MAX_RADIUS_UM, MIN_RADIUS_UM,
                                               NO_CONTOUR, NO_POINTS, NOT_STAR_SHAPED, TOUCHES_BORDER, UNREADABLE,
                                               DetectionSettings)
from harmonicvesicle.measured.summary import measured_summary

__all__ = ["DetectionSettings", "FRAME_STATUS", "FrameSource", "open_frames", "detect_contour", "polar_radius",
           "analyse_frames", "analyse_contours", "read_contour_file", "write_measured", "analyse_input",
           "estimate_noise_floor", "predicted_noise_floor", "contour_length_factor", "MeasuredRecords",
           "IMAGE_SUFFIXES"]


# ------------------------------------------------------------------ frame sources
class FrameSource:
    """Frames of a movie, one at a time: ``n_frames``, ``read(i)`` (a 2-D float array, or None with
    ``errors[i]`` when the frame cannot be read), and what the file says of the pixel size [um] and
    the frame interval [s] (None where it does not say)."""

    def __init__(self, path, n_frames, reader, pixel_size_um=None, frame_interval_s=None, names=None,
                 notes=()):
        self.path = Path(path)
        self.n_frames = int(n_frames)
        self._reader = reader
        self.pixel_size_um = pixel_size_um
        self.frame_interval_s = frame_interval_s
        self.names = names
        self.notes = list(notes)
        self.errors: dict[int, str] = {}

    def read(self, i: int):
        try:
            a = self._reader(i)
        except Exception as e:          # a damaged frame is a missing record, not the end of the analysis
            self.errors[i] = " ".join(str(e).split()) or type(e).__name__
            return None
        if a is None:
            self.errors.setdefault(i, "no data")
            return None
        a = np.asarray(a)
        if a.ndim == 3 and a.shape[-1] in (3, 4):
            a = a[..., :3].mean(axis=-1)
        if a.ndim != 2:
            self.errors[i] = f"not a 2-D grey or colour image (shape {a.shape})"
            return None
        return a.astype(np.float32, copy=False)


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def _tiff_pixel_size(tf) -> float | None:
    """um per pixel from a TIFF's resolution tags (ImageJ unit micron/um, or centimetre/inch)."""
    try:
        page = tf.pages[0]
        tag = page.tags.get("XResolution")
        if tag is None:
            return None
        num, den = tag.value
        ppu = num / den if den else 0.0
        if not ppu > 0:
            return None
        unit_tag = page.tags.get("ResolutionUnit")
        unit = int(unit_tag.value) if unit_tag is not None else 2
        ij = tf.imagej_metadata or {}
        ij_unit = str(ij.get("unit", "")).lower().replace("\\u00b5", "u").replace("µ", "u")
        if ij_unit in ("um", "micron", "microns", "micrometer", "micrometre"):
            return 1.0 / ppu
        if ij_unit in ("nm", "nanometer", "nanometre"):
            return 1e-3 / ppu
        if unit == 3:
            return 1e4 / ppu
        if unit == 2 and not ij:
            return None          # the default 72 dpi of most writers says nothing about a microscope
        return None
    except Exception:
        return None


def _open_tiff(path: Path) -> FrameSource:
    import tifffile

    class _Collect(logging.Handler):
        def __init__(self):
            super().__init__(logging.WARNING)
            self.messages = []

        def emit(self, record):
            self.messages.append(record.getMessage())

    log = logging.getLogger("tifffile")
    level, propagate = log.level, log.propagate
    seen = _Collect()
    log.addHandler(seen)               # its warnings about a damaged file become our one line
    log.propagate = False
    log.setLevel(logging.WARNING)
    try:
        try:
            tf = tifffile.TiffFile(path)
        except Exception as e:
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: cannot be read as TIFF ({' '.join(str(e).split())})") from None
        pages = tf.pages
        n_pages = len(pages)
    finally:
        log.removeHandler(seen)
        log.setLevel(level)
        log.propagate = propagate
    if n_pages < 1:
        raise ParameterError("INPUT", str(path), None, f"{path}: the TIFF holds no image")
    ij = tf.imagej_metadata or {}
    interval = ij.get("finterval")
    interval = float(interval) if interval is not None and float(interval) > 0 else None
    px = _tiff_pixel_size(tf)
    expected = int(ij.get("images", n_pages) or n_pages)
    page0 = pages[0]
    notes = []
    size = path.stat().st_size
    if expected > n_pages:
        # an ImageJ stack stores its frames contiguously after the first: the frames whose bytes are in the
        # file are read from there, the others are unreadable (the file was cut short)
        contiguous = getattr(page0, "compression", 1) == 1 and len(page0.dataoffsets) >= 1
        offset = int(page0.dataoffsets[0]) if contiguous else 0
        frame_bytes = int(page0.nbytes) if contiguous else 0
        dtype = page0.dtype.newbyteorder(tf.byteorder)
        shape = page0.shape

        def reader(i):
            if i < n_pages and not contiguous:
                return pages[i].asarray()
            if not contiguous:
                raise OSError("the file ends before this frame")
            with open(path, "rb") as fh:
                fh.seek(offset + i * frame_bytes)
                buf = fh.read(frame_bytes)
            if len(buf) < frame_bytes:
                raise OSError(f"the file ends before this frame (truncated at {size} bytes)")
            return np.frombuffer(buf, dtype=dtype).reshape(shape)

        notes.append(f"{path} declares {expected} frames but its page index ends after {n_pages} (a truncated "
                     "file?)")
        return FrameSource(path, expected, reader, px, interval, notes=notes)

    if seen.messages:
        notes.append(f"{path}: its page index is damaged after page {n_pages} ({seen.messages[0].strip()}); "
                     f"{n_pages} frame(s) read (a truncated file?)")

    def reader(i):
        log.setLevel(logging.CRITICAL)
        try:
            page = pages[i]
            a = page.asarray()
        finally:
            log.setLevel(level)
        spp = int(getattr(page, "samplesperpixel", 1) or 1)
        if a.ndim == 3 and spp > 1 and a.shape[0] == spp:         # colour stored as separate planes
            a = np.moveaxis(a, 0, -1)
        return a

    if n_pages == 1 and page0.ndim == 3 and int(getattr(page0, "samplesperpixel", 1) or 1) == 1:
        try:
            stack = page0.asarray()              # one page holding the whole stack
        except Exception as e:
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: cannot read its image data ({' '.join(str(e).split())}; a truncated "
                                 "file?)") from None
        return FrameSource(path, stack.shape[0], lambda i: stack[i], px, interval, notes=notes)
    return FrameSource(path, n_pages, reader, px, interval, notes=notes)


def open_frames(path) -> FrameSource:
    """The frames of a multi-page TIFF, of a folder of images (sorted by name, numbers numerically), or of
    any file an installed imageio plugin reads as a sequence (e.g. a GIF; a movie where a plugin such as
    pyav is installed). One-line ParameterError naming the file when it cannot be opened."""
    path = Path(path)
    if not path.exists():
        raise ParameterError("INPUT", str(path), None, f"{path}: no such file or folder")
    if path.is_dir():
        files = sorted((p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()),
                       key=_natural_key)
        if not files:
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: the folder holds no image frames ({', '.join(IMAGE_SUFFIXES)})")
        px = interval = None
        if files[0].suffix.lower() in (".tif", ".tiff"):
            try:
                import tifffile

                with tifffile.TiffFile(files[0]) as tf:
                    px = _tiff_pixel_size(tf)
                    iv = (tf.imagej_metadata or {}).get("finterval")
                    interval = float(iv) if iv else None
            except Exception:
                pass

        def reader(i):
            f = files[i]
            if f.suffix.lower() in (".tif", ".tiff"):
                import tifffile

                return tifffile.imread(f)
            import imageio.v3 as iio

            return iio.imread(f)

        return FrameSource(path, len(files), reader, px, interval, names=[f.name for f in files])
    if path.stat().st_size == 0:
        raise ParameterError("INPUT", str(path), None, f"{path}: the file is empty")
    if path.suffix.lower() in (".tif", ".tiff"):
        return _open_tiff(path)
    try:
        import imageio.v3 as iio

        frames = [np.asarray(f) for f in iio.imiter(path)]
    except Exception as e:
        raise ParameterError("INPUT", str(path), None,
                             f"{path}: no installed reader handles this file ({' '.join(str(e).split())}); "
                             "convert it to a multi-page TIFF or a folder of frames") from None
    if not frames:
        raise ParameterError("INPUT", str(path), None, f"{path}: the file holds no frames")
    return FrameSource(path, len(frames), lambda i: frames[i])


# ------------------------------------------------------------------ detection
BACKGROUND_DEGREE = 3          # the smooth background: a polynomial of this degree in x and y


_VANDER: dict = {}
#: the polynomial's terms x^i y^j by total degree: 1, x, y (the plane of the first pass), x^2, x y, y^2, ...
_TERMS = [(i, deg - i) for deg in range(BACKGROUND_DEGREE + 1) for i in range(deg, -1, -1)]


def _vandermonde(shape) -> np.ndarray:
    """The polynomial terms x^i y^j (i + j <= BACKGROUND_DEGREE, _TERMS) on a block grid, x and y in [-0.5, 0.5]
    (the block centres: block k of n at x = k/(n - 1) - 0.5)."""
    V = _VANDER.get(shape)
    if V is None:
        h, w_ = shape
        yy, xx = np.mgrid[0:h, 0:w_]
        xn, yn = (xx / max(w_ - 1, 1) - 0.5).ravel(), (yy / max(h - 1, 1) - 0.5).ravel()
        V = np.stack([xn ** i * yn ** j for i, j in _TERMS], axis=1)
        if len(_VANDER) > 8:
            _VANDER.clear()
        _VANDER[shape] = V
    return V


def _background_at(coef, rows, cols, block: int, low_shape, fallback: float) -> np.ndarray:
    """The fitted background polynomial at full-resolution pixels (rows x cols): pixel c lies at block
    coordinate (c + 0.5)/block - 0.5. Two small einsums (no BLAS: a threaded BLAS on a busy machine makes
    such small products tens of times slower)."""
    if coef is None:
        return np.full((rows.size, cols.size), fallback)
    hb, wb = low_shape
    yn = ((rows + 0.5) / block - 0.5) / max(hb - 1, 1) - 0.5
    xn = ((cols + 0.5) / block - 0.5) / max(wb - 1, 1) - 0.5
    D = BACKGROUND_DEGREE
    Cm = np.zeros((D + 1, D + 1))                     # Cm[j, i]: coefficient of x^i y^j
    for c, (i, j) in zip(coef, _TERMS):
        Cm[j, i] = c
    Yp = yn[:, None] ** np.arange(D + 1)
    Xp = xn[:, None] ** np.arange(D + 1)
    return np.einsum("ri,ci->rc", np.einsum("rj,ji->ri", Yp, Cm), Xp)


def _background(low: np.ndarray):
    """Smooth background of a block-averaged frame with the objects masked: a polynomial of degree
    BACKGROUND_DEGREE in x and y fitted to the pixels that are not objects (pixels further than 4 robust
    standard deviations from the fit, dilated by one block); a plane first, from the half of the pixels
    nearest the median, then up to four passes until the mask settles. Returns (background, residual
    low/B - 1, robust residual scale, coefficients). A polynomial is exact for a linear or quadratic
    illumination (a tilted lamp, vignetting), where a masked smoothing is biased across the hole."""
    from scipy import ndimage as ndi

    V = _vandermonde(low.shape)
    z = low.ravel()
    med = float(np.median(z))
    B = np.full(low.shape, med if med > 0 else 1.0)
    # start from the half of the pixels closest to the median (the objects, dark interior or bright halo,
    # are the farthest), then mask what the fit does not explain
    dev = np.abs(z / B.ravel() - 1.0)
    w = dev <= np.median(dev)
    scale = 0.0
    coef_full = None                       # the polynomial (None: the constant median)
    for it in range(5):
        if w.sum() < max(3 * V.shape[1], 0.05 * w.size):      # almost all object: keep the last background
            break
        cols = V[:, :3] if it == 0 else V                      # a plane first, then the full polynomial
        cw = cols[w]
        # normal equations by einsum: these products are tiny, and a threaded BLAS on a busy machine makes
        # them tens of times slower (the columns are scaled to [-0.5, 0.5], the system is well conditioned)
        try:
            coef = np.linalg.solve(np.einsum("ki,kj->ij", cw, cw), np.einsum("ki,k->i", cw, z[w]))
        except np.linalg.LinAlgError:
            break
        Bn = np.einsum("ki,i->k", cols, coef).reshape(low.shape)
        if not np.all(Bn > 0):
            break
        B = Bn
        coef_full = coef if it > 0 else np.r_[coef, np.zeros(V.shape[1] - 3)]
        r = low / B - 1.0
        rb = r.ravel()[w]
        scale = 1.4826 * float(np.median(np.abs(rb - np.median(rb))))
        obj = ndi.binary_dilation(np.abs(r) > max(4.0 * scale, 1e-4), iterations=1)
        w_new = ~obj.ravel()
        if it > 1 and np.array_equal(w_new, w):
            break                                              # the mask is settled: so is the fit
        w = w_new
    r = low / B - 1.0
    return B, r, max(scale, 1e-6), coef_full


def _signed_area(rc: np.ndarray) -> float:
    """Shoelace area of a closed (row, col) polygon in (col, row) axes: negative when the low side is inside."""
    r, c = rc[:, 0], rc[:, 1]
    return 0.5 * float(np.sum(c[:-1] * r[1:] - c[1:] * r[:-1]))


def _polygon_centroid(rc: np.ndarray):
    r, c = rc[:, 0], rc[:, 1]
    cross = c[:-1] * r[1:] - c[1:] * r[:-1]
    a = 0.5 * cross.sum()
    if a == 0:
        return float(r.mean()), float(c.mean())
    return float(((r[:-1] + r[1:]) * cross).sum() / (6 * a)), float(((c[:-1] + c[1:]) * cross).sum() / (6 * a))


def _contains(rc: np.ndarray, point_rc) -> bool:
    from skimage.measure import points_in_poly

    return bool(points_in_poly(np.asarray([point_rc], dtype=float), rc)[0])


@dataclass
class Detection:
    """One frame's result: status (FRAME_STATUS), contour vertices (row, col) in frame pixels (closed), the
    interior contrast c, the level used, the mean edge slope |grad n| at the contour (per px) and the pixel
    noise of the flat field (robust, from neighbour differences outside the objects)."""

    status: int
    contour: np.ndarray | None = None
    contrast: float = math.nan
    level: float = math.nan
    slope: float = math.nan
    noise: float = math.nan
    polarity: str = ""


def _choose(candidates, shape, settings: DetectionSettings, seed_rc):
    """The selection rule on candidates [(area, (row, col) centroid, contains(point) -> bool)]."""
    if not candidates:
        return None
    if seed_rc is not None:
        inside = [c for c in candidates if c[2](seed_rc)]
        return max(inside, key=lambda c: c[0]) if inside else None
    cy, cx = (shape[0] - 1) / 2.0, (shape[1] - 1) / 2.0
    lim = settings.central_fraction * min(shape)
    central = [c for c in candidates if math.hypot(c[1][0] - cy, c[1][1] - cx) <= lim]
    return max(central, key=lambda c: c[0]) if central else None


def detect_contour(frame: np.ndarray, settings: DetectionSettings = DetectionSettings(),
                   estimate_noise: bool = False) -> Detection:
    """The vesicle's contour in one frame (module docstring, steps 1-4); a Detection with a status."""
    from scipy import ndimage as ndi
    from skimage.measure import find_contours, label, regionprops

    img = np.asarray(frame, dtype=np.float32)
    H, W = img.shape
    b = int(settings.block)
    if H < 4 * b or W < 4 * b:
        raise ParameterError("frame", f"{H} x {W} pixels", f"at least {4 * b} x {4 * b} pixels")
    hb, wb = H // b, W // b
    low = img[:hb * b, :wb * b].reshape(hb, b, wb, b).mean(axis=(1, 3), dtype=np.float64)
    B, r, scale, bcoef = _background(low)
    thr = max(4.0 * scale, 1e-3)
    pol = settings.polarity
    if pol == "auto":
        pol = "dark" if np.sum(r < -thr) >= np.sum(r > thr) else "bright"
    sgn = 1.0 if pol == "dark" else -1.0
    dark = sgn * r < -thr
    lab = label(dark, connectivity=2)
    seed_rc = None if settings.seed_px is None else (float(settings.seed_px[1]), float(settings.seed_px[0]))
    cands = []
    for reg in regionprops(lab):
        area_px = reg.area * b * b
        if area_px < math.pi * settings.min_radius_px ** 2:
            continue
        cr, cc = reg.centroid
        cen = ((cr + 0.5) * b - 0.5, (cc + 0.5) * b - 0.5)
        rows, cols = reg.coords[:, 0], reg.coords[:, 1]

        def has(p, rows=rows, cols=cols):
            return bool(np.any((rows == int(p[0] // b)) & (cols == int(p[1] // b))))

        cands.append((area_px, cen, has, reg))
    pick = _choose(cands, (H, W), settings, seed_rc)
    if pick is None:
        return Detection(NO_CONTOUR, polarity=pol)
    reg = pick[3]
    inner = ndi.binary_erosion(lab == reg.label, iterations=1)
    vals = sgn * r[inner] if np.any(inner) else sgn * r[lab == reg.label]
    c = -float(np.median(vals))
    if not c > 0:
        return Detection(NO_CONTOUR, polarity=pol)
    level = -0.5 * c
    r0, c0, r1, c1 = reg.bbox
    # the level set lies within a block of the region's blocks; the margin adds the smoothing's reach and
    # room for the halo, so that the contour closes inside the window
    margin = int(math.ceil(2 * b + 4 * settings.smoothing_px + 4))
    R0, C0 = max(0, r0 * b - margin), max(0, c0 * b - margin)
    R1, C1 = min(H, r1 * b + margin), min(W, c1 * b + margin)
    roi = img[R0:R1, C0:C1].astype(np.float64)
    Bro = _background_at(bcoef, np.arange(R0, R1), np.arange(C0, C1), b, (hb, wb), float(np.median(B)))
    n = sgn * (roi / Bro - 1.0)
    ns = ndi.gaussian_filter(n, settings.smoothing_px, mode="nearest")
    cands2 = []
    for cont in find_contours(ns, level):
        if cont.shape[0] < 8 or not np.allclose(cont[0], cont[-1]):
            continue
        a = _signed_area(cont)
        if a >= 0 or -a < math.pi * settings.min_radius_px ** 2:     # a bright hole, or too small
            continue
        full = cont + np.array([R0, C0])
        cands2.append((-a, _polygon_centroid(full), lambda p, full=full: _contains(full, p), full))
    pick2 = _choose(cands2, (H, W), settings, seed_rc)
    if pick2 is None:
        # the region was found but its contour is open: cut by the frame border (or by the window)
        touches = R0 == 0 or C0 == 0 or R1 == H or C1 == W
        return Detection(TOUCHES_BORDER if touches else NO_CONTOUR, contrast=c, level=level, polarity=pol)
    poly = pick2[3]
    slope = math.nan
    if settings.refine:
        poly, slope = _refine(ns, poly - np.array([R0, C0]), level)
        poly = poly + np.array([R0, C0])
    noise = math.nan
    if estimate_noise:
        bg = ~ndi.binary_dilation(np.abs(r) > thr, iterations=2)
        mask = np.kron(bg, np.ones((b, b), dtype=bool))
        sub = mask[R0:min(R1, hb * b), C0:min(C1, wb * b)]
        nn = n[:sub.shape[0], :sub.shape[1]]
        d = (nn[:, 1:] - nn[:, :-1])[sub[:, 1:] & sub[:, :-1]]
        if d.size > 100:
            noise = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2.0)
    return Detection(FRAME_OK, poly, c, level, slope, noise, pol)


def _refine(ns: np.ndarray, poly: np.ndarray, level: float, iterations: int = 2):
    """Newton steps of the vertices along the gradient of the cubic spline of ns to the level; returns the
    refined closed polygon and the mean |grad| at it (per px)."""
    from scipy import ndimage as ndi

    coef = ndi.spline_filter(ns, order=3, mode="mirror")
    p = poly[:-1].copy()
    h = 0.25
    g = None
    for _ in range(iterations):
        pts = np.concatenate([p, p + [h, 0], p - [h, 0], p + [0, h], p - [0, h]]).T
        v = ndi.map_coordinates(coef, pts, order=3, prefilter=False, mode="mirror").reshape(5, -1)
        gr = (v[1] - v[2]) / (2 * h)
        gc = (v[3] - v[4]) / (2 * h)
        g2 = gr * gr + gc * gc
        ok = g2 > 1e-12
        step = np.where(ok, (v[0] - level) / np.where(ok, g2, 1.0), 0.0)
        step = np.clip(step, -1.0 / np.sqrt(np.maximum(g2, 1e-12)), 1.0 / np.sqrt(np.maximum(g2, 1e-12)))
        p = p - np.stack([step * gr, step * gc], axis=1)
        g = np.sqrt(g2)
    return np.vstack([p, p[:1]]), float(np.mean(g)) if g is not None else math.nan


def polar_radius(xy: np.ndarray, n_phi: int):
    """Radius of a closed polygon (K, 2) about its area centroid at the angles 2 pi j/n_phi (exact ray-polygon
    intersections): (radius (n_phi,), centroid (2,)); radius None when the polygon is not star-shaped about
    its centroid or degenerate."""
    p = np.asarray(xy, dtype=np.float64)
    if p.shape[0] >= 2 and np.allclose(p[0], p[-1]):
        p = p[:-1]
    if p.shape[0] < 3 or not np.all(np.isfinite(p)):
        return None, None
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = 0.5 * cross.sum()
    if not abs(a) > 0:
        return None, None
    if a < 0:
        p = p[::-1]
        x, y = p[:, 0], p[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        a = -a
    xc = float(((x + xn) * cross).sum() / (6 * a))
    yc = float(((y + yn) * cross).sum() / (6 * a))
    q = p - [xc, yc]
    ang = np.unwrap(np.arctan2(q[:, 1], q[:, 0]))
    d = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
    if np.any(d <= 0) or abs(ang[-1] + d[-1] - ang[0] - 2 * np.pi) > 1e-6:
        return None, None
    # vertex k spans [ang_k, ang_k + d_k); targets 2 pi j/n mapped into [ang_0, ang_0 + 2 pi)
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    t = ang[0] + np.mod(phi - ang[0], 2 * np.pi)
    k = np.clip(np.searchsorted(ang, t, side="right") - 1, 0, len(ang) - 1)
    P = q[k]
    D = np.roll(q, -1, axis=0)[k] - P
    u = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    num = P[:, 0] * D[:, 1] - P[:, 1] * D[:, 0]
    den = u[:, 0] * D[:, 1] - u[:, 1] * D[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        rad = num / den
    if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
        return None, None
    return rad, np.array([xc, yc])



def _check_positive(name, value, what):
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, what) from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(name, value, what)
    return v


def _resolve_scale(src_value, user_value, name, what, path, ignore_metadata):
    """The user's value, the file's, and their agreement (1 %)."""
    user = _check_positive(name, user_value, what)
    if user is not None and src_value is not None and not ignore_metadata:
        if abs(user - src_value) > 0.01 * src_value:
            raise ParameterError(name, user, None,
                                 f"{name} = {user:g} disagrees with {path}, which says {src_value:g} "
                                 f"({what.split(';')[0]}); give the file's value, or pass --ignore-metadata to use "
                                 f"{user:g}")
    value = user if user is not None else src_value
    if value is None:
        raise ParameterError(name, None, None, f"{path} does not say its {what.split(';')[0]}; give {name}")
    return float(value)


def _check_radius(rec_radius, pixel_size, path):
    """A vesicle's equivalent radius must be plausible: a wrong pixel size (nm for um, a binned camera) shows."""
    good = np.all(np.isfinite(rec_radius), axis=1)
    if not np.any(good):
        return
    req = float(np.median(np.sqrt(np.mean(rec_radius[good] ** 2, axis=1))))
    if not MIN_RADIUS_UM <= req <= MAX_RADIUS_UM:
        raise ParameterError("--pixel-size", pixel_size, None,
                             f"--pixel-size = {pixel_size:g} um makes the vesicle in {path} {req:.4g} um in radius, "
                             f"outside the plausible {MIN_RADIUS_UM:g} .. {MAX_RADIUS_UM:g} um: give the pixel size "
                             "in um per pixel of the image (after any binning)")


def _detect_range(source: FrameSource, lo: int, hi: int, settings: DetectionSettings, px: float, ysign: float,
                  noise_every: int):
    """Frames lo..hi-1 of a source: (status, radius [um], centroid, contrast, slope, noise, shapes, errors)."""
    n, m = hi - lo, settings.n_phi
    status = np.zeros(n, dtype=np.int32)
    radius = np.full((n, m), np.nan)
    cen = np.full((n, 2), np.nan)
    contrast, slope, noise = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    shapes = [None] * n
    for k, i in enumerate(range(lo, hi)):
        frame = source.read(i)
        if frame is None:
            status[k] = UNREADABLE
            continue
        shapes[k] = frame.shape
        det = detect_contour(frame, settings, estimate_noise=(i % max(1, noise_every) == 0))
        status[k] = det.status
        contrast[k], slope[k], noise[k] = det.contrast, det.slope, det.noise
        if det.status != FRAME_OK:
            continue
        xy = np.stack([det.contour[:, 1] * px, ysign * det.contour[:, 0] * px], axis=1)
        rad, c = polar_radius(xy, m)
        if rad is None:
            status[k] = NOT_STAR_SHAPED
            continue
        radius[k], cen[k] = rad, c
    return status, radius, cen, contrast, slope, noise, shapes, dict(source.errors)


def _detect_worker(path, lo, hi, settings, px, ysign, noise_every):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _detect_range(open_frames(path), lo, hi, settings, px, ysign, noise_every)


def analyse_frames(source: FrameSource, *, pixel_size_um=None, frame_interval_s=None, settings=DetectionSettings(),
                   y_down: bool = False, ignore_metadata: bool = False, start_time_s: float = 0.0,
                   noise_every: int = 10, workers: int = 1) -> MeasuredRecords:
    """Detect the vesicle in every frame and sample its radius about the centroid (um). Frames without an
    accepted contour are kept as missing records (status, NaN radius). ``workers`` > 1 shares the frames
    among processes (each reads its own contiguous range; the result does not depend on their number)."""
    px = _resolve_scale(source.pixel_size_um, pixel_size_um, "--pixel-size", "pixel size in um per pixel; > 0",
                        source.path, ignore_metadata)
    dt = _resolve_scale(source.frame_interval_s, frame_interval_s, "--frame-interval",
                        "frame interval in s; > 0", source.path, ignore_metadata)
    if not (isinstance(workers, int) and workers >= 1):
        raise ParameterError("--workers", workers, "an integer >= 1")
    n = source.n_frames
    ysign = 1.0 if y_down else -1.0
    workers = min(workers, max(1, n // 16))
    if workers == 1:
        parts = [_detect_range(source, 0, n, settings, px, ysign, noise_every)]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        bounds = np.linspace(0, n, workers + 1).astype(int)
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(_detect_worker, str(source.path), int(bounds[k]), int(bounds[k + 1]), settings, px,
                              ysign, noise_every) for k in range(workers)]
            parts = [f.result() for f in futs]
    status = np.concatenate([p_[0] for p_ in parts])
    radius = np.concatenate([p_[1] for p_ in parts])
    cen = np.concatenate([p_[2] for p_ in parts])
    contrast, slope, noise = (np.concatenate([p_[k] for p_ in parts]) for k in (3, 4, 5))
    shapes = [s_ for p_ in parts for s_ in p_[6]]
    errors = {}
    for p_ in parts:
        errors.update(p_[7])
    source.errors.update(errors)
    first = next((s_ for s_ in shapes if s_ is not None), None)
    if first is None:
        why = next(iter(source.errors.values()), "no frame")
        raise ParameterError("INPUT", str(source.path), None,
                             f"{source.path}: no frame could be read ({why})")
    for i, s_ in enumerate(shapes):
        if s_ is not None and s_ != first:
            status[i] = UNREADABLE
            radius[i], cen[i] = np.nan, np.nan
            source.errors[i] = f"frame size {s_} differs from the first frame's {first}"
    _check_radius(radius, px, source.path)
    notes = list(source.notes)
    if source.errors:
        bad = sorted(source.errors)
        notes.append(f"{len(bad)} frame(s) of {source.path} could not be read (first: frame {bad[0]}: "
                     f"{source.errors[bad[0]]}); recorded as missing")
    t = start_time_s + dt * np.arange(n)
    st = {**asdict(settings), "y_axis": "down" if y_down else "up"}
    return MeasuredRecords(t, status, radius, cen, str(source.path), px, dt, "frames", st, contrast, slope, noise,
                           notes)


# ------------------------------------------------------------------ contour files
def read_contour_file(path, *, pixel_size_um=None):
    """Contour points per frame from a CSV or netCDF file: (frames {index: (K, 2) array in um or None},
    times {index: s} or None, unit note).

    CSV: a header row naming the columns ``frame`` and either ``x_um, y_um`` or ``x_px, y_px`` (pixels:
    give --pixel-size), optionally ``time_s``; one row per contour point, the points of a frame in order
    along the contour. A frame listed with empty coordinates, or a frame index skipped between the first
    and the last, is a frame without a contour (missing). netCDF: variables ``x`` and ``y`` of dims
    (frame, point), NaN-padded, with ``units`` "um" or "pixel", optionally ``time`` (frame) in s.
    """
    path = Path(path)
    if not path.exists():
        raise ParameterError("INPUT", str(path), None, f"{path}: no such file")
    if path.stat().st_size == 0:
        raise ParameterError("INPUT", str(path), None, f"{path}: the contour file is empty")
    suffix = path.suffix.lower()
    frames: dict[int, np.ndarray | None] = {}
    times: dict[int, float] = {}
    if suffix in (".nc", ".nc4", ".cdf", ".netcdf"):
        import netCDF4

        try:
            nc = netCDF4.Dataset(path, "r")
        except Exception as e:
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: cannot be read as netCDF ({' '.join(str(e).split())})") from None
        with nc:
            for v in ("x", "y"):
                if v not in nc.variables:
                    raise ParameterError("INPUT", str(path), None,
                                         f"{path}: a netCDF contour file needs variables x and y (frame, point); "
                                         f"{v} is missing")
            X = np.asarray(nc.variables["x"][:].filled(np.nan) if hasattr(nc.variables["x"][:], "filled")
                           else nc.variables["x"][:], dtype=float)
            Y = np.asarray(nc.variables["y"][:].filled(np.nan) if hasattr(nc.variables["y"][:], "filled")
                           else nc.variables["y"][:], dtype=float)
            units = str(getattr(nc.variables["x"], "units", "um")).lower()
            if "time" in nc.variables:
                tt = np.asarray(nc.variables["time"][:], dtype=float)
                times = {i: float(tt[i]) for i in range(tt.size)}
        if X.ndim != 2 or X.shape != Y.shape or X.size == 0:
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: x and y must be non-empty (frame, point) arrays of one shape "
                                 f"(got {X.shape} and {Y.shape})")
        for i in range(X.shape[0]):
            ok = np.isfinite(X[i]) & np.isfinite(Y[i])
            frames[i] = np.stack([X[i, ok], Y[i, ok]], axis=1) if ok.sum() >= 3 else None
        in_px = units in ("pixel", "pixels", "px")
    else:
        import csv

        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        rows = [r for r in rows if r and any(c.strip() for c in r)]
        if not rows:
            raise ParameterError("INPUT", str(path), None, f"{path}: the contour file is empty")
        head = [h.strip().lower() for h in rows[0]]
        if "frame" not in head or not ({"x_um", "y_um"} <= set(head) or {"x_px", "y_px"} <= set(head)):
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: the first row must name the columns frame and x_um, y_um (or x_px, y_px); "
                                 f"found {', '.join(head) or 'nothing'}")
        in_px = "x_um" not in head
        ix, iy = head.index("x_px" if in_px else "x_um"), head.index("y_px" if in_px else "y_um")
        ifr, it = head.index("frame"), (head.index("time_s") if "time_s" in head else None)
        pts: dict[int, list] = {}
        for ln, r in enumerate(rows[1:], start=2):
            try:
                fr = int(r[ifr])
            except (ValueError, IndexError):
                raise ParameterError("INPUT", str(path), None,
                                     f"{path}: line {ln}: frame must be an integer index (got {r})") from None
            if fr < 0:
                raise ParameterError("INPUT", str(path), None, f"{path}: line {ln}: frame must be >= 0")
            pts.setdefault(fr, [])
            if it is not None and len(r) > it and r[it].strip():
                try:
                    times[fr] = float(r[it])
                except ValueError:
                    raise ParameterError("INPUT", str(path), None, f"{path}: line {ln}: time_s is not a number") \
                        from None
            xs = r[ix].strip() if len(r) > ix else ""
            ys = r[iy].strip() if len(r) > iy else ""
            if not xs and not ys:
                continue
            try:
                pts[fr].append((float(xs), float(ys)))
            except ValueError:
                raise ParameterError("INPUT", str(path), None,
                                     f"{path}: line {ln}: the coordinates are not numbers ({xs!r}, {ys!r})") from None
        if not pts:
            raise ParameterError("INPUT", str(path), None, f"{path}: the contour file holds no contour points "
                                 "(only a header)")
        for fr in range(min(pts), max(pts) + 1):
            p = pts.get(fr, [])
            frames[fr] = np.asarray(p, dtype=float) if len(p) >= 3 else None
    if all(v is None for v in frames.values()):
        raise ParameterError("INPUT", str(path), None, f"{path}: no frame has a contour (3 points or more)")
    if in_px:
        px = _check_positive("--pixel-size", pixel_size_um, "pixel size in um per pixel; > 0")
        if px is None:
            raise ParameterError("--pixel-size", None, None,
                                 f"{path} gives its contours in pixels; give --pixel-size (um per pixel)")
        frames = {k: (None if v is None else v * px) for k, v in frames.items()}
    return frames, (times or None), ("px" if in_px else "um")


def analyse_contours(path, *, pixel_size_um=None, frame_interval_s=None, n_phi: int = 256,
                     start_time_s: float = 0.0) -> MeasuredRecords:
    """The records of a contour file (:func:`read_contour_file`): radius about the centroid per frame."""
    frames, times, unit = read_contour_file(path, pixel_size_um=pixel_size_um)
    idx = sorted(frames)
    n = len(idx)
    if times is not None and len(times) == n and all(i in times for i in idx):
        t = np.array([times[i] for i in idx])
        if n > 1 and not np.all(np.diff(t) > 0):
            raise ParameterError("INPUT", str(path), None, f"{path}: time_s must increase with the frame index")
        dts = np.diff(t)
        dt = float(np.median(dts)) if n > 1 else _check_positive("--frame-interval", frame_interval_s,
                                                                  "frame interval in s; > 0") or 1.0
        if n > 1 and np.max(np.abs(dts - dt)) > 0.01 * dt:
            raise ParameterError("INPUT", str(path), None,
                                 f"{path}: the frames are not evenly spaced in time (intervals {dts.min():g} .. "
                                 f"{dts.max():g} s); the analysis needs a constant frame interval")
        if frame_interval_s is not None and abs(float(frame_interval_s) - dt) > 0.01 * dt:
            raise ParameterError("--frame-interval", frame_interval_s, None,
                                 f"--frame-interval = {frame_interval_s:g} disagrees with the times of {path} "
                                 f"({dt:g} s)")
    else:
        dt = _check_positive("--frame-interval", frame_interval_s, "frame interval in s; > 0")
        if dt is None:
            raise ParameterError("--frame-interval", None, None, f"{path} has no times; give --frame-interval")
        t = start_time_s + dt * (np.asarray(idx) - idx[0])
    status = np.zeros(n, dtype=np.int32)
    radius = np.full((n, n_phi), np.nan)
    cen = np.full((n, 2), np.nan)
    for k, i in enumerate(idx):
        p = frames[i]
        if p is None:
            status[k] = NO_POINTS
            continue
        rad, c = polar_radius(p, n_phi)
        if rad is None:
            status[k] = NOT_STAR_SHAPED
            continue
        radius[k], cen[k] = rad, c
    if unit == "px":
        _check_radius(radius, pixel_size_um, path)
    else:
        good = np.all(np.isfinite(radius), axis=1)
        if np.any(good):
            req = float(np.median(np.sqrt(np.mean(radius[good] ** 2, axis=1))))
            if not MIN_RADIUS_UM <= req <= MAX_RADIUS_UM:
                raise ParameterError("INPUT", str(path), None,
                                     f"{path}: the contours are {req:.4g} um in radius, outside the plausible "
                                     f"{MIN_RADIUS_UM:g} .. {MAX_RADIUS_UM:g} um: are x_um, y_um in um?")
    return MeasuredRecords(t, status, radius, cen, str(path), pixel_size_um, float(dt), "contours",
                           {"n_phi": n_phi, "coordinates": unit})


# ------------------------------------------------------------------ analysis and the file
def _segments(t: np.ndarray, dt: float, boundaries) -> list[dict]:
    """Segments (start, end] covering the records: the whole recording, or cut at the given times."""
    a, b = float(t[0]) - 0.5 * dt, float(t[-1]) + 0.5 * dt
    cuts = sorted(float(x) for x in (boundaries or ()))
    for x in cuts:
        if not a < x < b:
            raise ParameterError("--segments", x, f"times within the recording, {a:g} .. {b:g} s")
    edges = [a] + cuts + [b]
    return [{"start_s": edges[k], "end_s": edges[k + 1], "strain_rate_per_s": 0.0, "vorticity_per_s": 0.0,
             "S": math.nan, "Lambda": math.nan, "label": f"measured {k}"} for k in range(len(edges) - 1)]


EXTRA_RECORDS = (
    ("frame_missing", "1", "the frame has no accepted vesicle contour (1) or has one (0)",
     "a missing frame's theta and A are NaN; it is recorded, never dropped or interpolated (frame_status says why)"),
    ("frame_status", "1", "result of the contour detection of the frame",
     "codes: " + ", ".join(f"{k} {v}" for k, v in FRAME_STATUS.items())),
    ("contour_area", "um2", "area enclosed by the measured contour", "from the contour samples about the centroid"),
    ("centroid_x", "um", "x of the contour's area centroid in the frame (flow direction)", "from the frame's origin"),
    ("centroid_y", "um", "y of the contour's area centroid in the frame", "from the frame's origin"),
)


def write_measured(rec: MeasuredRecords, out_path, *, q_obs: int = 16, segments_at=None, skip_fraction: float = 0.0,
                   window_s=None, alpha: float = 0.01, overwrite: bool = False, name: str = "") -> Path:
    """Observe the records with the project's observers, analyse them as a run, and write ``out_path`` in a
    run's layout (crash-safe: the file appears complete, atomically, or not at all; an existing file is
    replaced only with ``overwrite``, and only once the new one is complete)."""
    import netCDF4

    from harmonicvesicle.io import PathLock, PathBusyError, fsync_directory
    from harmonicvesicle.observe import contour_observables
    from harmonicvesicle.io import RunWriter, WriterError

    out = Path(out_path)
    if not isinstance(q_obs, int) or not 2 <= q_obs < rec.radius.shape[1] // 2:
        raise ParameterError("--q-obs", q_obs, f"an integer 2 .. {rec.radius.shape[1] // 2 - 1}")
    if not 0.0 <= skip_fraction < 0.9:
        raise ParameterError("--skip-fraction", skip_fraction, "0 .. 0.9")
    if window_s is not None and not (math.isfinite(window_s) and window_s > 0):
        raise ParameterError("--window", window_s, "a time in s > 0")
    if out.exists() and not overwrite:
        raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
    if out.is_dir():
        raise ParameterError("-o", str(out), None, f"{out} is a directory")
    n = rec.time.size
    theta = np.full(n, np.nan)
    A = np.full((n, q_obs + 1), np.nan)
    area = np.full(n, np.nan)
    cxy = np.full((n, 2), np.nan)
    good = np.all(np.isfinite(rec.radius), axis=1) & ~rec.missing
    if not np.any(good):
        raise ParameterError("INPUT", rec.source, None, f"{rec.source}: no frame has an accepted vesicle contour "
                             f"({_status_counts(rec.status)})")
    obs = contour_observables(rec.radius[good], q_obs)
    fin = np.isfinite(obs.theta) & np.all(np.isfinite(obs.amplitudes), axis=1)
    gi = np.nonzero(good)[0]
    theta[gi[fin]] = obs.theta[fin]
    A[gi[fin]] = obs.amplitudes[fin]
    area[gi[fin]] = obs.area[fin]
    cxy[gi[fin]] = rec.centroid[gi[fin]] + obs.centroid[fin]
    rec.status[gi[~fin]] = NOT_STAR_SHAPED
    segs = _segments(rec.time, rec.frame_interval_s, segments_at)
    summary = measured_summary(rec, theta, A, segs, skip_fraction=skip_fraction, window_s=window_s, alpha=alpha,
                               area=area)
    req = float(np.nanmedian(np.sqrt(area / math.pi)))
    scene_like = {"name": name or Path(rec.source).name,
                  "vesicle": {"radius_um": round(req, 4)},
                  "run": {"sample_interval_s": rec.frame_interval_s, "analysis_skip_fraction": skip_fraction,
                          "regime_window_periods": 1.0, "period_significance": alpha},
                  "output": {"q_obs": q_obs}, "model": {}, "medium": {},
                  "measured": {"source": Path(rec.source).name, "kind": rec.kind}}
    attrs = {
        "title": f"harmonicvesicle analyse: {name or Path(rec.source).name}",
        "scene": json.dumps(scene_like, sort_keys=True),
        "harmonicvesicle_version": __version__,
        "source": "harmonicvesicle analyse",
        "measured_input": Path(rec.source).name,
        "measured_kind": rec.kind,
        "frame_interval_s": float(rec.frame_interval_s),
        "detection": json.dumps(rec.settings, sort_keys=True, default=str),
        "selection_rule": ("the closed contour that encloses the seed point" if rec.settings.get("seed_px")
                           else "the largest closed contour whose centroid lies within 1/3 of the smaller frame "
                                "side from the frame centre") if rec.kind == "frames" else "the file's contour",
        "segment_labels": json.dumps([g["label"] for g in segs]),
        "frames": int(n), "frames_missing": int(rec.missing.sum()),
        "frame_status_counts": _status_counts(rec.status),
        "equivalent_radius_um": req,
        "tension_note": "the tension is not measured (NaN); eps_thermal needs it",
        "flow_note": "the flow is not known to the analysis: segment strain and vorticity are NaN",
    }
    if rec.pixel_size_um:
        attrs["pixel_size_um"] = float(rec.pixel_size_um)
    if rec.notes:
        attrs["notes"] = " | ".join(rec.notes)
    directory = out.parent if str(out.parent) else Path(".")
    if not directory.is_dir():
        raise ParameterError("-o", str(out), None, f"cannot write {out}: directory {directory} does not exist")
    lock = PathLock(out)
    try:
        lock.acquire()
    except PathBusyError as e:
        raise ParameterError("-o", str(out), None, str(e)) from None
    tmp = directory / f".{out.name}.{os.getpid()}.analyse.nc"
    try:
        seg_table = [{k: g[k] for k in ("start_s", "end_s", "strain_rate_per_s", "vorticity_per_s", "S", "Lambda")}
                     for g in segs]
        w = RunWriter.create(tmp, n_realizations=1, mode_lm=np.array([[2, 0]]), q_obs=q_obs, write_modes=False,
                             segments=seg_table, attrs=attrs, r0_um=req if req > 0 else 1.0, overwrite=True,
                             fsync=False, extra_records=EXTRA_RECORDS)
        try:
            seg_idx = np.clip(np.searchsorted([g["start_s"] for g in segs], rec.time, side="left") - 1, 0,
                              len(segs) - 1).astype(np.int32)
            missing = (~np.isfinite(theta)).astype(float)
            rec.status[(missing > 0) & (rec.status == FRAME_OK)] = NOT_STAR_SHAPED
            w.append(rec.time, theta[None], A[None], np.full((1, n), np.nan), seg_idx, step=n,
                     u=np.zeros((1, 1)), rng_states=[{}], status=np.zeros((1, 3)),
                     extras={"frame_missing": missing[None], "frame_status": rec.status[None].astype(float),
                             "contour_area": area[None], "centroid_x": cxy[None, :, 0],
                             "centroid_y": cxy[None, :, 1]})
            w.finish(summary)
        except BaseException:
            w.close()
            raise
        with netCDF4.Dataset(tmp, "a") as nc:
            for key in ("strain_rate_per_s", "vorticity_per_s"):
                v = nc.variables[f"segment_{key}"]
                v[:] = np.nan
                v.setncattr("comment", "not known to the analysis of a measurement (NaN)")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, out)
        fsync_directory(directory)
    except WriterError as e:
        raise ParameterError("-o", str(out), None, f"cannot write {out}: {e}") from None
    finally:
        for p in (tmp, tmp.with_name(tmp.name + ".part"), tmp.with_name(tmp.name + ".part.state"),
                  tmp.with_name(tmp.name + ".lock")):
            try:
                p.unlink()
            except OSError:
                pass
        lock.release()
    return out


def _status_counts(status) -> str:
    vals, counts = np.unique(np.asarray(status), return_counts=True)
    return ", ".join(f"{FRAME_STATUS.get(int(v), v)} {int(c)}" for v, c in zip(vals, counts))


def analyse_input(path, out_path, *, pixel_size_um=None, frame_interval_s=None, settings=DetectionSettings(),
                  y_down=False, ignore_metadata=False, start_time_s=0.0, q_obs=16, segments_at=None,
                  skip_fraction=0.0, window_s=None, overwrite=False, warn=None, workers: int = 1):
    """``harmonicvesicle analyse``: frames or a contour file -> a measured file in a run's layout. Returns
    (path, records)."""
    out = Path(out_path)
    if out.exists() and not overwrite:
        raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise ParameterError("-o", str(out), None, f"cannot write {out}: directory {parent} does not exist or is "
                             "not writable")
    p = Path(path)
    if p.is_file() and p.suffix.lower() in (".csv", ".txt", ".nc", ".nc4", ".cdf", ".netcdf"):
        rec = analyse_contours(p, pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
                               n_phi=settings.n_phi, start_time_s=start_time_s)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = analyse_frames(open_frames(p), pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
                                 settings=settings, y_down=y_down, ignore_metadata=ignore_metadata,
                                 start_time_s=start_time_s, workers=workers)
    if warn is not None:
        for note in rec.notes:
            warn(note)
    return write_measured(rec, out, q_obs=q_obs, segments_at=segments_at, skip_fraction=skip_fraction,
                          window_s=window_s, overwrite=overwrite, name=p.name), rec
