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

Energy order 4 (``order=4``): the quartic monomials are integrated with pairing
kernels ``sum_L G_abL G_cdL K(L_a,L_b,L_c,L_d,L_L)`` (see :func:`_quartic_kernel`,
:func:`quartic_coefficients` and codegen/NOTES.md), u_00 enters through
u00^2 and u00 x quadratic terms (U4 = 0 exactly), giving a diagonal part
``sum D(L_a, L_c) a_a^2 a_c^2``. Area: ``A4 = -(1/8) int p^2 + (sum a^2)^2/(4 pi)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from fractions import Fraction
from itertools import permutations

import sympy as sp

__all__ = ["Expansion", "local_densities", "expand_functional", "u00_series",
           "evaluate_expansion", "quartic_coefficients", "L", "L1", "L2", "L3", "L4", "Lam"]

L, L1, L2, L3 = sp.symbols("L L1 L2 L3", positive=True)
L4, Lam = sp.symbols("L4 Lambda", positive=True)
_f, _h, _p, _k, _eps = sp.symbols("f h p k epsilon")


@dataclass(frozen=True)
class Expansion:
    """value = constant + linear_u00 * u00 + sum quadratic(L) a^2 + sum_ijk G_ijk cubic(L_i,L_j,L_k) a_i a_j a_k."""

    constant: sp.Expr
    linear_u00: sp.Expr
    quadratic: sp.Expr   # per-mode coefficient of a_lm^2, polynomial in L
    cubic: sp.Expr       # symmetric kernel in L1, L2, L3 (ordered-triple sum)
    # energy order 4 only (zero otherwise):
    quartic: sp.Expr = sp.Integer(0)        # pairing kernel K(L1,L2,L3,L4,Lam), see quartic_coefficients
    quartic_diag: sp.Expr = sp.Integer(0)   # D(L1, L2): + sum_{a,c} D(L_a, L_c) a_a^2 a_c^2
    u00_squared: sp.Expr = sp.Integer(0)    # coefficient of u00^2 (raw expansions)
    u00_quadratic: sp.Expr = sp.Integer(0)  # per-mode coefficient of u00 a_lm^2 (raw expansions)


@lru_cache(maxsize=None)
def local_densities(order: int = 3) -> dict:
    """Series (to ``order`` in the amplitude) of the area, volume and energy densities per dOmega."""
    if order not in (3, 4):
        raise NotImplementedError(f"energy order = {order} is not derived; allowed: 3, 4")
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


def _quartic_kernel(monomial) -> sp.Expr:
    """Pairing kernel K(L1,L2,L3,L4,Lam) of the integral of a quartic monomial in psi, h, p, k.

    Meaning: int monomial = sum over ordered mode quadruples (a,b,c,d) of
    a_a a_b a_c a_d sum_L G_abL G_cdL K(L_a, L_b, L_c, L_d, Lam = L_L),
    the sum over all real harmonics L (complete: sum_L G_abL G_cdL = int Y_a Y_b Y_c Y_d).
    Rules: psi in a slot gives 1, h gives -L_slot;
    grad Y_c . grad Y_d = sum_L (L_c + L_d - Lam)/2 G_cdL Y_L (from Laplacian(Y_c Y_d));
    k = Hess psi(grad psi, grad psi) = grad psi . grad p / 2 is integrated by parts:
    int X k = -(1/2) int p (grad X . grad psi + X h).
    Returned unsymmetrised (quartic_coefficients symmetrises).
    """
    nf, nh, np_, nk = sp.Poly(monomial, _f, _h, _p, _k).monoms()[0]
    grad34 = (L3 + L4 - Lam) / 2
    grad12 = (L1 + L2 - Lam) / 2
    if nk == 1:
        if nf == 1:   # int psi k = -(1/2) int p^2 - (1/2) int psi h p
            return -sp.Rational(1, 2) * (_quartic_kernel(_p ** 2) + _quartic_kernel(_f * _h * _p))
        # int h k = -(1/2) int p grad h . grad psi - (1/2) int h^2 p ; p in slots 1,2, h in slot 3
        return -sp.Rational(1, 2) * (-L3 * grad12 * grad34 + _quartic_kernel(_h ** 2 * _p))
    if np_ == 2:
        return grad12 * grad34
    Ls = (L1, L2, L3, L4)
    kern = sp.Integer(1)
    for slot in range(nh):
        kern *= -Ls[slot]
    if np_ == 1:   # slots 1, 2 carry psi/h, slots 3, 4 the gradient pair
        kern *= grad34
    return kern


_PAIRING_SYMMETRY = (  # permutations of (L1, L2, L3, L4) that leave G_12L G_34L invariant
    (L1, L2, L3, L4), (L2, L1, L3, L4), (L1, L2, L4, L3), (L2, L1, L4, L3),
    (L3, L4, L1, L2), (L4, L3, L1, L2), (L3, L4, L2, L1), (L4, L3, L2, L1))


def _symmetrise_pairing(kern) -> sp.Expr:
    Ls = (L1, L2, L3, L4)
    return sp.expand(sum(kern.subs(dict(zip(Ls, pm)), simultaneous=True) for pm in _PAIRING_SYMMETRY) / 8)


def _integrate(density, order: int = 3) -> Expansion:
    poly = sp.Poly(density, _f, _h, _p, _k)
    const = sp.Integer(0)
    lin_u00 = sp.Integer(0)
    quad = sp.Integer(0)
    cubic = sp.Integer(0)
    quartic = sp.Integer(0)
    u00_sq = sp.Integer(0)
    u00_quad = sp.Integer(0)
    max_order = order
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
        elif order == 4:
            quartic += c * _quartic_kernel(_f ** nf * _h ** nh * _p ** np_ * _k ** nk)
        if max_order >= 4 and nf >= 1:
            # f = u00 + psi with u00 = O(a^2): the u00 parts of the same monomials at 4th order
            rest = (nf - 1, nh, np_, nk)
            if order == 3 and rest in _QUADRATIC_FORMS:   # nf u00 x (quadratic monomial of psi)
                u00_quad += nf * c * _QUADRATIC_FORMS[rest]
            if mon == (2, 0, 0, 0):                        # f^2 -> u00^2 int 1
                u00_sq += 4 * sp.pi * c
    if max_order < 4:
        return Expansion(sp.nsimplify(const), sp.simplify(lin_u00), sp.factor(quad), sp.expand(cubic))
    return Expansion(sp.nsimplify(const), sp.simplify(lin_u00), sp.factor(quad), sp.expand(cubic),
                     _symmetrise_pairing(quartic), sp.Integer(0), sp.simplify(u00_sq), sp.factor(u00_quad))


@lru_cache(maxsize=None)
def raw_expansion(name: str, order: int = 3) -> Expansion:
    """Integral of a density before u00 is eliminated (u00 enters via ``linear_u00`` only)."""
    if order == 3:
        return _integrate(local_densities(order)[name])
    return _integrate(local_densities(order)[name], order)


@lru_cache(maxsize=None)
def u00_series(order: int = 3) -> Expansion:
    """u00 slaved to V = 4 pi/3: u00 = sum quadratic a^2 + sum G cubic a a a + O(a^4)."""
    v = raw_expansion("volume", order)
    target = sp.Rational(4, 3) * sp.pi
    assert sp.simplify(v.constant - target) == 0
    # v.constant + v.linear_u00 u00 + quad + cubic = target, order by order (u00 = O(a^2))
    if order == 3:
        return Expansion(sp.Integer(0), sp.Integer(0), sp.factor(-v.quadratic / v.linear_u00),
                         sp.expand(-v.cubic / v.linear_u00))
    # 4th order: lin U4 + u00_sq U2^2 + U2 Q'(a) + quartic = 0 with U2 = sum u2(L) a^2, Q' = sum q'(L) a^2
    u2 = sp.factor(-v.quadratic / v.linear_u00)
    diag = v.u00_squared * _diag_product(u2, u2) + _diag_product(u2, v.u00_quadratic)
    return Expansion(sp.Integer(0), sp.Integer(0), u2, sp.expand(-v.cubic / v.linear_u00),
                     sp.expand(-v.quartic / v.linear_u00), sp.expand(-diag / v.linear_u00))


def _diag_product(q1, q2) -> sp.Expr:
    """Symmetrised D(L1, L2) of (sum q1(L) a^2)(sum q2(L) a^2) = sum_{a,c} D(L_a, L_c) a_a^2 a_c^2."""
    return sp.expand((q1.subs(L, L1) * q2.subs(L, L2) + q1.subs(L, L2) * q2.subs(L, L1)) / 2)


@lru_cache(maxsize=None)
def expand_functional(name: str, order: int = 3) -> Expansion:
    """Area or energy (name = 'area' | 'energy') at fixed volume 4 pi / 3, u00 eliminated."""
    if name not in ("area", "energy"):
        raise ValueError(f"name = {name!r}; allowed: 'area', 'energy'")
    raw = raw_expansion(name, order)
    u = u00_series(order)
    if order == 3:
        return Expansion(raw.constant, sp.Integer(0),
                         sp.factor(raw.quadratic + raw.linear_u00 * u.quadratic),
                         sp.factor(raw.cubic + raw.linear_u00 * u.cubic))
    # u00 = U2 + U3 + U4: linear term to 4th order, u00^2 -> U2^2, u00 x quadratic -> U2 x quadratic
    diag = raw.linear_u00 * u.quartic_diag + raw.u00_squared * _diag_product(u.quadratic, u.quadratic) \
        + _diag_product(u.quadratic, raw.u00_quadratic)
    return Expansion(raw.constant, sp.Integer(0),
                     sp.factor(raw.quadratic + raw.linear_u00 * u.quadratic),
                     sp.factor(raw.cubic + raw.linear_u00 * u.cubic),
                     sp.expand(raw.quartic + raw.linear_u00 * u.quartic), sp.expand(diag))


def _poly_evaluator(expr, syms):
    """Exact evaluator (Fractions) of a polynomial with rational coefficients, cached per argument."""
    poly = sp.Poly(expr, *syms)
    terms = [(Fraction(int(sp.Rational(c).p), int(sp.Rational(c).q)), mon) for mon, c in zip(poly.monoms(), poly.coeffs())]
    cache = {}

    def ev(*args):
        v = cache.get(args)
        if v is None:
            v = Fraction(0)
            for c, mon in terms:
                t = c
                for x, e in zip(args, mon):
                    if e:
                        t *= x ** e
                v += t
            if v.denominator == 1:
                v = int(v)       # integer kernels keep the bulk sums in int arithmetic
            cache[args] = v
        return v
    return ev


_QUAD_PAIRINGS = (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2)))


def quartic_coefficients(expansions, modes) -> dict:
    """Exact monomial coefficients of the quartic parts of expansions (same modes for all).

    Returns {(i, j, k, l): [Surd per expansion]} for i <= j <= k <= l with any nonzero entry:
    the coefficient of a_i a_j a_k a_l in each functional. Derivation: with the pairing
    kernel K (symmetric under the 8 permutations that keep G_12L G_34L), the coefficient is
    (8/|stab|) sum over the 3 pairings P of the positions of (i,j,k,l) of
    sum_L G_{P1 L} G_{P2 L} K(L_P, Lam_L), |stab| the number of permutations fixing (i,j,k,l);
    G_abL G_cdL = sqrt(n~_a n~_b n~_c n~_d) n~_L r_abL r_cdL/(64 pi) (basis.reduced_gaunt), so each
    coefficient is sqrt(prod n~)/(64 pi) times a rational. The diagonal part D adds to (i,i,j,j).
    """
    import math
    from math import factorial, prod
    from collections import Counter
    from .basis import Surd, degree_eigenvalue, normalisation_weight, pair_products
    modes = tuple(modes)
    ne = len(expansions)
    # Exact integer arithmetic (Fractions are too slow in bulk): K_e = kint_e / kden,
    # n~_L r_p1L r_p2L = W_L R_p1 R_p2 / wden with integers W_L = wden n~_L / D_L^2, R = D_L r.
    kpolys = [sp.Poly(e.quartic, L1, L2, L3, L4, Lam) if e.quartic != 0 else None for e in expansions]
    kden = 1
    for kp in kpolys:
        if kp is not None:
            for c in kp.coeffs():
                kden = math.lcm(kden, int(sp.Rational(c).q))
    kern = [_poly_evaluator(kp.as_expr() * kden, (L1, L2, L3, L4, Lam)) if kp is not None else None
            for kp in kpolys]
    Lm = [degree_eigenvalue(md.l) for md in modes]
    acc: dict = {}
    if any(k is not None for k in kern):
        products = pair_products(modes)
        scaled = {}
        wden = 1
        for lam, lst in products.items():
            dl = 1
            for _, r in lst:
                dl = math.lcm(dl, r.denominator)
            fw = normalisation_weight(lam) / (dl * dl)
            wden = math.lcm(wden, fw.denominator)
            scaled[lam] = (fw, [(p, int(r * dl)) for p, r in lst])
        # moments: sum over the intermediate harmonics of one degree l_L, per pair of pairs (integers)
        moments: dict = {}
        for lam, (fw, lst) in scaled.items():
            wl = int(fw * wden)
            ll = lam.l
            get = moments.get
            for ia in range(len(lst)):
                p1, r1 = lst[ia]
                w1 = wl * r1
                for ib in range(ia, len(lst)):
                    p2, r2 = lst[ib]
                    key = (p1, p2, ll)
                    moments[key] = get(key, 0) + w1 * r2
        weight_cache = {}
        for (p1, p2, ll), mom in moments.items():
            if not mom:
                continue
            q = tuple(sorted(p1 + p2))
            wkey = (q, p1, p2)
            w = weight_cache.get(wkey)
            if w is None:
                count = 0
                for (a, b), (c, d) in _QUAD_PAIRINGS:
                    x, y = (q[a], q[b]), (q[c], q[d])
                    if (x, y) == (p1, p2) or (y, x) == (p1, p2):
                        count += 1
                stab = prod(factorial(v) for v in Counter(q).values())
                w = weight_cache[wkey] = 8 * 24 * count // stab      # 24 (8 count / stab), an integer
            Ls = (Lm[p1[0]], Lm[p1[1]], Lm[p2[0]], Lm[p2[1]], ll * (ll + 1))
            row = acc.get(q)
            if row is None:
                row = acc[q] = [0] * ne
            wm = w * mom
            for e in range(ne):
                if kern[e] is not None:
                    row[e] += wm * kern[e](*Ls)
        scale = Fraction(1, 24 * kden * wden)
        for q, row in acc.items():
            acc[q] = [scale * c for c in row]
    _add_quartic_diagonal(expansions, modes, Lm, acc)
    return _quartic_surds(acc, modes)


def _add_quartic_diagonal(expansions, modes, Lm, acc) -> None:
    """The diagonal part of the quartic coefficients, added to ``acc``: sum_{a,c} D(L_a, L_c) a_a^2 a_c^2,
    prefactor sqrt(n~_a^2 n~_c^2)/(64 pi)."""
    from .basis import normalisation_weight
    ne = len(expansions)
    for e, exp in enumerate(expansions):
        if exp.quartic_diag == 0:
            continue
        dpi = sp.expand(exp.quartic_diag * sp.pi)
        dev = _poly_evaluator(dpi, (L1, L2))
        n = len(modes)
        for a in range(n):
            for c in range(a, n):
                val = dev(Lm[a], Lm[c]) * (1 if a == c else 2)
                q = (a, a, c, c)
                row = acc.setdefault(q, [Fraction(0)] * ne)
                row[e] = row[e] + val * 64 / (normalisation_weight(modes[a]) * normalisation_weight(modes[c]))


def _quartic_surds(acc, modes) -> dict:
    """The accumulated rational parts as Surds: sqrt(prod n~)/(64 pi) times the rational, per nonzero row."""
    from math import prod
    from .basis import Surd, normalisation_weight
    out = {}
    for q in sorted(acc):
        row = acc[q]
        if not any(row):
            continue
        nq = prod(normalisation_weight(modes[x]) for x in q)
        out[q] = [Surd(0, Fraction(0), Fraction(-1)) if not c else
                  Surd(1 if c > 0 else -1, nq * c * c / 4096, Fraction(-1)) for c in row]
    return out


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
    if exp.quartic != 0 or exp.quartic_diag != 0:
        for (i, j, k, l), (c,) in quartic_coefficients((exp,), tuple(modes)).items():
            val += c.to_float() * amps[i] * amps[j] * amps[k] * amps[l]
    return val
