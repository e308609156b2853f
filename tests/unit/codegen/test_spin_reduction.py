"""The spin's column of the DBPVM reduction (codegen/reduction.py ``spin_column``).

Oracle: the rigid rotation of an l = 2 shape by Omega_z turns psi at dpsi/dt = Omega_z and leaves Theta, so
tau psi' gains tau Omega_z. With the membrane spin S_s = 345 lambda/(16 pi (23 lambda + 32)) (derived in
hydro2.membrane_spin) and the strain's (2,-2) component e = 4 sqrt(pi/15): Omega_z = s S_s D e a_22 with
D = int Y_22 d/dphi Y_2,-2 = 2 and a_22 = rho cos Theta cos 2psi / sqrt2, so J = 8 sqrt(pi/15) S_s / sqrt2
= sqrt(15/(8 pi)) 23 lambda/(23 lambda + 32), whose lambda -> infinity limit is the issue's sqrt(15/(8 pi)).
"""

import math

import numpy as np
import sympy as sp

from codegen.hydro import viscosity_contrast as lam
from codegen.keys import TruncationKey
from codegen.reduction import Lam, S, Theta, eps, psi, spin_column
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import EMPTY_HYDRO, model_drift, onto_area, problem_from_kernel


def test_the_spin_column_is_jefferys_term_with_the_derived_finite_lambda_factor():
    """J(lambda) = sqrt(15/(8 pi)) 23 lambda/(23 lambda + 32) exactly, J(oo) = sqrt(15/(8 pi)), and at fixed lambda
    the term is 23 lambda eps^2 S cos Theta cos 2psi/(64 pi) (O(eps^2): beyond reduced_equations' O(eps))."""
    col = spin_column()
    assert sp.simplify(col["J"] - sp.sqrt(15 / (8 * sp.pi)) * 23 * lam / (23 * lam + 32)) == 0
    assert sp.limit(col["J"], lam, sp.oo) == sp.sqrt(15 / (8 * sp.pi))
    assert sp.simplify(col["psi_fixed_lambda"] - 23 * lam * eps ** 2 * S * sp.cos(Theta) * sp.cos(2 * psi)
                       / (64 * sp.pi)) == 0


def test_the_spin_column_equals_the_kernels_spin_on_the_constraint():
    """The q_max 2 kernel's drift with minus without the spin tables, projected on psi (t_psi . du/(rho |t_psi|^2))
    and times tau = S Lambda/(2 omega), equals the column at Delta = 1e-4 (eps = 0.01), lambda = 5, S = 3,
    Lambda = 1.2, at four (Theta, psi). Tolerance: the column keeps the leading order in eps; rho = eps (1 + O(eps))
    on the cubic area, so 5 eps relative."""
    D, lv, Sv, Lv = 1e-4, 5.0, 3.0, 1.2
    k = kernel_for(TruncationKey(2, odd=False, symmetric_only=True, hydrodynamics="second"))
    P = problem_from_kernel(k, viscosity_contrast=lv, thermal=0.0, excess_area=D)
    e = math.sqrt(D)
    s = 3 * math.sqrt(3) * e ** 2 * Sv / (14 * math.pi)
    w = 8 * math.sqrt(30 * math.pi) * s * Lv / ((23 * lv + 32) * e)
    tau = Sv * Lv / (2 * w)
    no_spin = tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
    term = sp.lambdify((Theta, psi), spin_column(lv)["psi_fixed_lambda"].subs({S: Sv, Lam: Lv, eps: e}))
    for th, ps in ((0.3, -0.2), (0.7, 0.1), (-0.4, 0.5), (1.0, -0.6)):
        unit = np.array([math.cos(th) * math.sin(2 * ps), -math.sin(th), math.cos(th) * math.cos(2 * ps)]) / 2 ** 0.5
        u = onto_area(P, e * unit)
        rho = 2 ** 0.5 * np.linalg.norm(u)      # a = rho unit with |unit| = 1/sqrt2 (the reduction's mapping)
        t_psi = np.array([2 * math.cos(th) * math.cos(2 * ps), 0.0, -2 * math.cos(th) * math.sin(2 * ps)]) / 2 ** 0.5
        a, b = np.empty(3), np.empty(3)
        for hy, out in ((P.hydro, a), (no_spin, b)):
            model_drift(u, s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, hy, out)
        got = tau * t_psi @ (a - b) / (rho * t_psi @ t_psi)
        assert abs(got - term(th, ps)) < 5 * e * abs(term(th, ps)), (th, ps, got, term(th, ps))
