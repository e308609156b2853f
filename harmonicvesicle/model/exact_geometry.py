"""Exact geometry of the shape r = r0 (1 + u_00 + sum_{l>=2} u_lm Y_lm): area, volume, Helfrich energy, gradients.

Reference for the expansions of ``spectral`` (the runtime's cubic or quartic polynomials in the modes):
here nothing is expanded. For a state u (the l >= 2 real modes, in the order of ``modes``; r0 = 1) the
constant u_00 is found by Newton so that the exact volume is 4 pi/3, and

    A/r0^2   = closed-integral dA,                dA = rho w dOmega,   w = sqrt(rho^2 + |grad rho|^2)
    V/r0^3   = closed-integral rho^3/3 dOmega
    F/kappa  = (1/2) closed-integral (2H)^2 dA    (no spontaneous curvature; a sphere gives 8 pi)

with rho = 1 + u_00 + sum u_lm Y_lm, grad the gradient on the unit sphere, and the mean curvature of
the radial graph (divergence of the outward unit normal, 2H = 2/r0 on a sphere)

    2H = 2/w + p/w^3 - (Lap rho)/(rho w) + q/(2 rho w^3),
    p = |grad rho|^2,   q = grad rho . grad p = 2 Hess rho(grad rho, grad rho).

Gradients. Each integral is I = closed-integral L(jet) dOmega with jet = (rho, rho_t, rho_p, rho_tt,
rho_tp, rho_pp) (t = theta, p = phi). Its first variation under rho -> rho + eps Y_i is
closed-integral sum_k (dL/d jet_k) (D_k Y_i) dOmega, evaluated on the same grid with the analytic partial
derivatives of L (chain rule through w, p, Lap rho and q; no integration by parts, no finite
differences). This is the exact derivative of the quadrature sum, so it is as accurate as the values.
At fixed volume, d/du_i = partial_i - (partial_i V / partial_00 V) partial_00, with partial_00 the
variation under rho -> rho + eps (u_00 enters rho without a harmonic factor).

Quadrature. Gauss-Legendre in cos theta (n_theta nodes, exact for polynomials of degree 2 n_theta - 1 in
cos theta) times the uniform rule in phi (n_phi points, exact for Fourier degree < n_phi). A product of
k harmonics of degree <= L (L = q_max) is a band-limited function of degree k L, integrated exactly when
2 n_theta - 1 >= k L and n_phi >= k L + 1. The volume integrand rho^3 is such a product (k = 3): it is
exact for n_theta >= (3 L + 1)/2, n_phi >= 3 L + 1. The area and energy integrands are not polynomials
(square roots, 1/rho), but every term of their Taylor series in the modes at order k is a band-limited
function of degree k L (the 1/sin theta factors combine into harmonics), so a rule exact for degree D
integrates all terms through order floor(D/L) exactly and the quadrature error is of the order of the
first term beyond, |u|^(floor(D/L)+1) (geometric convergence in the grid size, at a rate set by the
amplitude). The default rule is exact for degree D = K L + PAD, K = 12, PAD = 36:

    n_theta = ceil((K L + PAD + 1)/2),   n_phi = K L + PAD + 1 (rounded up to even)

which the tests show to be converged to round-off under refinement (A and F change by < 1e-13 relative,
the gradients by < 1e-12 of their size; the round-off floor of the gradient sums is ~4e-13 at q_max 8) for
smooth shapes with radial deviations max|rho - 1| up to ~0.2 (u_lm ~ 0.1 * 6/(l(l+1)), q_max 2..8). The
convergence is geometric at a rate set by the distance of the integrands' complex singularities, i.e. by
the amplitude and roughness of the shape: a rough or strongly deformed shape (max|rho - 1| ~ 0.4 needs about
twice the default grid) must be given a finer grid (n_theta, n_phi) and checked with ``converged``.

Harmonics. Y_{l,m} = Pbar_l^|m|(theta) T_m(phi) with Pbar the orthonormal associated Legendre function
with the Condon-Shortley phase (scipy.special.sph_legendre_p_all, with its first and second theta
derivatives), T_0 = 1, T_m = sqrt2 cos(m phi), T_-m = sqrt2 sin(m phi): the real harmonics of
``spectral.real_harmonics``. Synthesis and analysis are separable (a Legendre sum per m, then a dense
Fourier matrix product), O(L^3) per transform, in numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_ORDER = 12
DEFAULT_PAD = 36
VOLUME = 4.0 * math.pi / 3.0


def u00_from_moments(M1, M2, M3):
    """The root u00 of (4 pi u00^3 + 3 M1 u00^2 + 3 M2 u00 + M3)/3 = 4 pi/3, M_k = closed-integral (1 + f)^k
    (Newton from 0; plain arithmetic, so that the compiled evaluation uses it too)."""
    M0 = 4.0 * math.pi
    t = 0.0
    for _ in range(60):
        v = (M0 * t ** 3 + 3 * M1 * t ** 2 + 3 * M2 * t + M3) / 3.0 - VOLUME
        dv = M0 * t * t + 2 * M1 * t + M2
        dt = v / dv
        t -= dt
        if abs(dt) < 1e-16 * (1.0 + abs(t)):
            break
    return t


def default_grid(l_max: int, order: int = DEFAULT_ORDER, pad: int = DEFAULT_PAD) -> tuple[int, int]:
    """(n_theta, n_phi) of the default rule: exact for band-limited integrands of degree order*l_max + pad."""
    return grid_of_degree(order * int(l_max) + pad)


def grid_of_degree(d: int) -> tuple[int, int]:
    """(n_theta, n_phi) of the smallest rule of this kind exact for band-limited integrands of degree d."""
    d = int(d)
    n_theta = (d + 2) // 2          # 2 n_theta - 1 >= d
    n_phi = d + 1 + (d + 1) % 2     # n_phi >= d + 1, even
    return n_theta, n_phi


@dataclass(frozen=True)
class GeometryResult:
    """Exact values at fixed volume (r0 = 1) and their gradients with respect to the l >= 2 modes."""

    area: float            # A / r0^2
    volume: float          # V / r0^3 (4 pi/3 up to round-off)
    energy: float          # F / kappa
    u00: float             # the constant that fixes the volume
    grad_area: np.ndarray | None = None     # d(A/r0^2)/du_i at fixed volume
    grad_energy: np.ndarray | None = None   # d(F/kappa)/du_i at fixed volume


class ExactGeometry:
    """Exact area, volume and Helfrich energy of r = 1 + u_00 + sum u_lm Y_lm by quadrature.

    ``modes``: (n, 2) integer (l, m) of the real modes (l >= 2, any order, e.g. ``SpectralProblem.modes``).
    ``n_theta``, ``n_phi``: grid; default ``default_grid(max l)``.
    """

    def __init__(self, modes, n_theta: int | None = None, n_phi: int | None = None):
        from scipy.special import sph_legendre_p_all

        modes = np.asarray(modes, dtype=np.int64).reshape(-1, 2)
        if modes.shape[0] and (np.any(modes[:, 0] < 2) or np.any(np.abs(modes[:, 1]) > modes[:, 0])):
            raise ValueError("modes must have l >= 2 and |m| <= l (u_00 is slaved to the volume, l = 1 excluded)")
        self.modes = modes
        self.l_max = L = int(modes[:, 0].max()) if modes.shape[0] else 2
        dt, dp = default_grid(L)
        self.n_theta = nt = int(n_theta or dt)
        self.n_phi = nph = int(n_phi or dp)
        x, wx = np.polynomial.legendre.leggauss(nt)
        theta = np.arccos(x)
        self.theta = theta
        self.phi = 2.0 * math.pi * np.arange(nph) / nph
        # weights of d(cos theta) dphi = dOmega, separable: w_theta (nt,) x (2 pi/n_phi)
        self.w_theta = wx * (2.0 * math.pi / nph)
        s = np.sin(theta)
        self._s2 = (s * s)[:, None]
        self._s3 = (s * s * s)[:, None]
        self._s4 = (self._s2 * self._s2)
        self._cot = (np.cos(theta) / s)[:, None]
        self._cos = np.cos(theta)[:, None]

        # Legendre tables over the compressed index (l, |m|) and Fourier tables over m = -L..L
        P = np.asarray(sph_legendre_p_all(L, L, theta, diff_n=2))      # (3, L+1, 2L+1, nt)
        nm = 2 * L + 1
        self._col = modes[:, 1] + L                                    # Fourier column of each mode
        self._row = modes[:, 0]
        absm = np.abs(modes[:, 1])
        # Legendre coefficient blocks C[l, mcol]; tables Pk[t, l, mcol] = d^k Pbar_l^|m| / dtheta^k
        self._P = [np.ascontiguousarray(np.stack([P[k][:, abs(m - L), :] for m in range(nm)], axis=1)
                                         .transpose(2, 0, 1)) for k in range(3)]     # (nt, L+1, nm)
        mm = np.arange(-L, L + 1)
        ph = self.phi[None, :]
        a = np.abs(mm)[:, None]
        T = np.where(mm[:, None] > 0, math.sqrt(2) * np.cos(a * ph),
                     np.where(mm[:, None] < 0, math.sqrt(2) * np.sin(a * ph), np.ones_like(a * ph)))
        dT = np.where(mm[:, None] > 0, -math.sqrt(2) * a * np.sin(a * ph),
                      np.where(mm[:, None] < 0, math.sqrt(2) * a * np.cos(a * ph), np.zeros_like(a * ph)))
        self._T = [T, dT, -(a * a) * T]                                # (nm, nph): T, T', T''
        self._TT = [np.ascontiguousarray(t.T) for t in self._T]       # (nph, nm)
        del absm

    # ------------------------------------------------------------------ transforms
    def _coefficients(self, u):
        C = np.zeros((self.l_max + 1, 2 * self.l_max + 1))
        C[self._row, self._col] = u
        return C

    def _synth(self, C, kt, kp):
        """d^kt/dtheta^kt d^kp/dphi^kp of sum C[l, m] Y_lm on the grid (nt, nph)."""
        G = np.einsum("tlm,lm->tm", self._P[kt], C)
        return G @ self._T[kp]

    def jet(self, u):
        """The fields f, f_t, f_p, f_tt, f_tp, f_pp of f = sum u_lm Y_lm on the grid (t = theta, p = phi)."""
        C = self._coefficients(np.asarray(u, dtype=np.float64))
        G0 = np.einsum("tlm,lm->tm", self._P[0], C)
        G1 = np.einsum("tlm,lm->tm", self._P[1], C)
        G2 = np.einsum("tlm,lm->tm", self._P[2], C)
        T0, T1, T2 = self._T
        return G0 @ T0, G1 @ T0, G0 @ T1, G2 @ T0, G1 @ T1, G0 @ T2

    def _analysis(self, cR, ca, cb, cc, cd, ce):
        """sum_grid w [cR Y_i + ca Y_i,t + cb Y_i,p + cc Y_i,tt + cd Y_i,tp + ce Y_i,pp] for every mode."""
        w = self.w_theta[:, None]
        T0, T1, T2 = self._TT
        H0 = ((w * cR) @ T0 + (w * cb) @ T1 + (w * ce) @ T2)
        H1 = ((w * ca) @ T0 + (w * cd) @ T1)
        H2 = (w * cc) @ T0
        M = (np.einsum("tm,tlm->lm", H0, self._P[0]) + np.einsum("tm,tlm->lm", H1, self._P[1])
             + np.einsum("tm,tlm->lm", H2, self._P[2]))
        return M[self._row, self._col]

    def integrate(self, field):
        """closed-integral field dOmega on the grid (nt, nph)."""
        return float(self.w_theta @ field.sum(axis=1))

    # ------------------------------------------------------------------ geometry
    def _u00(self, f):
        """u_00 with closed-integral (1 + f + u00)^3/3 = 4 pi/3 (Newton on the exact cubic in u00)."""
        g = 1.0 + f
        return u00_from_moments(*(self.integrate(g ** k) for k in (1, 2, 3)))

    def _pointwise(self, R, a, b, c, d, e, gradients: bool):
        s2, s3, s4, cot, cs = self._s2, self._s3, self._s4, self._cot, self._cos
        p = a * a + b * b / s2
        w = np.sqrt(R * R + p)
        lap = c + cot * a + e / s2
        q = 2 * a * a * c + 4 * a * b * d / s2 - 2 * a * b * b * cs / s3 + 2 * b * b * e / s4
        iw = 1.0 / w
        iw2 = iw * iw
        iw3 = iw2 * iw
        iR = 1.0 / R
        K = 2 * iw + p * iw3 - lap * iR * iw + 0.5 * q * iR * iw3        # 2H
        dA = R * w
        out = {"area": dA, "volume": R ** 3 / 3.0, "energy": 0.5 * K * K * dA}
        if not gradients:
            return out
        # partial derivatives of the intermediates with respect to the jet (R, a, b, c, d, e)
        w_R, w_a, w_b = R * iw, a * iw, b * iw / s2
        p_a, p_b = 2 * a, 2 * b / s2
        q_a = 4 * a * c + 4 * b * d / s2 - 2 * b * b * cs / s3
        q_b = 4 * a * d / s2 - 4 * a * b * cs / s3 + 4 * b * e / s4
        q_c, q_d, q_e = 2 * a * a, 4 * a * b / s2, 2 * b * b / s4
        K_w = -2 * iw2 - 3 * p * iw2 * iw2 + lap * iR * iw2 - 1.5 * q * iR * iw2 * iw2
        K_p = iw3
        K_lap = -iR * iw
        K_q = 0.5 * iR * iw3
        K_R0 = lap * iR * iR * iw - 0.5 * q * iR * iR * iw3              # explicit 1/R dependence
        dK = (K_R0 + K_w * w_R,
              K_w * w_a + K_p * p_a + K_lap * cot + K_q * q_a,
              K_w * w_b + K_p * p_b + K_q * q_b,
              K_lap + K_q * q_c,
              K_q * q_d,
              K_lap / s2 + K_q * q_e)
        dA_ = (w + R * w_R, R * w_a, R * w_b)                           # d(R w)/d(R, a, b)
        hk2 = 0.5 * K * K
        KdA = K * dA
        dE = [KdA * dK[0] + hk2 * dA_[0], KdA * dK[1] + hk2 * dA_[1], KdA * dK[2] + hk2 * dA_[2],
              KdA * dK[3], KdA * dK[4], KdA * dK[5]]
        out["d_area"] = dA_
        out["d_energy"] = dE
        out["d_volume"] = R * R
        return out

    def evaluate(self, u, gradients: bool = True) -> GeometryResult:
        """Exact A/r0^2, V/r0^3, F/kappa at V = 4 pi/3 and (optionally) their fixed-volume gradients."""
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.modes.shape[0],):
            raise ValueError(f"u must have shape ({self.modes.shape[0]},), got {u.shape}")
        f, a, b, c, d, e = self.jet(u)
        u00 = self._u00(f)
        R = 1.0 + u00 + f
        if np.any(R <= 0.0):
            raise ValueError("the shape is not a radial graph (r <= 0 somewhere)")
        pt = self._pointwise(R, a, b, c, d, e, gradients)
        A, V, F = (self.integrate(pt[k]) for k in ("area", "volume", "energy"))
        if not gradients:
            return GeometryResult(A, V, F, u00)
        z = np.zeros_like(R)
        wv = pt["d_volume"]
        gV = self._analysis(wv, z, z, z, z, z)
        gV00 = self.integrate(wv)
        dAr, dAa, dAb = pt["d_area"]
        gA = self._analysis(dAr, dAa, dAb, z, z, z)
        gA00 = self.integrate(dAr)
        dE = pt["d_energy"]
        gF = self._analysis(*dE)
        gF00 = self.integrate(dE[0])
        ratio = gV / gV00
        return GeometryResult(A, V, F, u00, gA - ratio * gA00, gF - ratio * gF00)

    def values(self, u):
        """(A/r0^2, F/kappa) at fixed volume."""
        r = self.evaluate(u, gradients=False)
        return r.area, r.energy

    def converged(self, u, factor: float = 1.5) -> float:
        """Largest relative change of (A, F, grad A, grad F) against a grid finer by ``factor`` (diagnostic).

        A and F relative to themselves, each gradient relative to max(max |grad|, its function's value)."""
        fine = ExactGeometry(self.modes, int(math.ceil(factor * self.n_theta)), int(math.ceil(factor * self.n_phi)))
        r0, r1 = self.evaluate(u), fine.evaluate(u)
        ch = [abs(r0.area - r1.area) / abs(r1.area), abs(r0.energy - r1.energy) / abs(r1.energy)]
        for g0, g1, val in ((r0.grad_area, r1.grad_area, r1.area), (r0.grad_energy, r1.grad_energy, r1.energy)):
            if g0.size:
                ch.append(float(np.max(np.abs(g0 - g1))) / max(float(np.max(np.abs(g1))), abs(val)))
        return max(ch)

    def convergence(self, u, factor: float = 1.5) -> tuple[float, float]:
        """(relative change of the values A, F; relative change of the gradients) under refinement by ``factor``."""
        fine = ExactGeometry(self.modes, int(math.ceil(factor * self.n_theta)), int(math.ceil(factor * self.n_phi)))
        r0, r1 = self.evaluate(u), fine.evaluate(u)
        vals = max(abs(r0.area - r1.area) / abs(r1.area), abs(r0.energy - r1.energy) / abs(r1.energy))
        grads = 0.0
        for g0, g1, val in ((r0.grad_area, r1.grad_area, r1.area), (r0.grad_energy, r1.grad_energy, r1.energy)):
            if g0.size:
                grads = max(grads, float(np.max(np.abs(g0 - g1))) / max(float(np.max(np.abs(g1))), abs(val)))
        return vals, grads
