"""Measured vesicles: the vesicle's contour in one frame (flat field, selection rule, sub-pixel contour).

Stage: measured. Owns :func:`detect_contour` and its :class:`Detection` (scipy.ndimage and scikit-image:
the smooth background, the candidate regions, marching squares, the Newton refinement). Imports errors and
the measured settings only.

Contour detection (:func:`detect_contour`), per frame:

0. a constant frame (every pixel equal: a dropped or all-zero frame) or one without light (median not
   positive) is ``blank_frame``, not searched (its flat field is undefined);
1. flat field: the frame is block-averaged (``block`` x ``block`` pixels) and a smooth background,
   a cubic polynomial in x and y, is fitted to the blocks with every object (blocks further than 4
   robust standard deviations from the fitted blocks' median residual, dilated) masked out, a few passes; the
   frame is divided by it, so that uneven illumination (a tilted lamp, vignetting) leaves a flat field
   n = I/B - 1;
2. polarity: the interior is darker than the background (phase contrast with a denser inner
   solution) or brighter; ``auto`` takes the sign of the larger area of the objects that contain their own
   centroid (:func:`_auto_polarity`: an interior does, the halo's ring around it does not);
3. candidates: the connected dark (or bright) regions of the block-averaged field; the vesicle is
   chosen by the **selection rule**: with a seed point, the region that contains it; without, the
   largest region whose centroid lies within ``central_fraction`` (1/3) of the smaller frame side from
   the frame centre. A neighbouring object elsewhere in the frame is therefore never taken;
4. the sub-pixel contour: in a window around the region, n is smoothed by a Gaussian of
   ``smoothing_px`` (1 px) and cut at half the interior contrast, -c/2, by marching squares
   (:func:`skimage.measure.find_contours`); among the closed contours the same rule chooses again. c is
   then measured again on the smoothed field deep inside that contour (further than 4 edge widths,
   :func:`_deep_contrast`; the blocks' median is low where the PSF is wide) and the contour cut again at -c/2.
   The phase-contrast halo (a bright ring outside) lies above the background and does not cross the
   level; a small dark speck is smaller than the vesicle and is not chosen. The vertices are then
   refined by Newton steps on the cubic spline of the smoothed field (marching squares interpolates
   linearly, a bias of up to 0.1 px on a blurred edge);
5. the radius about the polygon's centroid at ``n_phi`` uniform angles (exact ray-polygon
   intersections, :func:`harmonicvesicle.measured.records.polar_radius`); a contour that is not
   star-shaped about its centroid is not a vesicle section.

The contour is the half-contrast level, not the membrane itself: where a halo or an asymmetric edge
profile puts that level off the membrane, the contour is the membrane moved along its normal by a
constant d0 (about -1 px for the default render), which changes A_0 by d0 and the other A_q only at
second order (about 2 A_2^2 d0/R^2 for A_4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.measured.blur import edge_profile_stats
from harmonicvesicle.measured.settings import BLANK_FRAME, FRAME_OK, NO_CONTOUR, TOUCHES_BORDER, DetectionSettings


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
        mid = float(np.median(rb))
        scale = 1.4826 * float(np.median(np.abs(rb - mid)))
        # objects: beyond 4 robust sd of the fitted pixels' residuals, about their median: a fit pulled off by
        # object pixels in its first set (a vesicle that fills half the frame) leaves the background's residuals
        # offset by more than their spread, and |r| > 4 sd would mask the background itself
        obj = ndi.binary_dilation(np.abs(r - mid) > max(4.0 * scale, 1e-4), iterations=1)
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
    edge: np.ndarray | None = None      # the edge profile's binned sums (blur.edge_profile_stats) where asked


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


def _auto_polarity(r: np.ndarray, thr: float, b: int, settings: DetectionSettings) -> str:
    """``auto`` polarity: the sign of the larger area of the objects (connected regions of the block field beyond
    the threshold, at least ``min_radius_px`` in size) that contain their own centroid. A vesicle's interior is
    star-shaped about its centroid (a contour that is not is refused), so its region contains it; the halo is a
    ring around the interior (or arcs of one), whose centroid lies in the hole. Counting every pixel beyond the
    threshold instead lets a wide halo win: at a PSF of s = 3 px or more the blurred halo's tail covers more blocks
    than the interior, above the threshold's floor (1e-3) in a noise-free frame, and the halo's outer flank was
    taken as the contour. Where no region contains its centroid, the sign of the larger area of all pixels beyond
    the threshold."""
    from skimage.measure import label, regionprops

    area = {}
    for name, sgn in (("dark", 1.0), ("bright", -1.0)):
        lab = label(sgn * r < -thr, connectivity=2)
        total = 0
        for reg in regionprops(lab):
            if reg.area * b * b < math.pi * settings.min_radius_px ** 2:
                continue
            cr, cc = (int(round(x)) for x in reg.centroid)
            if lab[cr, cc] == reg.label:
                total += reg.area
        area[name] = total
    if area["dark"] == 0 and area["bright"] == 0:
        return "dark" if np.sum(r < -thr) >= np.sum(r > thr) else "bright"
    return "dark" if area["dark"] >= area["bright"] else "bright"


#: the interior contrast is re-measured on at least this many pixels of the smoothed field deep inside the contour
DEEP_MIN_PIXELS = 32


def _deep_contrast(ns: np.ndarray, poly: np.ndarray, c_blocks: float):
    """The interior contrast c from the smoothed field ns at the pixels inside the contour poly (row, col in ns) further
    than 4 s + 1 px from it, s = c/(sqrt(2 pi) g) the edge's width from its mean slope g at the contour: minus their
    median; None where fewer than DEEP_MIN_PIXELS lie that deep or the slope is not positive. The blocks' median
    (step 3) takes blocks one erosion inside the dark region, which at a wide PSF (s 4 px on a 26 px contour) still
    lie on the blurred edge: c 1.7 .. 3.6 % low, the contour 0.06 .. 0.14 px outside the half-contrast radius. At
    4 s + 1 the blurred step is within Phi(-4) = 3e-5 of the plateau (the halo's slope steepens the edge, so s is
    underestimated by up to 20 %, still within Phi(-3.2) = 7e-4)."""
    from scipy import ndimage as ndi

    gr, gc = np.gradient(ns)
    pts = poly[:-1].T
    g = float(np.mean(np.hypot(ndi.map_coordinates(gr, pts, order=1, mode="nearest"),
                               ndi.map_coordinates(gc, pts, order=1, mode="nearest"))))
    if not g > 0:
        return None
    depth = 4.0 * c_blocks / (math.sqrt(2 * math.pi) * g) + 1.0
    # the pixels that deep below the level (the distance to the level set, to a pixel) in this contour's region: the
    # one that holds the contour's centroid (a vesicle is star-shaped about it), not another dark object
    below = ns < -0.5 * c_blocks
    lab, _ = ndi.label(below)
    cr, cc = (int(round(x)) for x in _polygon_centroid(poly))
    if not (0 <= cr < ns.shape[0] and 0 <= cc < ns.shape[1]) or lab[cr, cc] == 0:
        return None
    deep = (lab == lab[cr, cc]) & (ndi.distance_transform_edt(below) >= depth)
    if int(deep.sum()) < DEEP_MIN_PIXELS:
        return None
    c = -float(np.median(ns[deep]))
    return c if c > 0 else None


def detect_contour(frame: np.ndarray, settings: DetectionSettings = DetectionSettings(),
                   estimate_noise: bool = False, profile_edge: bool = False) -> Detection:
    """The vesicle's contour in one frame (module docstring, steps 1-4); a Detection with a status; with
    ``profile_edge`` also the binned edge profile of the unsmoothed flat field (the PSF's width,
    :mod:`harmonicvesicle.measured.blur`)."""
    from scipy import ndimage as ndi
    from skimage.measure import find_contours, label, regionprops

    img = np.asarray(frame, dtype=np.float32)
    H, W = img.shape
    b = int(settings.block)
    if H < 4 * b or W < 4 * b:
        raise ParameterError("frame", f"{H} x {W} pixels", f"at least {4 * b} x {4 * b} pixels")
    hb, wb = H // b, W // b
    low = img[:hb * b, :wb * b].reshape(hb, b, wb, b).mean(axis=(1, 3), dtype=np.float64)
    if not float(np.median(low)) > 0 or float(img.max()) == float(img.min()):
        return Detection(BLANK_FRAME)            # constant, or without light: no image to flat-field
    B, r, scale, bcoef = _background(low)
    thr = max(4.0 * scale, 1e-3)
    pol = settings.polarity
    if pol == "auto":
        pol = _auto_polarity(r, thr, b, settings)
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
    def contour_at(lv):
        cands2 = []
        for cont in find_contours(ns, lv):
            if cont.shape[0] < 8 or not np.allclose(cont[0], cont[-1]):
                continue
            a = _signed_area(cont)
            if a >= 0 or -a < math.pi * settings.min_radius_px ** 2:     # a bright hole, or too small
                continue
            full = cont + np.array([R0, C0])
            cands2.append((-a, _polygon_centroid(full), lambda p, full=full: _contains(full, p), full))
        pick2 = _choose(cands2, (H, W), settings, seed_rc)
        return None if pick2 is None else pick2[3]

    poly = contour_at(level)
    if poly is None:
        # the region was found but its contour is open: cut by the frame border (or by the window)
        touches = R0 == 0 or C0 == 0 or R1 == H or C1 == W
        return Detection(TOUCHES_BORDER if touches else NO_CONTOUR, contrast=c, level=level, polarity=pol)
    deep = _deep_contrast(ns, poly - np.array([R0, C0]), c)
    if deep is not None:
        again = contour_at(-0.5 * deep)
        if again is not None:
            poly, c, level = again, deep, -0.5 * deep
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
    edge = edge_profile_stats(n, poly - np.array([R0, C0])) if profile_edge else None
    return Detection(FRAME_OK, poly, c, level, slope, noise, pol, edge)


#: a frame is flagged saturated when more than this fraction of the pixels near the vesicle sits at the limits of
#: its integer type: a well exposed camera (the halo 4 noise sd below the top) puts a Gaussian tail of 3e-5 there
SATURATION_FRACTION = 1e-3


def saturation_fraction(frame: np.ndarray, contour: np.ndarray, limits) -> float:
    """Fraction of the pixels in the vesicle's neighbourhood (the contour's bounding box widened by half its
    size on each side) at the minimum or the maximum of the frame's integer type (``limits``); NaN where the
    frame is float or has no contour."""
    if limits is None or contour is None:
        return math.nan
    H, W = frame.shape
    (r0, c0), (r1, c1) = contour.min(axis=0), contour.max(axis=0)
    hr, hc = 0.5 * (r1 - r0), 0.5 * (c1 - c0)
    win = frame[max(0, int(r0 - hr)):min(H, int(r1 + hr) + 1), max(0, int(c0 - hc)):min(W, int(c1 + hc) + 1)]
    return float(np.mean((win <= limits[0]) | (win >= limits[1]))) if win.size else math.nan


def _refine(ns: np.ndarray, poly: np.ndarray, level: float, iterations: int = 2):
    """Newton steps of the vertices (the last one also of the midpoints between them) along the gradient of the cubic
    spline of ns to the level; returns the refined closed polygon and the mean |grad| at it (per px)."""
    from scipy import ndimage as ndi

    coef = ndi.spline_filter(ns, order=3, mode="mirror")
    p = poly[:-1].copy()
    h = 0.25
    g = None
    for it in range(iterations):
        if it == iterations - 1:
            # a vertex between each two, refined onto the level set by the last step (a chord's midpoint lies
            # L^2 kappa/8 off the curve, 0.01 px: one Newton step puts it on): the polygon's chords lie L^2 kappa/8
            # inside the curve (L the vertex spacing, up to 1.4 px for marching squares), which scales harmonic q by
            # about 1 - <L^2> q^2/(8 R^2), 3 % of A_16 at R = 22 px; halving L leaves a quarter of it
            p = np.stack([p, 0.5 * (p + np.roll(p, -1, axis=0))], axis=1).reshape(-1, 2)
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
