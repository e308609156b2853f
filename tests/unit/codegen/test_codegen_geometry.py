"""Tests of codegen.geometry: area, volume and Helfrich energy expansions.

Independent reference: the surface X = rho(theta, phi) e_r is differentiated
symbolically, 2H and dA come from the first and second fundamental forms
(not from the variational formula used in the derivation), and the integrals
are done by Gauss-Legendre x uniform quadrature (spectral accuracy for these
analytic integrands; 1e-13 at the grids used, checked by grid doubling).
"""

import numpy as np
import pytest
import sympy as sp

from codegen.basis import Mode, cubic_couplings, gaunt
from codegen.geometry import L, L1, L2, L3, evaluate_expansion, expand_functional
from exact_shapes import surface_functions



def test_quadratic_area_relation_and_energy_spectrum():
    """Delta = sum (l-1)(l+2)/2 a^2 and F2 = (kappa/2) sum (l-1)l(l+1)(l+2) a^2 come out of the expansion."""
    area, energy = expand_functional("area"), expand_functional("energy")
    l = sp.Symbol("l")
    assert sp.expand(area.quadratic.subs(L, l * (l + 1)) - (l - 1) * (l + 2) / 2) == 0
    assert sp.expand(energy.quadratic.subs(L, l * (l + 1)) - (l - 1) * l * (l + 1) * (l + 2) / 2) == 0
    assert area.constant == 4 * sp.pi and energy.constant == 8 * sp.pi
    assert sp.expand(area.cubic + sp.Rational(2, 3)) == 0
    assert sp.expand(energy.cubic - (2 * (L1 + L2 + L3) - (L1 ** 2 + L2 ** 2 + L3 ** 2)) / 6) == 0


@pytest.mark.parametrize("modes", [
    (Mode(2, 0), Mode(2, -2), Mode(3, 1), Mode(4, 2)),
    (Mode(2, 1), Mode(3, -3), Mode(3, 0), Mode(2, -1), Mode(4, 0)),
])
def test_expansions_converge_at_predicted_order(modes):
    """Error of the cubic series of A and F at fixed V is O(eps^4): halving eps divides it by 16.

    The cubic term is checked to be resolved (much larger than the residual), so
    a wrong cubic coefficient would show up as an O(eps^3) error. The next correction
    changes the ratio by a relative O(eps) (coefficient ratio of order 1..10):
    the tolerance is 10 eps_max.
    """
    rng = np.random.default_rng(5)
    base = rng.normal(size=len(modes))
    base /= np.linalg.norm(base)
    ev = surface_functions(modes)
    area, energy = expand_functional("area"), expand_functional("energy")
    table = cubic_couplings(tuple(modes), use_disk_cache=False)
    q2 = lambda e: sp.lambdify(L, e.quadratic)
    eps_list = [0.02, 0.01, 0.005]
    err3 = {"area": [], "energy": []}
    err2 = {"area": [], "energy": []}
    for eps in eps_list:
        a = eps * base
        A, V, F, _ = ev(a)
        for name, exact, exp in (("area", A, area), ("energy", F, energy)):
            s3 = evaluate_expansion(exp, modes, a, table)
            s2 = float(exp.constant) + sum(float(q2(exp)(m.l * (m.l + 1))) * x * x for m, x in zip(modes, a))
            err3[name].append(exact - s3)
            err2[name].append(exact - s2)
    tol = 10 * eps_list[0]
    for name in ("area", "energy"):
        r3 = [err3[name][i] / err3[name][i + 1] for i in range(2)]
        r2 = [err2[name][i] / err2[name][i + 1] for i in range(2)]
        assert all(abs(r / 16 - 1) < tol for r in r3), (name, r3, err3[name])
        # the cubic term is resolved: at the smallest eps it exceeds the residual error, so a
        # relative error of the cubic coefficient larger than tol would spoil the eps^4 scaling
        assert abs(err2[name][-1] - err3[name][-1]) > abs(err3[name][-1]), name


def l2_sphere(T, amplitude):
    """Real modes (2,0), (2,2), (2,-2) of u20 = A cos T / sqrt2, |u_2,+-2| = A sin T / 2 (arg 0)."""
    # complex u22 = (A/2) sin T real -> a_22 = sqrt2 * Re u22, a_2,-2 = 0
    return np.array([amplitude * np.cos(T) / np.sqrt(2), np.sqrt(2) * amplitude * np.sin(T) / 2, 0.0])


def test_cubic_energy_oracle_symbolic():
    """On the l = 2 shell at fixed TRUE excess area Delta (A2 + A3 = Delta), F/kappa = 8pi + 6 Delta
    - (2/7) sqrt(10/pi) Delta^(3/2) cos 3T + O(Delta^2). On the quadratic sphere (A2 = Delta) the bare
    cubic Helfrich term alone is -(3/7) sqrt(10/pi): the difference is the tension -6 times the cubic area."""
    T, eps, r1 = sp.symbols("T epsilon r1", real=True)
    modes = (Mode(2, 0), Mode(2, 2), Mode(2, -2))
    n = [sp.cos(T) / sp.sqrt(2), sp.sqrt(2) * sp.sin(T) / 2, 0]
    area, energy = expand_functional("area"), expand_functional("energy")

    def series(exp, a):
        val = exp.constant + sum(exp.quadratic.subs(L, 6) * x ** 2 for x in a)
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    g = gaunt(modes[i], modes[j], modes[k])
                    if not g.is_zero():
                        val += g.to_sympy() * exp.cubic.subs({L1: 6, L2: 6, L3: 6}) * a[i] * a[j] * a[k]
        return sp.expand(val)

    # quadratic sphere: A2 = Delta = eps^2
    a = [eps * x for x in n]
    assert sp.simplify(series(area, a).coeff(eps, 2) - 1) == 0
    bare = sp.simplify(series(energy, a).coeff(eps, 3))
    assert sp.simplify(bare + sp.Rational(3, 7) * sp.sqrt(10 / sp.pi) * sp.cos(3 * T)) == 0
    # true area: amplitude eps + r1 eps^2 with A(a) - 4pi = eps^2 + O(eps^4)
    a = [(eps + r1 * eps ** 2) * x for x in n]
    sol = sp.solve(sp.simplify(series(area, a).coeff(eps, 3)), r1)[0]
    e3 = sp.simplify(series(energy, a).subs(r1, sol).expand().coeff(eps, 3))
    assert sp.simplify(e3 + sp.Rational(2, 7) * sp.sqrt(10 / sp.pi) * sp.cos(3 * T)) == 0
    e2 = sp.simplify(series(energy, a).subs(r1, sol).expand().coeff(eps, 2))
    assert e2 == 6


def test_cubic_energy_oracle_quadrature():
    """Independent numerical check of the oracle: exact shapes of equal true area, prolate (T=0)
    vs oblate (T=pi/3): F(0) - F(pi/3) = -(4/7) sqrt(10/pi) kappa Delta^(3/2) (1 + O(sqrt Delta)).
    The relative deviation must shrink like sqrt(Delta) (quartic terms)."""
    modes = (Mode(2, 0), Mode(2, 2), Mode(2, -2))
    ev = surface_functions(modes)

    def energy_at_area(T, Delta):
        amp = np.sqrt(Delta)
        for _ in range(40):  # secant-free fixed point on the amplitude: A - 4pi = Delta (to 1e-12: the
            # quadrature's round-off moves the amplitude by ~1e-14, below which the iteration never settles)
            A, _, F, _ = ev(l2_sphere(T, amp))
            amp_new = amp * np.sqrt(Delta / (A - 4 * np.pi))
            if abs(amp_new - amp) < 1e-12:
                break
            amp = amp_new
        return F

    devs = []
    for Delta in (0.01, 0.0025):
        diff = energy_at_area(0.0, Delta) - energy_at_area(np.pi / 3, Delta)
        oracle = -(4 / 7) * np.sqrt(10 / np.pi) * Delta ** 1.5
        devs.append(diff / oracle - 1)
    # the deviation is O(sqrt(Delta)): at sqrt(Delta) = 0.1 it is below 0.1 * (coefficient <~ 3)
    assert abs(devs[0]) < 0.3 and abs(devs[1]) < 0.15
    # and it halves with sqrt(Delta) (ratio 2 within the O(Delta) correction, +-40% at sqrt Delta = 0.1)
    assert abs(devs[0] / devs[1] / 2 - 1) < 0.4 or abs(devs[1]) < 1e-3
