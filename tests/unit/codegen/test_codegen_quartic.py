"""Tests of energy order 4: quartic area, volume and Helfrich energy, and the order-4 kernels.

Independent references: (i) numerical quadrature on the sphere (Gauss-Legendre in
cos theta x uniform in phi; the integrands are trigonometric polynomials, integrated
exactly up to round-off, about 1e-13 at the grids used); (ii) for the shapes, the
surface X = rho e_r differentiated symbolically, 2H and dA from the fundamental
forms (not from the variational formula used by codegen.geometry).
"""

import math
from itertools import permutations

import numpy as np
import pytest
import sympy as sp

from codegen.basis import Mode, cubic_couplings, gaunt, pair_products, quadruple_integral, real_harmonic_sympy
from codegen.geometry import (Expansion, L, L1, L2, L3, L4, Lam, _QUADRATIC_FORMS, _f, _h, _k, _p,
                              _quartic_kernel, _symmetrise_pairing, evaluate_expansion, expand_functional,
                              quartic_coefficients, u00_series)
from codegen.keys import TruncationKey
from codegen.model import build_model, symbolic_drift
from exact_shapes import quadrature_grid, surface_functions

TH_S, PH_S = sp.symbols("theta phi")
from kernel_checks import ETA, KAPPA, R0, assert_drift_conserves_area  # noqa: E402


# ------------------------------------------------------------ couplings vs quadrature
QUADRUPLES = [
    (Mode(2, 0), Mode(2, 2), Mode(3, -1), Mode(3, -1)),
    (Mode(2, -2), Mode(3, 1), Mode(4, -3), Mode(3, 0)),
    (Mode(2, 1), Mode(2, 1), Mode(2, 1), Mode(2, 1)),
    (Mode(4, 2), Mode(3, -3), Mode(2, -1), Mode(5, 4)),
]


def _fields(modes):
    """Numerical Y, grad Y (orthonormal frame) and L of each mode on the quadrature grid."""
    TH, PH, W = quadrature_grid()
    out = []
    for md in modes:
        y = real_harmonic_sympy(md, TH_S, PH_S)
        f = sp.lambdify((TH_S, PH_S), [y, sp.diff(y, TH_S), sp.diff(y, PH_S) / sp.sin(TH_S)], "numpy")
        out.append([np.asarray(v, dtype=float) * np.ones_like(TH) for v in f(TH, PH)])
    return out, W


@pytest.mark.parametrize("quad", QUADRUPLES)
def test_four_harmonic_couplings_against_quadrature(quad):
    """The identities of the quartic derivation, each against quadrature (tolerance 1e-12, round-off of
    the grid sums of O(1) integrands):
    int Y_a Y_b Y_c Y_d = sum_L G_abL G_cdL (over all real L, l = 0, 1 included) = direct four-Legendre integral;
    int Y_a Y_b grad Y_c . grad Y_d = sum_L G_abL G_cdL (L_c + L_d - L_L)/2;
    int (grad Y_a . grad Y_b)(grad Y_c . grad Y_d) = sum_L G_abL G_cdL (L_a+L_b-L_L)(L_c+L_d-L_L)/4."""
    (ya, ta, pa), (yb, tb, pb), (yc, tc, pc), (yd, td, pd) = _fields(quad)[0]
    W = _fields(quad[:1])[1]
    La, Lb, Lc, Ld = (m.l * (m.l + 1) for m in quad)

    def gsum(kernel):
        s = 0.0
        for lam in range(0, quad[0].l + quad[1].l + 1):
            for m in range(-lam, lam + 1):
                X = Mode(lam, m)
                g1, g2 = gaunt(*sorted((quad[0], quad[1], X))), gaunt(*sorted((quad[2], quad[3], X)))
                if not (g1.is_zero() or g2.is_zero()):
                    s += g1.to_float() * g2.to_float() * kernel(lam * (lam + 1))
        return s

    four = np.sum(W * ya * yb * yc * yd)
    assert abs(quadruple_integral(*quad).to_float() - four) < 1e-12
    assert abs(gsum(lambda LL: 1.0) - four) < 1e-12
    grad_cd = tc * td + pc * pd
    grad_ab = ta * tb + pa * pb
    assert abs(gsum(lambda LL: (Lc + Ld - LL) / 2) - np.sum(W * ya * yb * grad_cd)) < 1e-12
    assert abs(gsum(lambda LL: (La + Lb - LL) * (Lc + Ld - LL) / 4) - np.sum(W * grad_ab * grad_cd)) < 1e-12


def test_pair_products_are_complete():
    """Y_x Y_y = sum_L G_xyL Y_L with the L list of basis.pair_products: the Parseval sum
    sum_L G_xyL^2 equals int Y_x^2 Y_y^2 (quadrature, 1e-12), so no intermediate harmonic is missing."""
    modes = (Mode(2, -1), Mode(3, 2), Mode(4, -4), Mode(3, 0))
    prods = pair_products(modes)
    fields, W = _fields(modes)
    from codegen.basis import normalisation_weight
    for x in range(len(modes)):
        for y in range(x, len(modes)):
            parseval = sum(float(normalisation_weight(modes[x]) * normalisation_weight(modes[y])
                                 * normalisation_weight(lam) * r * r) / (64 * math.pi)
                           for lam, lst in prods.items() for (p, r) in lst if p == (x, y))
            assert abs(parseval - np.sum(W * fields[x][0] ** 2 * fields[y][0] ** 2)) < 1e-12


QUARTIC_MONOMIALS = [_f ** 4, _f ** 3 * _h, _f ** 2 * _h ** 2, _f * _h ** 3, _h ** 4, _f ** 2 * _p, _f * _h * _p,
                     _h ** 2 * _p, _p ** 2, _f * _k, _h * _k]


def test_quartic_monomial_kernels_against_quadrature():
    """Every quartic monomial in psi, h = Laplacian psi, p = |grad psi|^2, k = Hess psi(grad psi, grad psi)
    (the complete list at 4th order: the divergence in 2H is exactly g h + g_rho p + 2 g_p k), integrated by
    the pairing-kernel rules (incl. the integration by parts of k), equals its quadrature for a random psi
    of five modes (l = 2..4, odd l and sin/cos types). Tolerance 1e-11 relative: round-off of the exact
    coefficients and of the grid sums (the h^4 integrand has size ~ L^4 ~ 1e5 |psi|^4)."""
    modes = (Mode(2, 0), Mode(2, -2), Mode(3, 1), Mode(4, 2), Mode(3, -3))
    rng = np.random.default_rng(11)
    amps = rng.normal(size=len(modes))
    psi = sum(float(a) * real_harmonic_sympy(m, TH_S, PH_S) for a, m in zip(amps, modes))
    s = sp.sin(TH_S)
    pt, pp = sp.diff(psi, TH_S), sp.diff(psi, PH_S)
    lap = sp.diff(s * pt, TH_S) / s + sp.diff(pp, PH_S) / s ** 2
    p = pt ** 2 + pp ** 2 / s ** 2
    k = (pt * sp.diff(p, TH_S) + pp * sp.diff(p, PH_S) / s ** 2) / 2
    TH, PH, W = quadrature_grid(40, 64)
    vals = [np.asarray(v, dtype=float) * np.ones_like(TH)
            for v in sp.lambdify((TH_S, PH_S), [psi, lap, p, k], "numpy")(TH, PH)]
    for mon in QUARTIC_MONOMIALS:
        nf, nh, np_, nk = sp.Poly(mon, _f, _h, _p, _k).monoms()[0]
        direct = np.sum(W * vals[0] ** nf * vals[1] ** nh * vals[2] ** np_ * vals[3] ** nk)
        exp = Expansion(sp.Integer(0), sp.Integer(0), sp.Integer(0), sp.Integer(0),
                        _symmetrise_pairing(_quartic_kernel(mon)))
        got = sum(c[0].to_float() * np.prod(amps[list(q)]) for q, c in quartic_coefficients((exp,), modes).items())
        scale = np.sum(W * np.abs(vals[0] ** nf * vals[1] ** nh * vals[2] ** np_ * vals[3] ** nk))
        assert abs(got - direct) < 1e-11 * scale, (mon, got, direct)


# ------------------------------------------------------------ expansions vs exact shapes


def test_quartic_series_are_fifth_order_accurate():
    """At fixed volume, the quartic series of u00 (volume constraint), A and F have errors O(eps^5)
    (halving eps divides them by 32), while the cubic truncation's are O(eps^4) (ratio 16) for A and F;
    for u00 the 4th-order term vanishes (U4 = 0), so its cubic series is already O(eps^5).
    Tolerance on the ratios: the next term changes them by a relative O(eps) with coefficient
    ratios of order 1..10, i.e. 10 eps_max = 0.4. The quartic term is checked to be resolved
    (larger than the order-4 residual at the smallest eps), so a wrong quartic coefficient
    would leave an O(eps^4) error (ratio 16, outside the band). Quadrature error 1e-13 is below
    1% of the smallest residual (1e-11)."""
    modes = (Mode(2, 0), Mode(2, -2), Mode(3, 1), Mode(4, 2), Mode(3, -3))
    rng = np.random.default_rng(5)
    base = rng.normal(size=len(modes))
    base /= np.linalg.norm(base)
    ev = surface_functions(modes)
    table = cubic_couplings(tuple(modes), use_disk_cache=False)
    series = {"u00": (u00_series(3), u00_series(4)),
              "area": (expand_functional("area", 3), expand_functional("area", 4)),
              "energy": (expand_functional("energy", 3), expand_functional("energy", 4))}
    eps_list = [0.04, 0.02, 0.01]
    err = {name: ([], []) for name in series}
    for eps in eps_list:
        a = eps * base
        A, V, F, u00 = ev(a)
        assert abs(V - 4 * np.pi / 3) < 1e-14
        for name, exact in (("u00", u00), ("area", A), ("energy", F)):
            for o in (0, 1):
                err[name][o].append(exact - evaluate_expansion(series[name][o], modes, a, table))
    tol = 10 * eps_list[0]
    for name, (e3, e4) in err.items():
        r3 = [e3[i] / e3[i + 1] for i in range(2)]
        r4 = [e4[i] / e4[i + 1] for i in range(2)]
        assert all(abs(r / 32 - 1) < tol for r in r4), (name, r4, e4)
        if name == "u00":   # U4 = 0 exactly: the cubic series of u00 is already 5th-order accurate
            assert all(abs(r / 32 - 1) < tol for r in r3), (name, r3, e3)
            continue
        assert all(abs(r / 16 - 1) < tol for r in r3), (name, r3, e3)
        assert abs(e3[-1] - e4[-1]) > 10 * abs(e4[-1]), name


def test_volume_elimination_to_fourth_order():
    """u00 from V = 4 pi/3: u00 = -sum a^2/(4 pi) - (1/(12 pi)) int psi^3 + 0 at 4th order (the u00^2 and
    u00 x quadratic terms cancel exactly: 4 pi U4 = -4 pi U2^2 - U2 sum a^2 = 0); exact symbolic check."""
    u = u00_series(4)
    assert sp.simplify(u.quadratic + 1 / (4 * sp.pi)) == 0 and sp.simplify(u.cubic + 1 / (12 * sp.pi)) == 0
    assert u.quartic == 0 and u.quartic_diag == 0
    area = expand_functional("area", 4)
    # A = 4pi + ... - (1/8) int p^2 + (sum a^2)^2/(4 pi): the raw p^2/8 term and 4 pi U2^2 of (1+u00)^2
    assert sp.simplify(area.quartic_diag - 1 / (4 * sp.pi)) == 0
    assert sp.expand(area.quartic + (L1 + L2 - Lam) * (L3 + L4 - Lam) / 32) == 0


# ------------------------------------------------------------ the l = 2 oracle at quartic order
def _l2_sphere(T, amplitude):
    return np.array([amplitude * np.cos(T) / np.sqrt(2), np.sqrt(2) * amplitude * np.sin(T) / 2, 0.0])


def _model_delta2_coefficient(order, T):
    """Coefficient c4 of Delta^2 in F/kappa on the l = 2 shell at fixed (truncated) area 4pi + Delta, at the
    shape angle T; checks the oracle's Delta and Delta^(3/2) coefficients on the way (round-off, 1e-13).

    On the ray a = x n(T): A = 4pi + al2 x^2 + al3 x^3 + al4 x^4, F = 8pi + be2 x^2 + be3 x^3 + be4 x^4;
    series reversion of A - 4pi = Delta = s^2 gives x = a1 s + a2 s^2 + a3 s^3 and F to s^4."""
    modes = (Mode(2, 0), Mode(2, 2), Mode(2, -2))
    n = _l2_sphere(T, 1.0)
    area, energy = expand_functional("area", order), expand_functional("energy", order)
    quart = quartic_coefficients((energy, area), modes) if order == 4 else {}
    table = cubic_couplings(modes, use_disk_cache=False)

    def ray(exp, col):
        c2 = sum(float(exp.quadratic.subs(L, 6)) * x ** 2 for x in n)
        k3 = float(exp.cubic.subs({L1: 6, L2: 6, L3: 6}))
        c3 = sum(len(set(permutations(t))) * g.to_float() * k3 * n[t[0]] * n[t[1]] * n[t[2]]
                 for t, g in table.items())
        c4 = sum(c[col].to_float() * n[i] * n[j] * n[k] * n[l] for (i, j, k, l), c in quart.items())
        return c2, c3, c4

    al2, al3, al4 = ray(area, 1)
    be2, be3, be4 = ray(energy, 0)
    a1 = 1 / math.sqrt(al2)
    a2 = -al3 * a1 ** 2 / (2 * al2)
    a3 = -(al2 * a2 ** 2 + 3 * al3 * a1 ** 2 * a2 + al4 * a1 ** 4) / (2 * al2 * a1)
    assert abs(be2 * a1 ** 2 - 6) < 1e-13
    assert abs(2 * be2 * a1 * a2 + be3 * a1 ** 3 + (2 / 7) * math.sqrt(10 / math.pi) * math.cos(3 * T)) < 1e-13
    return be2 * (a2 ** 2 + 2 * a1 * a3) + 3 * be3 * a1 ** 2 * a2 + be4 * a1 ** 4


def test_l2_oracle_delta2_coefficient_against_exact_shapes():
    """On the l = 2 sphere the quartic model keeps the oracle (Delta and Delta^(3/2) terms unchanged:
    the quadratic and cubic kernels of order 4 equal those of order 3 symbolically, and the oracle's
    coefficients are asserted numerically) and adds c4(T) Delta^2; c4 matches exact equal-area shapes: the quadrature
    estimate c4_q(Delta) = (F - 8pi - 6 Delta + (2/7) sqrt(10/pi) Delta^(3/2) cos 3T)/Delta^2 differs from
    c4 by O(sqrt Delta), so its Richardson extrapolation 2 c4_q(Delta/4) - c4_q(Delta) differs by O(Delta):
    tolerance 10 Delta |c4| (coefficient ratios up to ~10) at Delta = 0.0016. The cubic model's Delta^2
    coefficient (no quartic terms) is checked to miss it by far more."""
    for name in ("area", "energy"):
        e3, e4 = expand_functional(name, 3), expand_functional(name, 4)
        assert sp.expand(e3.quadratic - e4.quadratic) == 0 and sp.expand(e3.cubic - e4.cubic) == 0
    modes = (Mode(2, 0), Mode(2, 2), Mode(2, -2))
    ev = surface_functions(modes)

    def c4_quadrature(T, Delta):
        # secant on the amplitude for the exact area 4 pi + Delta (A - 4pi = amp^2 (1 + O(amp)))
        x0, x1 = np.sqrt(Delta), np.sqrt(Delta) * 1.001
        g0 = ev(_l2_sphere(T, x0))[0] - 4 * np.pi - Delta
        for _ in range(20):
            A, _, F, _ = ev(_l2_sphere(T, x1))
            g1 = A - 4 * np.pi - Delta
            if abs(x1 - x0) < 1e-15 * x1 or g1 == g0:
                break
            x0, x1, g0 = x1, x1 - g1 * (x1 - x0) / (g1 - g0), g1
        assert abs(g1) < 1e-13
        return (F - 8 * np.pi - 6 * Delta + (2 / 7) * np.sqrt(10 / np.pi) * Delta ** 1.5 * np.cos(3 * T)) / Delta ** 2

    D = 0.0016
    for T in (0.0, np.pi / 3, 1.0):
        ref, ref_cubic = _model_delta2_coefficient(4, T), _model_delta2_coefficient(3, T)
        q1, q2 = c4_quadrature(T, D), c4_quadrature(T, D / 4)
        extrap = 2 * q2 - q1
        assert abs(extrap - ref) < 10 * D * abs(ref), (T, extrap, ref, q1, q2)
        assert abs(ref_cubic - ref) > 100 * abs(extrap - ref), (T, ref_cubic, ref)


# ------------------------------------------------------------ emitted order-4 kernels
@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("kernels4"))


@pytest.fixture(scope="module")
def kernel4(outdir):
    from codegen.emit import emit
    from harmonicvesicle.kernels.loader import load_kernel
    return load_kernel(emit(TruncationKey(3, energy_order=4), outdir))


def test_order4_kernel_matches_exact_drift(kernel4):
    """The compiled order-4 drift and tension equal the sympy drift of the same model (q_max = 3) at a
    random state: round-off, 1e-12 of the largest term."""
    from codegen.hydro import viscosity_contrast
    model = build_model(TruncationKey(3, energy_order=4))
    assert len(model.quartic) > 0 and len(kernel4.tables) == 9
    rng = np.random.default_rng(3)
    u = 0.1 * rng.normal(size=len(model.modes))
    s, om, lam = 2.0, 1.5, 3.0
    a = [sp.Float(x, 30) for x in u]
    exact, sig = symbolic_drift(model, a, sp.Float(s), sp.Float(om), kappa=sp.Float(KAPPA, 30),
                                eta=sp.Float(ETA, 30), r0=sp.Float(R0, 30))
    exact = np.array([float(e.subs(viscosity_contrast, lam)) for e in exact])
    got = kernel4.drift(u, s, om, lam, KAPPA, ETA, R0)
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12 * np.max(np.abs(exact)))
    sig = float(sig.subs(viscosity_contrast, lam))
    assert abs(kernel4.tension(u, s, om, lam, KAPPA, ETA, R0) - sig) < 1e-12 * abs(sig)


def test_order4_kernel_area_energy_against_exact_shape(kernel4):
    """The kernel's area() and energy() are the quartic series: against quadrature of the exact shape
    (V fixed) the error is O(eps^5), |error| < 20 eps^5 (coefficients ~ L^3 / 4 pi at l <= 3 stay below 20),
    and the area gradient is the derivative of area() (central differences, error h^2 |A'''| ~ 1e-9)."""
    modes = tuple(Mode(int(l), int(m)) for l, m in kernel4.modes)
    ev = surface_functions(modes)
    rng = np.random.default_rng(8)
    d = rng.normal(size=len(modes))
    d /= np.linalg.norm(d)
    eps = 0.03
    A, _, F, _ = ev(eps * d)
    assert abs(kernel4.area(eps * d) - A) < 20 * eps ** 5
    assert abs(kernel4.energy(eps * d) - F) < 20 * eps ** 5
    u = eps * d
    g = kernel4.area_gradient(u)
    h = 1e-5
    for i in range(len(u)):
        e = np.zeros_like(u)
        e[i] = h
        assert abs((kernel4.area(u + e) - kernel4.area(u - e)) / (2 * h) - g[i]) < 1e-9


def test_order4_drift_conserves_its_quartic_area(kernel4):
    """With the generated tension, dA4/dt = grad A4 . du/dt = 0 to round-off (1e-12 of |grad A| |du/dt|)
    for random states and flows, and along a trajectory A4 changes only at the integrator's tolerance
    (rtol 1e-11 per step, ~1e3 steps: 1e-8 of the excess area)."""
    assert_drift_conserves_area(kernel4)


def _trajectory_difference(Delta, outdir, q_max=2, symmetric_only=True):
    """Max over 4 tau of |u4 - u3| / |u3| for the order-3 and order-4 kernels from the same state (LTV scaling
    S = 1.5, Lambda = 0.8, lambda = 1, kappa = eta = r0 = 1)."""
    from scipy.integrate import solve_ivp
    from codegen.emit import emit
    from harmonicvesicle.kernels.loader import load_kernel
    ks = {o: load_kernel(emit(TruncationKey(q_max, symmetric_only=symmetric_only, energy_order=o), outdir))
          for o in (3, 4)}
    n = len(ks[3].modes)
    d = np.random.default_rng(1).normal(size=n)
    d /= np.linalg.norm(d)
    S_val, Lam_val, lam_val = 1.5, 0.8, 1.0
    e = np.sqrt(Delta)
    s = 3 * np.sqrt(3) * Delta * S_val / (14 * np.pi)
    om = s * Lam_val * 8 * np.sqrt(30 * np.pi) / ((23 * lam_val + 32) * e)
    tau = S_val * Lam_val / (2 * om)
    ts = np.linspace(0, 4 * tau, 41)
    ys = {}
    for o, k in ks.items():
        ys[o] = solve_ivp(lambda t, u: k.drift(u, s, om, lam_val, 1.0, 1.0, 1.0), (0, ts[-1]), d * e / np.sqrt(2),
                          t_eval=ts, rtol=1e-11, atol=1e-14 * e, method="DOP853").y
    return np.max(np.linalg.norm(ys[4] - ys[3], axis=0) / np.linalg.norm(ys[3], axis=0))


@pytest.mark.parametrize("q_max, symmetric_only", [(2, True), (3, False)])
def test_order4_trajectory_stays_close_to_order3(outdir, q_max, symmetric_only):
    """The quartic terms are relative O(Delta) corrections of the forces (a^4 against a^2), so over 4 tau
    the order-4 trajectory leaves the order-3 one by a relative O(Delta): dividing Delta by 4 divides the
    difference by 4 (tolerance 20%: the next correction is relative O(sqrt Delta) with coefficient up to ~10
    at sqrt Delta = 0.02), and the difference stays below 10 Delta."""
    d1, d2 = (_trajectory_difference(D, outdir, q_max, symmetric_only) for D in (4e-4, 1e-4))
    assert d1 < 10 * 4e-4 and d2 < 10 * 1e-4
    assert abs(d1 / d2 / 4 - 1) < 0.2, (d1, d2)
