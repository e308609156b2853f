"""The second-order noisy step's faster pieces equal the computation they replace.

Oracles: numpy.linalg.cholesky for the Cholesky factor (to 1e-12; a matrix with a negative eigenvalue must be
reported), the full force table (model.mobility.mobility_and_derivative) for M1 from the rows i <= k and for
T w = M1(w) g, the per-axis rank-2 updates of the spin's N_s and its dense T written out here with numpy,
model_drift for the drift taken from the step's own gradients and M1, and one step written out here from the
unfused pieces (model_drift, the full-table M1 and dense T, numpy's products and Cholesky) for the compiled
step. The sums are taken in another
order, so the pieces agree to round-off: each entry is a sum of at most a few hundred terms of size at most
the largest entry, hence 1e-12 of the largest entry.
"""

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model import (add_spin_mobility, add_spin_mobility_into, cholesky_upper_in_place,
                                   compact_hydro, drift_with_mobility, mobility_and_derivative, mobility_divergence,
                                   model_area_hessian_times, model_drift, model_gradients, problem_from_kernel,
                                   relative_mobility, sphere_state, spin_derivative_times, symmetric_force_rows,
                                   symmetric_mobility)
from harmonicvesicle.model.mobility import spin_vectors
from harmonicvesicle.model.spectral import EMPTY_HYDRO
from harmonicvesicle.solvers import max_stable_step
from harmonicvesicle.solvers.core import _project_robust
from harmonicvesicle.solvers.exponential import _ou_factors, _phi2
from harmonicvesicle.solvers.second_order_noise import _WORK_ROWS, _so_step

KT = 0.04


def _problem(q, delta=0.64, lam=1.0):
    k = kernel_for(TruncationKey(q, hydrodynamics="second"), notify=None)
    return problem_from_kernel(k, viscosity_contrast=lam, thermal=KT, excess_area=delta)


def _states(P, count, seed=0):
    rng = np.random.default_rng(seed)
    return [sphere_state(P, rng) for _ in range(count)]


@pytest.mark.parametrize("n", [1, 2, 5, 21, 45, 77, 80])
def test_upper_cholesky_equals_numpy_and_reports_a_matrix_not_positive_definite(n):
    """Random symmetric positive definite matrices: U^T equals numpy.linalg.cholesky to 1e-12 (entries O(1)),
    the strictly lower triangle is left as it was; a negative eigenvalue (the matrix shifted by its smallest
    eigenvalue + 0.01) gives False."""
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, n)) / np.sqrt(n)
    k = np.eye(n) + 0.5 * x @ x.T + 0.2 * (x + x.T)
    k -= min(0.0, np.linalg.eigvalsh(k)[0] - 0.05) * np.eye(n)
    a = k.copy()
    a[np.tril_indices(n, -1)] = 7.0
    assert cholesky_upper_in_place(a, np.empty(n))
    assert np.abs(np.triu(a).T - np.linalg.cholesky(k)).max() < 1e-12
    assert np.all(a[np.tril_indices(n, -1)] == 7.0)
    bad = k - (np.linalg.eigvalsh(k)[0] + 0.01) * np.eye(n)
    assert not cholesky_upper_in_place(bad.copy(), np.empty(n))


def test_upper_cholesky_of_the_relative_mobility_equals_numpy():
    """K(u) of q_max 8 states at Delta 0.64 (where the step meets it): to 1e-12 of numpy's factor."""
    P = _problem(8)
    n = P.n_modes
    for u in _states(P, 3):
        k = np.empty((n, n))
        relative_mobility(u, P.gamma, P.hydro, k)
        a = k.copy()
        assert cholesky_upper_in_place(a, np.empty(n))
        assert np.abs(np.triu(a).T - np.linalg.cholesky(k)).max() < 1e-12


@pytest.mark.parametrize("q", [3, 4, 6])
def test_m1_from_the_rows_i_le_k_equals_the_full_table_and_gives_t_w(q):
    """symmetric_mobility (the rows i <= k, mirrored) against mobility_and_derivative (every force row): M1 to
    1e-14 of its largest entry and exactly symmetric; at u = w it gives M1(w), and M1(w) g equals the dense
    T w to 1e-13 of the largest term. Half the rows (and the diagonal ones)."""
    P = _problem(q)
    n = P.n_modes
    hi, hc = symmetric_force_rows(P.hydro)
    assert hi.dtype == np.uint16 and 2 * hi.shape[0] > P.hydro[0].shape[0] > hi.shape[0]
    rng = np.random.default_rng(q)
    for u in _states(P, 3, seed=q):
        g, w = rng.normal(size=n), rng.normal(size=n)
        m_ref, t_ref, m, mw = (np.empty((n, n)) for _ in range(4))
        mobility_and_derivative(u, g, P.hydro, m_ref, t_ref)
        symmetric_mobility(u, hi, hc, m)
        assert np.all(m == m.T)
        assert np.abs(m - m_ref).max() <= 1e-14 * np.abs(m_ref).max()
        symmetric_mobility(w, hi, hc, mw)
        assert np.abs(mw @ g - t_ref @ w).max() <= 1e-13 * (np.abs(t_ref) @ np.abs(w)).max()


def test_symmetric_force_rows_refuses_a_table_not_symmetric_in_i_k():
    """A force table whose (i, j, k) and (k, j, i) coefficients differ (M1 not symmetric): ValueError."""
    P = _problem(3)
    fc = P.hydro[1].copy()
    t = int(np.argmax(P.hydro[0][:, 0] != P.hydro[0][:, 2]))
    fc[t] += 0.1
    with pytest.raises(ValueError, match="not symmetric"):
        symmetric_force_rows((P.hydro[0], fc) + tuple(P.hydro[2:]))


def test_spin_mobility_with_its_axes_fused_equals_the_per_axis_updates():
    """add_spin_mobility (three axes in one pass over (i, k)) against N_s = -sum_a (x_a y_a^T + y_a x_a^T)/2 and
    T_N = sum_a (x_a (D^a S g)^T + y_a (D^a g)^T)/2 - the generator rows' part, written out per axis, at
    q_max 4: to 1e-14 of the largest entry; N_s added exactly symmetric. The step's pieces: add_spin_mobility_into
    gives the same N_s and div N_s, and spin_derivative_times the vector T_N v to 1e-14 of the largest term."""
    P = _problem(4)
    n = P.n_modes
    gi, gc, sf = P.hydro[4], P.hydro[5], P.hydro[6]
    for u in _states(P, 3, seed=5):
        g = np.random.default_rng(1).normal(size=n)
        m, t, dm = np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
        add_spin_mobility(u, g, P.hydro, m, t, dm)
        x, y = spin_vectors(u, P.hydro)
        m_ref, t_ref = np.zeros((n, n)), np.zeros((n, n))
        for a in range(3):
            d, ds = np.zeros((n, n)), np.zeros((n, n))
            rows = gi[:, 0] == a
            np.add.at(d, (gi[rows, 1], gi[rows, 2]), gc[rows])
            np.add.at(ds, (gi[rows, 1], gi[rows, 2]), sf[rows])
            m_ref -= 0.5 * (np.outer(x[a], y[a]) + np.outer(y[a], x[a]))
            t_ref += 0.5 * (np.outer(x[a], ds @ g) + np.outer(y[a], d @ g))
            t_ref -= 0.5 * ((y[a] @ g) * d + (x[a] @ g) * ds)
        assert np.all(m == m.T)
        assert np.abs(m - m_ref).max() <= 1e-14 * np.abs(m_ref).max()
        assert np.abs(t - t_ref).max() <= 1e-14 * np.abs(t_ref).max()
        m2, dm2, sw = np.zeros((n, n)), np.zeros(n), np.empty((4, 3, n))
        add_spin_mobility_into(u, g, P.hydro, m2, dm2, sw)
        assert np.all(m2 == m) and np.all(dm2 == dm)
        v = np.random.default_rng(2).normal(size=n)
        tv = np.zeros(n)
        spin_derivative_times(g, v, P.hydro, sw, tv)
        assert np.abs(tv - t_ref @ v).max() <= 1e-14 * (np.abs(t_ref) @ np.abs(v)).max()


@pytest.mark.parametrize("spin", [True, False])
def test_drift_from_the_steps_gradients_and_m1_equals_model_drift(spin):
    """drift_with_mobility (the step's gradients and its M1 from the rows i <= k) against model_drift (its own
    gradients and M1) at q_max 4, random shear flows and viscosity contrasts, with the spin tables and with
    them zeroed: to 1e-12 of the largest component, the tension to 1e-12 relative."""
    rng = np.random.default_rng(11)
    for lam in (0.3, 1.0, 8.0):
        P = _problem(4, lam=lam)
        hy = P.hydro if spin else tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
        n = P.n_modes
        hi, hc = symmetric_force_rows(hy)
        for u in _states(P, 2, seed=int(10 * lam)):
            s, w = rng.uniform(-3, 3, 2)
            ref = np.empty(n)
            sig_ref = model_drift(u, s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, hy,
                                  ref)
            ge, ga, out, mf, ma = (np.empty(n) for _ in range(5))
            m1 = np.empty((n, n))
            model_gradients(u, *P.tables, P.geometry, ge, ga)
            symmetric_mobility(u, hi, hc, m1)
            sig = drift_with_mobility(u, s, w, P.strain_coefficient, P.gamma, *P.flow_tables, hy, ge, ga, m1, out, mf,
                                      ma)
            assert np.abs(out - ref).max() <= 1e-12 * np.abs(ref).max()
            assert abs(sig - sig_ref) <= 1e-12 * abs(sig_ref)


def _unfused_step(P, u, h, s, w, xi, heun):
    """One step of the second-order noisy scheme from the unfused pieces: model_drift (its own gradients and
    M1), the full table's M1 and T, the spin's N_s, numpy's products and Cholesky factor."""
    n = P.n_modes
    quad = P.quad
    u = u.copy()
    f = np.empty(n)
    sig = model_drift(u, s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro, f)
    ge, ga = np.empty(n), np.empty(n)
    model_gradients(u, *P.tables, P.geometry, ge, ga)
    m1, tmat = np.empty((n, n)), np.empty((n, n))
    mobility_and_derivative(u, ga, P.hydro, m1, tmat)
    dm = mobility_divergence(P)
    add_spin_mobility(u, ga, P.hydro, m1, tmat, dm)
    mob = np.diag(P.gamma) + m1
    wv = mob @ ga
    gam = ga @ wv
    fdet = f.copy()
    hw = np.empty(n)
    model_area_hessian_times(u, wv, *P.tables, P.geometry, hw)
    tr = np.sum((P.gamma + np.diag(m1)) * 2.0 * quad[:, 1])
    sig_ito = P.thermal * (tr - wv @ hw / gam) / gam
    tw = tmat @ wv
    c = -(mob @ hw + tw + wv * (ga @ dm)) / gam + wv * (ga @ tw) / gam ** 2 + dm
    f += P.thermal * c - sig_ito * (wv - P.gamma * 2.0 * quad[:, 1] * u)
    sig_ref = sig + sig_ito
    r = 1.0 / np.sqrt(P.gamma)
    y = np.linalg.cholesky(np.eye(n) + r[:, None] * m1 * r[None, :]) @ xi
    amp = np.sqrt(2.0 * P.thermal * P.gamma)
    u0, lk, phi2 = u.copy(), np.empty(n), np.empty(n)
    for i in range(n):
        lk[i] = -P.gamma[i] * 2.0 * (quad[i, 0] + sig_ref * quad[i, 1])
        l_det = -P.gamma[i] * 2.0 * (quad[i, 0] + sig * quad[i, 1])
        x, em1, e, phi1, var = _ou_factors(lk[i], h)
        phi2[i] = _phi2(x, em1)
        u[i] = e * u[i] + phi1 * h * (f[i] - l_det * u[i]) + amp[i] * np.sqrt(var) * y[i]
    if heun:
        d2 = np.empty(n)
        model_drift(u, s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro, d2)
        u += h * phi2 * (d2 - fdet - lk * (u - u0))
    assert _project_robust(u, wv, *P.tables, P.geometry, P.area_constant, P.area0, ge, ga, hw)
    return u, sig_ref


@pytest.mark.parametrize("heun", [False, True])
@pytest.mark.parametrize("q", [3, 6])
def test_the_fused_step_equals_the_unfused_computation(q, heun):
    """_so_step (one M1 pass and one gradient per step, the drift from them, T w = M1(w) g, the upper Cholesky factor)
    against the step written out from the unfused pieces, exp_euler and exp_heun, at rest and in shear: the
    new state to 1e-12 of its largest component, the step's tension to 1e-12 relative. With the run's
    uint16 tables (compact_hydro) the step is the same to the bit."""
    P = _problem(q)
    n = P.n_modes
    h = max_stable_step(P) / 2
    hi, hc = symmetric_force_rows(P.hydro)
    divm = mobility_divergence(P)
    amp = np.sqrt(2.0 * P.thermal * P.gamma)
    rng = np.random.default_rng(q)
    work, sw = np.empty((_WORK_ROWS, n)), np.empty((4, 3, n))
    m1, mw, kmat = (np.empty((n, n)) for _ in range(3))
    for u0, (s, w) in zip(_states(P, 3, seed=q), [(0.0, 0.0), (2.0, 2.0), (1.0, -0.5)]):
        xi = rng.standard_normal(n)
        ref, sig_ref = _unfused_step(P, u0, h, s, w, xi, heun)
        got = []
        for hy in (P.hydro, compact_hydro(P.hydro)):
            u = u0.copy()
            sig, positive, _ = _so_step(u, h, s, w, P.strain_coefficient, P.gamma, 1.0 / np.sqrt(P.gamma), amp,
                                        P.thermal, True, heun, *P.tables, P.geometry, *P.flow_tables, hy, hi, hc, divm,
                                        P.area_constant, P.area0, xi, work, sw, m1, mw, kmat)
            assert positive
            assert np.abs(u - ref).max() <= 1e-12 * np.abs(ref).max()
            assert abs(sig - sig_ref) <= 1e-12 * abs(sig_ref)
            got.append((u, sig))
        assert np.all(got[0][0] == got[1][0]) and got[0][1] == got[1][1]
