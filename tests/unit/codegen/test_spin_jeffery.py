"""The O(f) spin in the second-order drift: its derivation and the rigid limit (Jeffery) from the kernel's drift.

The spin (codegen/hydro2.py ``membrane_spin``) is the membrane's O(f) rigid rotation,
Omega_a = sum_jk S(l; lambda) D^a_jk u_j x_k with D^a_jk = int Y_j (e_a x x) . grad Y_k, and it turns the
whole shape, du/dt = -sum_a Omega_a L_a u. The oracle of the rigid limit is Jeffery's law for a spheroid of
axis p in the flow u = G x (G_xy = s + omega, G_yx = s - omega: the project's convention)::

    dp/dt = W p + B (E p - (p . E p) p),   W = (G - G^T)/2,  E = (G + G^T)/2,  B = (r^2 - 1)/(r^2 + 1).

The near-spheroid r = 1 + (2d/3) P2(p . e_r) has aspect ratio r = (1 + 2d/3)/(1 - d/3) = 1 + d + O(d^2), so
with r^2 - 1 = 2d + O(d^2) and r^2 + 1 = 2 + O(d), B = d + O(d^2) (to second order B = d - d^2/2 + ... for
r = 1 + d exactly). The spin is linear in the amplitude, so the model's B is d exactly: the oracle here is
first-order Jeffery, B = d. In the plane (p = (cos psi, sin psi, 0)) this is dpsi/dt = -omega + s B cos 2psi.
"""

import math

import numpy as np
import pytest
import sympy as sp

from codegen.basis import Mode, real_harmonic_numeric
from codegen.hydro import mobility
from codegen.hydro2 import interior_spin, lam, leading_fields, membrane_spin, rotation_generator, _profiles
from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import EMPTY_HYDRO, model_drift, problem_from_kernel
from harmonicvesicle.model import spectral

R_ = sp.Symbol("r", positive=True)


def test_the_spin_tends_to_the_rigid_body_and_differs_from_the_interior_by_order_one_over_lambda():
    """lambda -> infinity: the strain spin is 15/(16 pi) (what gives Jeffery's B = d, see the kernel tests) and the
    force spin -1/(8 pi) for every degree (the rotlet of a rigid unit sphere: Omega = T/(8 pi) for the torque T of
    the normal force -Y_k on the shape). At finite lambda the membrane's and the inner fluid's rotation differ by
    (3/(8 pi)) v_i'(1) = O(1/lambda); the closed forms are regressions of the derivation."""
    assert sp.limit(membrane_spin(2, "strain"), lam, sp.oo) == sp.Rational(15, 16) / sp.pi
    assert sp.simplify(membrane_spin(2, "strain") - 345 * lam / (16 * sp.pi * (23 * lam + 32))) == 0
    assert sp.simplify(membrane_spin(2, "force") + (23 * lam + 8) / (8 * sp.pi * (23 * lam + 32))) == 0
    for l in range(2, 7):
        assert sp.limit(membrane_spin(l, "force"), lam, sp.oo) == -1 / (8 * sp.pi)
        vi = sp.diff(leading_fields(l, "force")["v_i"], R_).subs(R_, 1)
        assert sp.simplify(membrane_spin(l, "force") - interior_spin(l, "force")
                           - sp.Rational(3, 8) / sp.pi * vi) == 0
        assert sp.limit(lam * (membrane_spin(l, "force") - interior_spin(l, "force")), lam, sp.oo).is_finite
    # the force spin's degree dependence (what acts on a torque-free force) vanishes like 1/lambda
    d2 = sp.simplify(membrane_spin(2, "force") + 1 / (8 * sp.pi))
    assert sp.simplify(d2 - 3 / (sp.pi * (23 * lam + 32))) == 0
    # and the membrane moves with the fluid on either side: (3/(8 pi)) (v_e' + b_t/3) from outside is the same
    pr = _profiles(leading_fields(3, "force"))
    assert sp.simplify(pr["jump_dv"] + pr["dv_i"] - sp.diff(leading_fields(3, "force")["v_e"], R_).subs(R_, 1)) == 0
    assert mobility(2).has(lam)


def test_rotation_generators_equal_quadrature_of_rotated_harmonics():
    """D^a_jk = int Y_j d/dt Y(rot_a(t) x)|_0 by Gauss-Legendre x trapezoid quadrature (exact for these band-limited
    integrands) and central differences in t (error ~h^2 = 1e-10); antisymmetric; [D^x, D^y] = -D^z (the
    commutator of the rotation fields e_x x x and e_y x x)."""
    x, w = np.polynomial.legendre.leggauss(12)
    TH, PH = np.meshgrid(np.arccos(x), np.linspace(0, 2 * np.pi, 25)[:-1], indexing="ij")
    W = np.outer(w, np.full(24, 2 * np.pi / 24))
    er = np.stack([np.sin(TH) * np.cos(PH), np.sin(TH) * np.sin(PH), np.cos(TH)])

    def rotated(mode, a, h):
        i, j = [(1, 2), (2, 0), (0, 1)][a]
        X = er.copy()
        X[i], X[j] = math.cos(h) * er[i] - math.sin(h) * er[j], math.sin(h) * er[i] + math.cos(h) * er[j]
        return real_harmonic_numeric(mode, np.arccos(np.clip(X[2], -1, 1)), np.arctan2(X[1], X[0]))

    for l in (2, 3, 4):
        D = rotation_generator(l)
        M = np.zeros((3, 2 * l + 1, 2 * l + 1))
        for (a, mj, mk), (sign, q) in D.items():
            M[a, mj + l, mk + l] = sign * math.sqrt(q)
        h = 1e-5
        for a in range(3):
            for mk in range(-l, l + 1):
                dY = (rotated(Mode(l, mk), a, h) - rotated(Mode(l, mk), a, -h)) / (2 * h)
                for mj in range(-l, l + 1):
                    num = np.sum(W * real_harmonic_numeric(Mode(l, mj), TH, PH) * dY)
                    assert abs(num - M[a, mj + l, mk + l]) < 1e-8
            assert np.array_equal(M[a], -M[a].T)
        assert np.allclose(M[0] @ M[1] - M[1] @ M[0], -M[2], atol=1e-13)


def _spheroid(modes, p, d):
    """l = 2 coefficients of (2d/3) P2(p . e_r) = (2d/3)(4 pi/5) sum_m Y_2m(p) Y_2m (addition theorem)."""
    p = np.asarray(p, dtype=float) / np.linalg.norm(p)
    th, ph = math.acos(max(-1.0, min(1.0, p[2]))), math.atan2(p[1], p[0])
    return np.array([(2 * d / 3) * (4 * math.pi / 5) * real_harmonic_numeric(m, th, ph) if m.l == 2 else 0.0
                     for m in modes])


def _jeffery_pdot(p, s, w, B):
    G = np.array([[0.0, s + w, 0.0], [s - w, 0.0, 0.0], [0.0, 0.0, 0.0]])
    E, Wm = (G + G.T) / 2, (G - G.T) / 2
    return Wm @ p + B * (E @ p - (p @ E @ p) * p)


def _drift(P, u, s, w, hy=None):
    out = np.empty(u.shape[0])
    model_drift(u, s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables,
                P.hydro if hy is None else hy, out)
    return out


def test_kernel_drift_turns_an_in_plane_spheroid_at_jefferys_rate():
    """s = omega = 1, d = 0.02, lambda = 1e10: dpsi/dt (the drift projected on d u/d psi) is -omega + s d cos 2psi:
    -0.98 at psi = 0, -1 at pi/4, -1.02 at pi/2 (exact Jeffery for r = 1 + d: -0.980198 at psi = 0; the
    model's B is first order). Without the spin tables the same drift gives -1 at every psi (the defect).
    Tolerance: the remaining O(1/lambda) rates, c(lambda) |e| s / |d u/d psi| (the strain forcing projected
    on the turn, about 4e-8 here), times 10, plus 1e-12 of roundoff."""
    k = kernel_for(TruncationKey(2, hydrodynamics="second"))
    P = problem_from_kernel(k, viscosity_contrast=1e10, thermal=0.0, excess_area=0.1)
    modes = [Mode(int(l), int(m)) for l, m in P.modes]
    d = 0.02
    no_spin = tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
    for psi, expect in ((0.0, -0.98), (math.pi / 4, -1.0), (math.pi / 2, -1.02)):
        u = _spheroid(modes, (math.cos(psi), math.sin(psi), 0.0), d)
        h = 1e-6
        t = (_spheroid(modes, (math.cos(psi + h), math.sin(psi + h), 0.0), d)
             - _spheroid(modes, (math.cos(psi - h), math.sin(psi - h), 0.0), d)) / (2 * h)
        tol = 10 * abs(P.strain_coefficient) * np.linalg.norm(P.strain_value) / np.linalg.norm(t) + 1e-12
        rate = t @ _drift(P, u, 1.0, 1.0) / (t @ t)
        assert abs(rate - expect) < tol, (psi, rate, tol)
        assert abs(t @ _drift(P, u, 1.0, 1.0, no_spin) / (t @ t) + 1.0) < tol


@pytest.mark.parametrize("axis", [(1.0, 0.3, 0.8), (0.2, -1.0, 0.5), (0.6, 0.6, -0.5)])
def test_kernel_drift_turns_an_out_of_plane_spheroid_by_jeffery(axis):
    """An axis out of the flow plane (the x and y components of the spin act): the drift of the spheroid
    equals the rate of the spheroid turned by Jeffery's dp/dt with B = d (d = 0.03; s = 0.7, omega = 1.3;
    lambda = 1e10), component by component. Tolerance as in the in-plane test: 10 c(lambda) |e| s (the
    O(1/lambda) deformation rates, 1e-10 absolute here) plus the central difference of the oracle, h^2 |u| with
    h = 1e-5, relative to the rate."""
    k = kernel_for(TruncationKey(2, hydrodynamics="second"))
    P = problem_from_kernel(k, viscosity_contrast=1e10, thermal=0.0, excess_area=0.1)
    modes = [Mode(int(l), int(m)) for l, m in P.modes]
    d, s, w = 0.03, 0.7, 1.3
    p = np.array(axis) / np.linalg.norm(axis)
    u = _spheroid(modes, p, d)
    pdot = _jeffery_pdot(p, s, w, d)
    h = 1e-5
    pred = (_spheroid(modes, p + h * pdot, d) - _spheroid(modes, p - h * pdot, d)) / (2 * h)
    got = _drift(P, u, s, w)
    tol = 10 * abs(P.strain_coefficient) * np.linalg.norm(P.strain_value) * s + 1e-9 * np.linalg.norm(pred)
    assert np.max(np.abs(got - pred)) < tol, (got, pred)
    # the B part is there: without it the prediction is off by about B |E p| d ~ d^2 s
    p0 = _jeffery_pdot(p, s, w, 0.0)
    pred0 = (_spheroid(modes, p + h * p0, d) - _spheroid(modes, p - h * p0, d)) / (2 * h)
    assert np.max(np.abs(got - pred0)) > 100 * tol


def test_spin_is_tangent_to_the_area_and_leaves_the_tension_alone():
    """The spin turns the shape rigidly, so on the expanded (rotation-invariant) area its rate has no component
    along grad A: the tension with and without the spin tables agree to roundoff (1e-12 relative) at a random
    q_max 4 shape, and the drift keeps dA/dt = 0 (grad A . drift = 0 to 1e-12 of |grad A| |drift|)."""
    k = kernel_for(TruncationKey(4, hydrodynamics="second"))
    P = problem_from_kernel(k, viscosity_contrast=3.0, thermal=0.0, excess_area=0.5)
    rng = np.random.default_rng(4)
    u = 0.1 * rng.normal(size=P.n_modes) / P.modes[:, 0]
    out = np.empty(P.n_modes)
    no_spin = tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
    sig = model_drift(u, 2.0, 1.5, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables,
                      P.hydro, out)
    sig0 = model_drift(u, 2.0, 1.5, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables,
                       no_spin, np.empty(P.n_modes))
    ge, ga = np.empty(P.n_modes), np.empty(P.n_modes)
    spectral.model_gradients(u, *P.tables, P.geometry, ge, ga)
    assert abs(sig - sig0) <= 1e-12 * abs(sig0)
    assert abs(ga @ out) <= 1e-12 * np.linalg.norm(ga) * np.linalg.norm(out)
