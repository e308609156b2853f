"""Leading-order hydrodynamics of a nearly spherical vesicle, derived from Lamb's solution.

Stage: codegen (symbolic layer). Units: outer viscosity eta = 1, radius r0 = 1.

Lamb's general solution of mu lap u = grad p, div u = 0 built on solid
harmonics of degree n (n = l inside, n = -(l+1) outside)::

    u = grad Phi_n + (n+3)/(2 mu (n+1)(2n+3)) r^2 grad p_n - n/(mu (n+1)(2n+3)) x p_n
        + curl(x chi_n),         pressure = p_n

With p_n = P r^n Y, Phi_n = B r^n Y, chi_n = C r^n Y and
``grad(r^n Y) = r^(n-1) (n Y e_r + grad_s Y)`` the velocity is
``u = w(r) Y e_r + v(r) grad_s Y + z(r) e_r x grad_s Y``. At the membrane
(r = 1, linear order) the conditions are, per degree l:

* continuity of velocity (w and v; z for the toroidal part);
* membrane incompressibility ``div_s u = (2 w - L v) Y = 0``, L = l(l+1);
* normal stress: ``[-p + 2 mu w'] = -f_n + 2 s`` (outer minus inner; f_n Y the
  normal elastic force per area, outward positive; the membrane force of a
  tension field sigma is ``grad_s sigma - 2H sigma n``, and its perturbation
  ``s Y`` on the unit sphere contributes ``-2 s Y`` normally);
* tangential stress: ``[mu (v' - v + w)] + s = 0``, with ``s Y`` the
  perturbation of the tension (its surface gradient is the tangential force);
* toroidal: ``[mu (z' - z)] = 0``.

:func:`degree_response` solves this 5x5 linear system with sympy for a given
degree l and returns the normal membrane velocity for unit normal force (the
mobility Gamma_l, with du/dt = Gamma_l f_n / eta) and, for l = 2, the normal
velocity driven by the imposed strain Phi_inf = (1/2) r^2 e Y_2 (the strain
coefficient: du_2m/dt = c e_2m with e_2m = int Y_2m x.E.x). The toroidal
l = 1 problem gives the rotation rate of the membrane in the imposed
rotation Omega x x (derived: exactly Omega, for any lambda).
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp

__all__ = ["viscosity_contrast", "degree_response", "mobility", "strain_coefficient",
           "rotation_rate", "lamb_fields"]

viscosity_contrast = sp.Symbol("lambda", positive=True)
_r = sp.Symbol("r", positive=True)


def lamb_fields(n, mu, P, B, C=0):
    """Radial profiles (w, v, z, pressure) of Lamb's solution of degree n (solid harmonics r^n Y)."""
    n = sp.Integer(n)
    alpha = (n + 3) / (2 * (n + 1) * (2 * n + 3))
    beta = n / ((n + 1) * (2 * n + 3))
    # grad(r^n Y) = r^(n-1) (n Y e_r + grad_s Y); x p_n = P r^(n+1) Y e_r; curl(x chi) = -x cross grad chi
    w = B * n * _r ** (n - 1) + (P / mu) * (alpha * n - beta) * _r ** (n + 1)
    v = B * _r ** (n - 1) + (P / mu) * alpha * _r ** (n + 1)
    z = -C * _r ** n
    pressure = P * _r ** n
    return w, v, z, pressure


def _traction(w, v, pressure, mu):
    """Normal and tangential (grad_s Y) traction coefficients at r = 1."""
    t_n = -pressure + 2 * mu * sp.diff(w, _r)
    t_s = mu * (sp.diff(v, _r) - v / _r + w / _r)
    return t_n.subs(_r, 1), t_s.subs(_r, 1)


@lru_cache(maxsize=None)
def degree_response(l: int):
    """Solve the Lamb problem of degree l >= 2; returns (mobility, strain_response) as functions of lambda.

    mobility: normal velocity at r = 1 per unit normal force (eta = r0 = 1);
    strain_response: normal velocity per unit e for Phi_inf = r^2 e Y / 2 (only l = 2; else 0).
    """
    if l < 2:
        raise ValueError(f"l = {l}; allowed: l >= 2 (l = 0 volume, l = 1 translation)")
    lam = viscosity_contrast
    Pi, Bi, Pe, Be, s, f_n, e = sp.symbols("P_i B_i P_e B_e s f_n e")
    L = l * (l + 1)
    wi, vi, _, pi_ = lamb_fields(l, lam, Pi, Bi)
    we, ve, _, pe = lamb_fields(-(l + 1), 1, Pe, Be)
    if l == 2:  # imposed pure strain: potential flow Phi = e r^2 Y / 2, no pressure
        winf, vinf, _, pinf = lamb_fields(2, 1, 0, e / 2)
    else:
        winf = vinf = pinf = sp.Integer(0)
    wo, vo, po = we + winf, ve + vinf, pe + pinf
    tni, tsi = _traction(wi, vi, pi_, lam)
    tno, tso = _traction(wo, vo, po, 1)
    at1 = lambda x: sp.sympify(x).subs(_r, 1)
    eqs = [
        sp.Eq(at1(wi), at1(wo)),
        sp.Eq(at1(vi), at1(vo)),
        sp.Eq(2 * at1(wi) - L * at1(vi), 0),
        sp.Eq(tno - tni, -f_n + 2 * s),   # tension perturbation: force grad_s(sY) - 2H s Y n, 2H = 2
        sp.Eq(tso - tsi + s, 0),
    ]
    sol = sp.solve(eqs, [Pi, Bi, Pe, Be, s], dict=True)[0]
    w_membrane = sp.expand(at1(wi).subs(sol))
    mob = sp.factor(sp.cancel(w_membrane.coeff(f_n)))
    strain = sp.factor(sp.cancel(w_membrane.coeff(e)))
    return mob, strain


def mobility(l: int):
    """Gamma_l(lambda): du_lm/dt = -(kappa/(eta r0^3)) Gamma_l dF/du_lm (F in units of kappa)."""
    return degree_response(l)[0]


def strain_coefficient():
    """c(lambda) in du_2m/dt = c e_2m, e_2m = int Y_2m (x.E.x) over the unit sphere."""
    return degree_response(2)[1]


@lru_cache(maxsize=None)
def rotation_rate():
    """Angular velocity of the membrane (units of the imposed Omega) in the rotation Omega x x.

    Toroidal l = 1 problem: inside chi = C_i r Y_1, outside C_e r^-2 Y_1, imposed rigid rotation
    z_inf = -r (e_r x grad_s Y_1 component); continuity of z and of the shear stress mu (z' - z).
    """
    lam = viscosity_contrast
    Ci, Ce = sp.symbols("C_i C_e")
    zi = lamb_fields(1, lam, 0, 0, Ci)[2]
    ze = lamb_fields(-2, 1, 0, 0, Ce)[2]
    zinf = lamb_fields(1, 1, 0, 0, 1)[2]
    zo = ze + zinf
    stress = lambda z, mu: (mu * (sp.diff(z, _r) - z / _r)).subs(_r, 1)
    sol = sp.solve([sp.Eq(zi.subs(_r, 1), zo.subs(_r, 1)), sp.Eq(stress(zi, lam), stress(zo, 1))],
                   [Ci, Ce], dict=True)[0]
    return sp.simplify(sol[Ci] / 1)  # membrane rotates as chi_i = C_i r Y_1, imposed has C = 1
