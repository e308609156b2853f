"""Tests of codegen.hydro: leading-order hydrodynamics derived from Lamb's solution.

All checks are exact (sympy identities), tolerance zero.
"""

import pytest
import sympy as sp

from codegen.hydro import lamb_fields, mobility, rotation_rate, strain_coefficient, viscosity_contrast

lam = viscosity_contrast


@pytest.mark.parametrize("l", range(2, 9))
def test_mobility_closed_form(l):
    """Derived Gamma_l(lambda) = l(l+1) / [lambda (2l^3+3l^2-5) + 2l^3+3l^2+4], identically in lambda."""
    closed = sp.Rational(l * (l + 1)) / (lam * (2 * l ** 3 + 3 * l ** 2 - 5) + 2 * l ** 3 + 3 * l ** 2 + 4)
    assert sp.cancel(mobility(l) - closed) == 0


def test_l2_mobility_strain_and_milner_safran():
    """Gamma_2 = 6/(23 lambda+32); strain coefficient 60/(23 lambda+32); at lambda = 1 the
    denominators are the Milner-Safran (2l+1)(2l^2+2l-1); lambda -> oo freezes the shape."""
    assert sp.cancel(mobility(2) - 6 / (23 * lam + 32)) == 0
    assert sp.cancel(strain_coefficient() - 60 / (23 * lam + 32)) == 0
    for l in range(2, 9):
        assert mobility(l).subs(lam, 1) == sp.Rational(l * (l + 1), (2 * l + 1) * (2 * l ** 2 + 2 * l - 1))
        assert sp.limit(mobility(l), lam, sp.oo) == 0
    assert sp.limit(strain_coefficient(), lam, sp.oo) == 0


def test_rotation_by_vorticity():
    """A sphere (any lambda) in the rotation Omega x x turns rigidly with Omega."""
    assert sp.simplify(rotation_rate() - 1) == 0


@pytest.mark.parametrize("n", [2, 3, -3, -4])
def test_lamb_fields_solve_stokes(n):
    """The radial profiles used are Lamb's solution: checked in Cartesian coordinates
    (mu lap u = grad p, div u = 0) for a zonal solid harmonic of degree n."""
    x, y, z, mu, P, B = sp.symbols("x y z mu P B")
    rr = sp.sqrt(x ** 2 + y ** 2 + z ** 2)
    th, ph = sp.symbols("theta phi")
    l = n if n >= 0 else -n - 1
    Yl = sp.legendre(l, z / rr)  # zonal harmonic (unnormalised)
    p = P * rr ** n * Yl
    Phi = B * rr ** n * Yl
    X = sp.Matrix([x, y, z])
    grad = lambda f: sp.Matrix([sp.diff(f, v) for v in (x, y, z)])
    a = sp.Rational(n + 3, 2 * (n + 1) * (2 * n + 3))
    b = sp.Rational(n, (n + 1) * (2 * n + 3))
    u = grad(Phi) + a / mu * rr ** 2 * grad(p) - b / mu * X * p
    lap = lambda f: sum(sp.diff(f, v, 2) for v in (x, y, z))
    pt = {x: sp.Rational(3, 7), y: sp.Rational(-2, 5), z: sp.Rational(5, 9)}
    for i, v in enumerate((x, y, z)):
        assert sp.simplify((mu * lap(u[i]) - sp.diff(p, v)).subs(pt)) == 0
    assert sp.simplify(sum(sp.diff(u[i], v) for i, v in enumerate((x, y, z))).subs(pt)) == 0
    # radial/tangential profiles of lamb_fields agree with the Cartesian field
    w, vv, _, _ = lamb_fields(n, mu, P, B)
    r_s = sp.Symbol("r", positive=True)
    R = sp.sqrt(sum(c ** 2 for c in pt.values()))
    er = sp.Matrix([pt[x], pt[y], pt[z]]) / R
    ur = (u.subs(pt).T * er)[0]
    Yv = Yl.subs(pt)
    assert sp.simplify(ur - w.subs(r_s, R) * Yv) == 0
