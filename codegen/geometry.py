"""Area, volume and Helfrich bending energy of a nearly spherical shape, expanded exactly.

Stage: codegen (symbolic layer).

Shape (unit radius, r0 = 1)::

    rho(theta, phi) = 1 + f,   f = u_00 + psi,   psi = sum_{l>=2} a_lm Y_lm  (real modes)

Derivation (done by sympy in :func:`local_densities`, from first principles):

* metric of the radial graph ``g = rho^2 gamma + d rho d rho`` gives
  ``dA = rho W dOmega`` with ``W = sqrt(rho^2 + p)``, ``p = |grad f|^2``;
* the first variation of the area, ``delta A = int 2H delta n dA`` with the
  normal displacement ``delta n = delta rho rho / W``, gives
  ``rho^2 (2H) = W + rho^2/W - div(rho grad f / W)`` (sphere: 2H = 2/R > 0);
  the divergence is expanded with ``h = Laplacian f`` and
  ``k = Hess f(grad f, grad f)`` (``grad p . grad f = 2 k``);
* energy density ``(1/2) (2H)^2 rho W`` (energy in units of kappa),
  volume density ``rho^3 / 3``.

The densities are expanded in powers of the amplitude (f, h of order 1, p of
order 2, k of order 3). Their integrals over the unit sphere are then written
with exact Gaunt-type kernels: for a cubic monomial the sum over ordered mode
triples ``sum_ijk a_i a_j a_k G_ijk K(L_i, L_j, L_k)`` with ``L = l(l+1)`` and
``G_ijk = int Y_i Y_j Y_k`` (see ``basis``); a factor f in slot i contributes 1,
h contributes ``-L_i``, ``f p`` contributes ``(L_j + L_k - L_i)/2`` (slot i
the f), ``h p`` contributes ``-L_i (L_j + L_k - L_i)/2``, and ``k = -hp/2`` after
one integration by parts. ``u_00`` is eliminated order by order from
``V = 4 pi / 3``; it enters only through the linear term of the density.

Results (tests check them against quadrature of finite-amplitude shapes)::

    A / r0^2 = 4 pi + sum (l-1)(l+2)/2 a_lm^2 - (2/3) sum_ijk G_ijk a_i a_j a_k + O(a^4)
    F / kappa = 8 pi + (1/2) sum (l-1) l (l+1) (l+2) a_lm^2
                + (1/6) sum_ijk G_ijk [2 (L_i+L_j+L_k) - (L_i^2+L_j^2+L_k^2)] a_i a_j a_k + O(a^4)

Only energy order 3 is derived; order 4 (four-harmonic integrals, u_00 x
quadratic couplings) is not.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import permutations

import sympy as sp

__all__ = ["Expansion", "local_densities", "expand_functional", "u00_series",
           "evaluate_expansion", "L", "L1", "L2", "L3"]

L, L1, L2, L3 = sp.symbols("L L1 L2 L3", positive=True)
_f, _h, _p, _k, _eps = sp.symbols("f h p k epsilon")


@dataclass(frozen=True)
class Expansion:
    """value = constant + linear_u00 * u00 + sum quadratic(L) a^2 + sum_ijk G_ijk cubic(L_i,L_j,L_k) a_i a_j a_k."""

    constant: sp.Expr
    linear_u00: sp.Expr
    quadratic: sp.Expr   # per-mode coefficient of a_lm^2, polynomial in L
    cubic: sp.Expr       # symmetric kernel in L1, L2, L3 (ordered-triple sum)


@lru_cache(maxsize=None)
def local_densities(order: int = 3) -> dict:
    """Series (to ``order`` in the amplitude) of the area, volume and energy densities per dOmega."""
    if order != 3:
        raise NotImplementedError(f"energy order = {order} is not derived yet; allowed: 3")
    rho = 1 + _eps * _f
    p = _eps ** 2 * _p
    h = _eps * _h
    k = _eps ** 3 * _k
    W = sp.sqrt(rho ** 2 + p)
    R, P = sp.symbols("R P", positive=True)
    g = R / sp.sqrt(R ** 2 + P)                      # rho / W as a function of (rho, p)
    g_rho, g_p = sp.diff(g, R), sp.diff(g, P)
    sub = {R: rho, P: p}
    div_term = g.subs(sub) * h + g_rho.subs(sub) * p + 2 * g_p.subs(sub) * k
    two_H = (W + rho ** 2 / W - div_term) / rho ** 2
    dens = {
        "area": rho * W,
        "volume": rho ** 3 / 3,
        "energy": sp.Rational(1, 2) * two_H ** 2 * rho * W,
    }
    out = {}
    for name, d in dens.items():
        s = sp.series(d, _eps, 0, order + 1).removeO()
        out[name] = sp.expand(s.subs(_eps, 1))
    return out


def _cubic_kernel(monomial) -> sp.Expr:
    """Symmetrised kernel K(L1,L2,L3) of the integral of a cubic monomial in f, h, p, k."""
    powers = sp.Poly(monomial, _f, _h, _p, _k).monoms()[0]
    nf, nh, np_, nk = powers
    Ls = (L1, L2, L3)
    if nk == 1:  # int k = -(1/2) int h p
        return -sp.Rational(1, 2) * _cubic_kernel(_h * _p)
    if np_ == 1:
        # slot 1 carries f or h, slots 2 and 3 the gradients: int Y1 grad Y2.grad Y3 = (L2+L3-L1)/2 G
        base = (L2 + L3 - L1) / 2
        kern = base if nf == 1 else -L1 * base
    else:
        kern = sp.Integer(1)
        for slot in range(nh):
            kern *= -Ls[slot]
    perms = list(permutations(Ls))
    return sp.expand(sum(kern.subs(dict(zip(Ls, pm)), simultaneous=True) for pm in perms) / len(perms))


_QUADRATIC_FORMS = {  # integral of a quadratic monomial of psi, per mode, in terms of L
    (2, 0, 0, 0): sp.Integer(1),   # f^2
    (1, 1, 0, 0): -L,              # f h
    (0, 2, 0, 0): L ** 2,          # h^2
    (0, 0, 1, 0): L,               # p
}


def _integrate(density) -> Expansion:
    poly = sp.Poly(density, _f, _h, _p, _k)
    const = sp.Integer(0)
    lin_u00 = sp.Integer(0)
    quad = sp.Integer(0)
    cubic = sp.Integer(0)
    for mon, c in zip(poly.monoms(), poly.coeffs()):
        nf, nh, np_, nk = mon
        order = nf + nh + 2 * np_ + 3 * nk
        if order == 0:
            const += 4 * sp.pi * c
        elif order == 1:
            if nf == 1:
                lin_u00 += 4 * sp.pi * c   # int f = 4 pi u00 (int psi = 0); int h = 0
        elif order == 2:
            quad += c * _QUADRATIC_FORMS[mon]
        elif order == 3:
            cubic += c * _cubic_kernel(_f ** nf * _h ** nh * _p ** np_ * _k ** nk)
    return Expansion(sp.nsimplify(const), sp.simplify(lin_u00), sp.factor(quad), sp.expand(cubic))


@lru_cache(maxsize=None)
def raw_expansion(name: str, order: int = 3) -> Expansion:
    """Integral of a density before u00 is eliminated (u00 enters via ``linear_u00`` only)."""
    return _integrate(local_densities(order)[name])


@lru_cache(maxsize=None)
def u00_series(order: int = 3) -> Expansion:
    """u00 slaved to V = 4 pi/3: u00 = sum quadratic a^2 + sum G cubic a a a + O(a^4)."""
    v = raw_expansion("volume", order)
    target = sp.Rational(4, 3) * sp.pi
    assert sp.simplify(v.constant - target) == 0
    # v.constant + v.linear_u00 u00 + quad + cubic = target, order by order (u00 = O(a^2))
    return Expansion(sp.Integer(0), sp.Integer(0), sp.factor(-v.quadratic / v.linear_u00),
                     sp.expand(-v.cubic / v.linear_u00))


@lru_cache(maxsize=None)
def expand_functional(name: str, order: int = 3) -> Expansion:
    """Area or energy (name = 'area' | 'energy') at fixed volume 4 pi / 3, u00 eliminated."""
    if name not in ("area", "energy"):
        raise ValueError(f"name = {name!r}; allowed: 'area', 'energy'")
    raw = raw_expansion(name, order)
    u = u00_series(order)
    return Expansion(raw.constant, sp.Integer(0),
                     sp.factor(raw.quadratic + raw.linear_u00 * u.quadratic),
                     sp.factor(raw.cubic + raw.linear_u00 * u.cubic))


def evaluate_expansion(exp: Expansion, modes, amplitudes, gaunt_table=None) -> float:
    """Numerical value of an expansion for real mode amplitudes (float; for tests)."""
    from .basis import cubic_couplings, degree_eigenvalue
    amps = [float(a) for a in amplitudes]
    qf = sp.lambdify(L, exp.quadratic)
    cf = sp.lambdify((L1, L2, L3), exp.cubic)
    val = float(exp.constant)
    for md, a in zip(modes, amps):
        val += float(qf(degree_eigenvalue(md.l))) * a * a
    table = gaunt_table if gaunt_table is not None else cubic_couplings(tuple(modes))
    for (i, j, k), g in table.items():
        mult = len(set(permutations((i, j, k))))
        Ls = [degree_eigenvalue(modes[x].l) for x in (i, j, k)]
        val += mult * g.to_float() * float(cf(*Ls)) * amps[i] * amps[j] * amps[k]
    return val
