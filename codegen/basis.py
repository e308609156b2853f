"""Real orthonormal spherical harmonics, mode tables and exact coupling integrals.

Stage: codegen (symbolic layer). Nothing here knows about numba or files.

Convention (used everywhere in harmonicvesicle)
-----------------------------------------------
Complex harmonics ``Y_l^m`` are the Condon-Shortley ones of scipy's
``sph_harm_y(l, m, theta, phi)`` and sympy's ``Ynm`` (theta polar angle)::

    Y_l^m = N_lm P_l^m(cos theta) e^{i m phi},
    N_lm  = sqrt((2l+1)/(4 pi) (l-m)!/(l+m)!),
    P_l^m(x) = (-1)^m (1-x^2)^{m/2} d^m/dx^m P_l(x)      (CS phase inside P).

The real orthonormal harmonics keep the CS phase (m > 0)::

    Y_{l,m}  = sqrt(2) Re Y_l^m  = sqrt(2) N_lm P_l^m(cos theta) cos(m phi)
    Y_{l,0}  = Y_l^0
    Y_{l,-m} = sqrt(2) Im Y_l^m  = sqrt(2) N_lm P_l^m(cos theta) sin(m phi)

so that, exactly, for m > 0::

    Y_l^m    = (Y_{l,m} + i Y_{l,-m}) / sqrt(2)
    Y_l^{-m} = (-1)^m conj(Y_l^m) = (-1)^m (Y_{l,m} - i Y_{l,-m}) / sqrt(2)

and a real field ``sum_m c_lm Y_l^m`` (with ``c_{l,-m} = (-1)^m conj(c_lm)``)
has real coefficients ``a_{l,0} = c_{l,0}``, ``a_{l,m} = sqrt(2) Re c_lm``,
``a_{l,-m} = -sqrt(2) Im c_lm``. Consequently ``sum_m |c_lm|^2 = sum_m a_lm^2``.
(Note: this is NOT sympy's ``Znm``, which differs by signs for some m.)

Angular derivative: ``d/dphi Y_{l,m} = -m Y_{l,-m}`` for every m.

Exact couplings
---------------
``gaunt(i, j, k)`` = integral over the unit sphere of ``Y_i Y_j Y_k`` is
returned as a ``Surd`` ``sign * sqrt(q / pi)`` with ``q`` rational: the polar
part is an exact integral of polynomials in ``x = cos theta`` (rationals), the
azimuthal part an exact trigonometric integral. Gradient integrals follow
from Green's identities::

    int Y_i grad Y_j . grad Y_k = (L_j + L_k - L_i)/2 * gaunt(i,j,k),   L = l(l+1)

All tables are lru-cached; :func:`cubic_couplings` also caches to disk (verified JSON, never pickle).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache


__all__ = [
    "Mode", "mode_table", "Surd", "legendre_poly", "gaunt", "real_harmonic_sympy",
    "real_harmonic_numeric", "overlap", "phi_derivative", "cubic_couplings",
    "degree_eigenvalue", "strain_projection",
]


# ------------------------------------------------------------------ modes
@dataclass(frozen=True, order=True)
class Mode:
    """A real harmonic Y_{l,m} (m < 0: sin-type, m > 0: cos-type)."""

    l: int
    m: int

    @property
    def z_symmetric(self) -> bool:
        """Y_{l,m} is even under z -> -z iff l + m is even."""
        return (self.l + self.m) % 2 == 0


def mode_table(q_max: int, odd: bool = True, symmetric_only: bool = False,
               l_min: int = 2) -> tuple[Mode, ...]:
    """Modes of a truncation, ordered by l, then m = -l..l.

    Degrees ``l_min..q_max`` (l = 0 is slaved to the volume and l = 1 is the
    centroid: both excluded by default); ``odd=False`` drops odd degrees;
    ``symmetric_only=True`` keeps the modes even under z -> -z (l + m even).
    """
    modes = []
    for l in range(l_min, q_max + 1):
        if not odd and l % 2 == 1:
            continue
        for m in range(-l, l + 1):
            if symmetric_only and (l + m) % 2:
                continue
            modes.append(Mode(l, m))
    return tuple(modes)


def degree_eigenvalue(l: int) -> int:
    """L = l(l+1): minus the eigenvalue of the Laplace-Beltrami operator."""
    return l * (l + 1)


# ------------------------------------------------------------------ surds
@dataclass(frozen=True)
class Surd:
    """The exact real number ``sign * sqrt(q) * pi**pi_exp`` (q >= 0 rational)."""

    sign: int
    q: Fraction
    pi_exp: Fraction = Fraction(-1, 2)

    def __mul__(self, c):
        if isinstance(c, Surd):
            return Surd(self.sign * c.sign, self.q * c.q, self.pi_exp + c.pi_exp)
        c = Fraction(c)
        if c == 0 or self.sign == 0:
            return Surd(0, Fraction(0), self.pi_exp)
        return Surd(self.sign * (1 if c > 0 else -1), self.q * c * c, self.pi_exp)

    __rmul__ = __mul__

    def is_zero(self) -> bool:
        return self.sign == 0 or self.q == 0

    def to_sympy(self):
        import sympy as sp
        return self.sign * sp.sqrt(sp.Rational(self.q.numerator, self.q.denominator)) \
            * sp.pi ** sp.Rational(self.pi_exp.numerator, self.pi_exp.denominator)

    def to_sympy_float(self, digits: int = 30):
        """sympy Float correct to ``digits`` significant digits (evaluated with 10 guard digits)."""
        import mpmath
        import sympy as sp
        with mpmath.workdps(digits + 10):
            v = self.sign * mpmath.sqrt(mpmath.mpf(self.q.numerator) / self.q.denominator) \
                * mpmath.pi ** (mpmath.mpf(self.pi_exp.numerator) / self.pi_exp.denominator)
            return sp.Float(v, digits)

    def to_float(self) -> float:
        """Correctly rounded double (evaluated with 40 significant digits)."""
        import mpmath
        with mpmath.workdps(40):
            v = self.sign * mpmath.sqrt(mpmath.mpf(self.q.numerator) / self.q.denominator) \
                * mpmath.pi ** (mpmath.mpf(self.pi_exp.numerator) / self.pi_exp.denominator)
            return float(v)


ZERO = Surd(0, Fraction(0))


# ------------------------------------------------------- Legendre polynomials
def _poly_mul(a, b):
    out = [0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        if x:
            for j, y in enumerate(b):
                out[i + j] += x * y
    return out


def _poly_deriv(a):
    return [i * a[i] for i in range(1, len(a))] or [0]


@lru_cache(maxsize=None)
def legendre_poly(l: int, m: int) -> tuple[Fraction, ...]:
    """Coefficients (ascending powers of x) of Q with P_l^m(x) = (1-x^2)^{m/2} Q(x), m >= 0, CS phase."""
    if m < 0 or m > l:
        raise ValueError(f"need 0 <= m <= l, got l={l}, m={m}")
    # Rodrigues: P_l = 1/(2^l l!) d^l/dx^l (x^2-1)^l
    p = [1]
    for _ in range(l):
        p = _poly_mul(p, [-1, 0, 1])
    for _ in range(l + m):
        p = _poly_deriv(p)
    scale = Fraction((-1) ** m, 2 ** l * math.factorial(l))
    return tuple(Fraction(c) * scale for c in p)


def _norm_sq(l: int, m: int) -> Fraction:
    """(N_lm)^2 * 4 pi = (2l+1)(l-|m|)!/(l+|m|)!."""
    m = abs(m)
    return Fraction((2 * l + 1) * math.factorial(l - m), math.factorial(l + m))


@lru_cache(maxsize=None)
def _theta_integral(l1, m1, l2, m2, l3, m3) -> Fraction:
    """int_{-1}^{1} P_l1^m1 P_l2^m2 P_l3^m3 dx for m_i >= 0 with m1+m2+m3 even."""
    s = m1 + m2 + m3
    assert s % 2 == 0
    poly = _poly_mul(_poly_mul(list(legendre_poly(l1, m1)), list(legendre_poly(l2, m2))),
                     list(legendre_poly(l3, m3)))
    w = [1]
    for _ in range(s // 2):
        w = _poly_mul(w, [1, 0, -1])
    poly = _poly_mul(poly, w)
    return sum((c * Fraction(2, k + 1) for k, c in enumerate(poly) if k % 2 == 0 and c), Fraction(0))


@lru_cache(maxsize=None)
def _phi_integral(ms: tuple[int, ...]) -> Fraction:
    """(1/pi) int_0^{2pi} prod T_m(phi) dphi with T_m = cos(m phi) (m>0), 1 (m=0), sin(|m| phi) (m<0).

    Exact: each factor is expanded in exponentials e^{i k phi}; a sine carries
    a factor 1/i, tracked as a power so that the arithmetic stays rational.
    """
    terms = {(0, 0): Fraction(1)}  # (frequency, power of 1/i) -> coefficient
    for m in ms:
        if m == 0:
            factors = [(0, Fraction(1), 0)]
        elif m > 0:
            factors = [(m, Fraction(1, 2), 0), (-m, Fraction(1, 2), 0)]
        else:
            factors = [(-m, Fraction(1, 2), 1), (m, Fraction(-1, 2), 1)]
        new = {}
        for (freq, ipow), c in terms.items():
            for df, fc, ip in factors:
                key = (freq + df, ipow + ip)
                new[key] = new.get(key, Fraction(0)) + c * fc
        terms = new
    total = Fraction(0)
    for (freq, ipow), c in terms.items():
        if freq == 0 and c and ipow % 2 == 0:
            total += c * (-1) ** (ipow // 2) * 2
    return total


@lru_cache(maxsize=None)
def gaunt(a: Mode, b: Mode, c: Mode) -> Surd:
    """Exact integral over the unit sphere of Y_a Y_b Y_c (real harmonics), as sign*sqrt(q/pi)."""
    key = tuple(sorted((a, b, c)))
    if key != (a, b, c):
        return gaunt(*key)
    l1, l2, l3 = a.l, b.l, c.l
    if (l1 + l2 + l3) % 2 or l3 > l1 + l2 or l3 < abs(l1 - l2):
        return ZERO
    # azimuthal selection rule: +-|m1| +-|m2| +-|m3| = 0 and an even number of sin factors
    n_sin = sum(1 for x in (a.m, b.m, c.m) if x < 0)
    if n_sin % 2:
        return ZERO
    m1, m2, m3 = abs(a.m), abs(b.m), abs(c.m)
    if not (m1 + m2 == m3 or m1 + m3 == m2 or m2 + m3 == m1):
        return ZERO
    rphi = _phi_integral((a.m, b.m, c.m))
    if rphi == 0:
        return ZERO
    rth = _theta_integral(l1, m1, l2, m2, l3, m3)
    if rth == 0:
        return ZERO
    k = sum(1 for x in (m1, m2, m3) if x)
    # G = prod(N) * rth * pi * rphi * sqrt(2)^k,  prod N^2 = prod(norm_sq)/(4 pi)^3
    q = _norm_sq(l1, m1) * _norm_sq(l2, m2) * _norm_sq(l3, m3) * rth * rth * rphi * rphi * 2 ** k / 64
    sign = 1 if rth * rphi > 0 else -1
    return Surd(sign, q)


def overlap(a: Mode, b: Mode) -> Surd:
    """Exact integral of Y_a Y_b (orthonormality, computed, not assumed): sign*sqrt(q)*pi^0."""
    if a.m != b.m and not (a.m == 0 == b.m):
        if abs(a.m) != abs(b.m) or (a.m < 0) != (b.m < 0):
            return Surd(0, Fraction(0), Fraction(0))
    m = abs(a.m)
    rphi = _phi_integral((a.m, b.m))
    # theta integral of P_l1^m P_l2^m: use the triple integral with P_0^0 = 1
    rth = _theta_integral(a.l, m, b.l, m, 0, 0)
    k = sum(1 for x in (a.m, b.m) if x)
    q = _norm_sq(a.l, m) * _norm_sq(b.l, m) * rth * rth * rphi * rphi * 2 ** k / 16  # pi^2 / (4pi)^2 -> 1/16
    sign = 0 if rth * rphi == 0 else (1 if rth * rphi > 0 else -1)
    return Surd(sign, q if sign else Fraction(0), Fraction(0))


def phi_derivative(mode: Mode) -> tuple[int, Mode]:
    """d/dphi Y_{l,m} = coefficient * Y_{l,-m}; returns (coefficient, mode).

    Derived from the definition: d/dphi cos(m phi) = -m sin(m phi),
    d/dphi sin(|m| phi) = |m| cos(|m| phi); both read -m Y_{l,-m}.
    """
    return -mode.m, Mode(mode.l, -mode.m)


def strain_projection(mode: Mode) -> Surd:
    """int Y_mode (x.E.x) dOmega for the planar strain E = e_x e_y + e_y e_x (unit strain rate).

    x.E.x = 2 x y = (1 - cos^2 theta) sin(2 phi); returned as sign*sqrt(q)*sqrt(pi).
    """
    if mode.m != -2:
        return Surd(0, Fraction(0), Fraction(1, 2))
    m = 2
    # theta part: int P_l^2(x) (1-x^2) dx = triple integral with P_2^2 = 3(1-x^2) divided by 3
    rth = _theta_integral(mode.l, m, 2, 2, 0, 0) / 3
    rphi = _phi_integral((-2, -2))  # int sin^2(2phi) / pi = 1
    # value = N_l2 * sqrt(2) * rth * pi * rphi = sqrt(norm_sq/(4pi)) sqrt2 rth pi rphi
    q = _norm_sq(mode.l, m) * 2 * rth * rth * rphi * rphi / 4
    sign = 0 if rth * rphi == 0 else (1 if rth * rphi > 0 else -1)
    return Surd(sign, q if sign else Fraction(0), Fraction(1, 2))


# ----------------------------------------------------- evaluation of harmonics
def real_harmonic_sympy(mode: Mode, theta, phi):
    """Sympy expression of Y_{l,m}(theta, phi) built from the exact Legendre coefficients."""
    import sympy as sp
    l, m = mode.l, mode.m
    am = abs(m)
    x = sp.cos(theta)
    Q = sum(sp.Rational(c.numerator, c.denominator) * x ** k for k, c in enumerate(legendre_poly(l, am)))
    N = sp.sqrt(sp.Rational(_norm_sq(l, am).numerator, _norm_sq(l, am).denominator) / (4 * sp.pi))
    P = sp.sin(theta) ** am * Q
    if m > 0:
        return sp.sqrt(2) * N * P * sp.cos(am * phi)
    if m < 0:
        return sp.sqrt(2) * N * P * sp.sin(am * phi)
    return N * P


def real_harmonic_numeric(mode: Mode, theta, phi):
    """Y_{l,m} evaluated with scipy.special.sph_harm_y (independent of the exact tables)."""
    import numpy as np
    from scipy.special import sph_harm_y
    l, m = mode.l, mode.m
    y = sph_harm_y(l, abs(m), theta, phi)
    if m > 0:
        return np.sqrt(2.0) * y.real
    if m < 0:
        return np.sqrt(2.0) * y.imag
    return y.real


# ------------------------------------------------------ bulk cubic couplings
COUPLINGS_FORMAT = "harmonicvesicle.gaunt/1"


def _cache_dir() -> str:
    return os.environ.get("HARMONICVESICLE_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                                   "harmonicvesicle")


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()


def _fraction_text(x: Fraction) -> str:
    return f"{x.numerator}/{x.denominator}"


_FRACTION_RE = re.compile(r"-?[0-9]+/[1-9][0-9]*")


def _parse_fraction(text) -> Fraction:
    """Strict inverse of _fraction_text (canonical "num/den" only); ValueError otherwise."""
    if not isinstance(text, str) or not _FRACTION_RE.fullmatch(text):
        raise ValueError(f"not a fraction: {text!r}")
    num, den = (int(x) for x in text.split("/"))
    f = Fraction(num, den)
    if f.numerator != num or f.denominator != den:
        raise ValueError(f"fraction not in lowest terms: {text!r}")
    return f


def couplings_cache_path(modes: tuple[Mode, ...], cache_dir: str | None = None) -> str:
    """Where :func:`cubic_couplings` caches the table of a mode list (named by the modes and the sources)."""
    from .keys import source_digest
    tag = hashlib.sha256(repr([(m.l, m.m) for m in modes]).encode()).hexdigest()[:20]
    return os.path.join(cache_dir or _cache_dir(), "couplings", f"gaunt_{tag}_{source_digest()[:12]}.json")


def _couplings_document(modes: tuple[Mode, ...], table: dict) -> dict:
    """The JSON document of a coupling table, with the sha256 of its canonical content."""
    from .keys import source_digest
    doc = {
        "format": COUPLINGS_FORMAT,
        "modes": [[m.l, m.m] for m in modes],
        "source_sha256": source_digest(),
        "table": [[i, j, k, g.sign, _fraction_text(g.q), _fraction_text(g.pi_exp)]
                  for (i, j, k), g in sorted(table.items())],
    }
    doc["content_sha256"] = hashlib.sha256(_canonical(doc)).hexdigest()
    return doc


def _selection_rules_allow(a: Mode, b: Mode, c: Mode) -> bool:
    if (a.l + b.l + c.l) % 2 or c.l > a.l + b.l or c.l < abs(a.l - b.l) or a.l > b.l + c.l or b.l > a.l + c.l:
        return False
    if sum(1 for x in (a.m, b.m, c.m) if x < 0) % 2:
        return False
    m1, m2, m3 = abs(a.m), abs(b.m), abs(c.m)
    return m1 + m2 == m3 or m1 + m3 == m2 or m2 + m3 == m1


def read_couplings_cache(path: str, modes: tuple[Mode, ...]) -> dict | None:
    """The verified table stored at ``path``, or None if the file is absent or fails any check.

    JSON only (loading cannot run code). Accepted only if the format tag, the mode list and the
    derivation-source digest are this process's, the recorded content_sha256 is the sha256 of the
    canonical content, and every entry is well formed (indices i <= j <= k in range, sign +-1,
    q > 0 in lowest terms, pi exponent -1/2, a triple the selection rules allow). The content hash
    detects corruption and edits that did not recompute it; it cannot authenticate the file against
    someone who rewrites it with a fresh hash (the cache directory must be trusted for that).
    """
    from .keys import source_digest
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError:
        return None
    try:
        doc = json.loads(raw.decode("utf-8"))
        if not isinstance(doc, dict) or set(doc) != {"format", "modes", "source_sha256", "table",
                                                     "content_sha256"}:
            return None
        if doc["format"] != COUPLINGS_FORMAT or doc["modes"] != [[m.l, m.m] for m in modes] \
                or doc["source_sha256"] != source_digest():
            return None
        body = {k: v for k, v in doc.items() if k != "content_sha256"}
        if hashlib.sha256(_canonical(body)).hexdigest() != doc["content_sha256"]:
            return None
        n = len(modes)
        table = {}
        last = None
        for row in doc["table"]:
            if not isinstance(row, list) or len(row) != 6:
                return None
            i, j, k, sign, q, pe = row
            if not all(type(x) is int for x in (i, j, k, sign)) or not 0 <= i <= j <= k < n or sign not in (1, -1):
                return None
            if last is not None and (i, j, k) <= last:
                return None
            last = (i, j, k)
            qf, pf = _parse_fraction(q), _parse_fraction(pe)
            if qf <= 0 or pf != Fraction(-1, 2) or not _selection_rules_allow(modes[i], modes[j], modes[k]):
                return None
            table[(i, j, k)] = Surd(sign, qf, pf)
        return table
    except (ValueError, TypeError, KeyError, UnicodeDecodeError, RecursionError):
        return None


def write_couplings_cache(path: str, modes: tuple[Mode, ...], table: dict) -> None:
    """Write the table atomically (temporary file in the same directory, fsync, os.replace)."""
    directory = os.path.dirname(path)
    os.makedirs(directory, exist_ok=True)
    from .files import write_artefact

    write_artefact(path, _canonical(_couplings_document(modes, table)))


def _compute_cubic_couplings(modes: tuple[Mode, ...]) -> dict:
    n = len(modes)
    table = {}
    for i in range(n):
        a = modes[i]
        for j in range(i, n):
            b = modes[j]
            for k in range(j, n):
                c = modes[k]
                # fast rejections before the cached exact integral
                if (a.l + b.l + c.l) % 2 or c.l > a.l + b.l or c.l < abs(a.l - b.l) \
                        or a.l > b.l + c.l or b.l > a.l + c.l:
                    continue
                m1, m2, m3 = abs(a.m), abs(b.m), abs(c.m)
                if not (m1 + m2 == m3 or m1 + m3 == m2 or m2 + m3 == m1):
                    continue
                g = gaunt(a, b, c)
                if not g.is_zero():
                    table[(i, j, k)] = g
    return table


def cubic_couplings(modes: tuple[Mode, ...], use_disk_cache: bool = True) -> dict:
    """All nonzero gaunt(i, j, k) for index triples i <= j <= k of ``modes``.

    Returns {(i, j, k): Surd}. Cached on disk in $HARMONICVESICLE_CACHE/couplings as JSON
    (sign, q as "num/den", pi exponent as "num/den"; see :func:`read_couplings_cache` for the checks),
    named by the mode list and the derivation-source digest. A file that fails verification is
    ignored, recomputed and rewritten atomically. Nothing is ever unpickled.
    """
    modes = tuple(modes)
    path = couplings_cache_path(modes) if use_disk_cache else None
    if path is not None:
        table = read_couplings_cache(path, modes)
        if table is not None:
            return table
    table = _compute_cubic_couplings(modes)
    if path is not None:
        try:
            write_couplings_cache(path, modes, table)
        except OSError:
            pass
    return table


# ------------------------------------------------- four-harmonic (quartic) couplings
def normalisation_weight(mode: Mode) -> Fraction:
    """n~ = 4 pi N_lm^2 * (2 if m != 0 else 1): Y_mode = sqrt(n~/(4 pi)) P_l^|m|(cos theta) T_m(phi)."""
    return _norm_sq(mode.l, mode.m) * (2 if mode.m else 1)


@lru_cache(maxsize=None)
def _theta_integral_sorted(t1, t2, t3) -> Fraction:
    a, b, c = sorted((t1, t2, t3))
    return _theta_integral(a[0], a[1], b[0], b[1], c[0], c[1])


def reduced_gaunt(a: Mode, b: Mode, c: Mode) -> Fraction:
    """Rational r with gaunt(a, b, c) = sqrt(n~_a n~_b n~_c) r / (8 sqrt(pi)) (see normalisation_weight).

    r = (theta integral of the three P_l^|m|) * (1/pi) (phi integral of the three T_m).
    Factoring the normalisations out keeps sums over an intermediate harmonic rational:
    G_abL G_cdL = sqrt(n~_a n~_b n~_c n~_d) n~_L r_abL r_cdL / (64 pi).
    """
    l1, l2, l3 = a.l, b.l, c.l
    if (l1 + l2 + l3) % 2 or l3 > l1 + l2 or l3 < abs(l1 - l2):
        return Fraction(0)
    if sum(1 for x in (a.m, b.m, c.m) if x < 0) % 2:
        return Fraction(0)
    m1, m2, m3 = abs(a.m), abs(b.m), abs(c.m)
    if not (m1 + m2 == m3 or m1 + m3 == m2 or m2 + m3 == m1):
        return Fraction(0)
    rphi = _phi_integral(tuple(sorted((a.m, b.m, c.m))))
    if rphi == 0:
        return Fraction(0)
    return _theta_integral_sorted((l1, m1), (l2, m2), (l3, m3)) * rphi


def pair_products(modes: tuple[Mode, ...]) -> dict:
    """Y_x Y_y = sum_L G_xyL Y_L for every index pair x <= y of ``modes``, as reduced Gaunt numbers.

    Returns {L_mode: [((x, y), r_xyL), ...]} (lists in increasing (x, y)), the
    intermediate harmonics L ranging over all real (l, m) with
    |l_x - l_y| <= l <= l_x + l_y (l = 0 and 1 included): the expansion is complete
    (a product of two harmonics of degrees l_x, l_y is a polynomial of degree l_x + l_y).
    """
    out: dict = {}
    n = len(modes)
    for x in range(n):
        a = modes[x]
        for y in range(x, n):
            b = modes[y]
            ms = {abs(a.m) + abs(b.m), abs(abs(a.m) - abs(b.m))}
            for l in range(abs(a.l - b.l), a.l + b.l + 1, 2):
                for mabs in sorted(ms):
                    if mabs > l:
                        continue
                    for m in ((0,) if mabs == 0 else (-mabs, mabs)):
                        lam = Mode(l, m)
                        r = reduced_gaunt(a, b, lam)
                        if r:
                            out.setdefault(lam, []).append(((x, y), r))
    return out


def quadruple_integral(a: Mode, b: Mode, c: Mode, d: Mode) -> Surd:
    """Exact int Y_a Y_b Y_c Y_d over the unit sphere, directly (product of four Legendre polynomials).

    Independent of the Gaunt route (sum over an intermediate harmonic); used to check it.
    Value = sqrt(prod n~) / (16 pi^2) * pi * (theta integral) * (phi integral / pi).
    """
    modes = (a, b, c, d)
    if sum(md.l for md in modes) % 2 or sum(1 for md in modes if md.m < 0) % 2:
        return Surd(0, Fraction(0), Fraction(-1))
    rphi = _phi_integral(tuple(sorted(md.m for md in modes)))
    if rphi == 0:
        return Surd(0, Fraction(0), Fraction(-1))
    s = sum(abs(md.m) for md in modes)
    poly = [Fraction(1)]
    for md in modes:
        poly = _poly_mul(poly, list(legendre_poly(md.l, abs(md.m))))
    w = [1]
    for _ in range(s // 2):
        w = _poly_mul(w, [1, 0, -1])
    poly = _poly_mul(poly, w)
    rth = sum((c_ * Fraction(2, k + 1) for k, c_ in enumerate(poly) if k % 2 == 0 and c_), Fraction(0))
    if rth == 0:
        return Surd(0, Fraction(0), Fraction(-1))
    val = rth * rphi
    q = math.prod(normalisation_weight(md) for md in modes) * val * val / 256
    return Surd(1 if val > 0 else -1, q, Fraction(-1))
