"""Stochastic and deterministic integration of the spectral model (issue: integrators).

Convergence orders, the sampled equilibrium against the exact fixed-area Gibbs law,
reproducibility of ensembles, the validity monitor and hard cases."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from codegen.emit import emit
from codegen.keys import TruncationKey
from codegen.runtime_loader import load_kernel
from harmonicvesicle.integrators import (LEFT_SMALL_DEFORMATION, OK, STEPPERS, FlowProtocol, integrate_deterministic,
                                         max_stable_step, real_harmonics, simulate_ensemble)
from harmonicvesicle.spectral import functional, problem_from_kernel, sphere_state


@pytest.fixture(scope="module")
def kernels(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("kernels"))
    cache = {}

    def get(q):
        if q not in cache:
            cache[q] = load_kernel(emit(TruncationKey(q), out))
        return cache[q]
    return get


def _problem(kernels, q, thermal=1 / 25, excess_area=0.64, lam=1.0):
    return problem_from_kernel(kernels(q), viscosity_contrast=lam, thermal=thermal, excess_area=excess_area)


def _slope(h, err):
    return np.polyfit(np.log(h), np.log(err), 1)[0]


def test_registry_declares_orders():
    st = STEPPERS["exp_euler"]
    assert st.stochastic and st.strong_order == 0.5 and st.weak_order == 1.0 and st.strong_order_additive == 1.0
    assert not STEPPERS["lawson_dp5"].stochastic and STEPPERS["lawson_dp5"].adaptive


# ------------------------------------------------------------------ linear test with an exact solution
def _step_map(P, h, s, w):
    """The one-step affine map u -> M u + c + S xi of exp_euler on the unconstrained linear problem,
    read off the code by stepping unit vectors (noise off) and unit noise vectors (from u = 0)."""
    n = P.n_modes
    flow = FlowProtocol.constant(s, w)
    Pn = P.with_thermal(0.0)
    c = simulate_ensemble(Pn, np.zeros((1, n)), t_end=h, step=h, flow=flow, constrained=False).u[0, -1]
    M = np.empty((n, n))
    U0 = np.eye(n) * 1e-3
    outs = simulate_ensemble(Pn, U0, t_end=h, step=h, flow=flow, constrained=False).u[:, -1]
    M = ((outs - c) / 1e-3).T
    noise = np.eye(n)[:, None, :]
    outn = simulate_ensemble(P, np.zeros((n, n)), t_end=h, step=h, flow=FlowProtocol.constant(0.0, 0.0),
                             constrained=False, noise=noise).u[:, -1]
    c0 = simulate_ensemble(Pn, np.zeros((1, n)), t_end=h, step=h, flow=FlowProtocol.constant(0.0, 0.0),
                           constrained=False).u[0, -1]
    S = (outn - c0).T
    return M, c, S


def _exact_linear(P, s, w, T, u0):
    """Exact mean and covariance at T of du = (A u + b) dt + B dW (Van Loan's method)."""
    n = P.n_modes
    A = np.zeros((n, n))
    for (i, j), cf in zip(P.rot_index, P.rot_coef):
        A[i, j] += w * cf
    A -= np.diag(P.gamma * 2 * P.quad[:, 0])
    b = np.zeros(n)
    b[P.strain_index] = s * P.strain_coefficient * P.strain_value
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = b
    mean = (expm(aug * T) @ np.append(u0, 1.0))[:n]
    D = np.diag(2 * P.thermal * P.gamma)
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -A
    vl[:n, n:] = D
    vl[n:, n:] = A.T
    E = expm(vl * T)
    cov = E[n:, n:].T @ E[:n, n:]
    return mean, cov


def test_linear_problem_weak_order_against_exact_solution(kernels):
    """Unconstrained linear test (quadratic energy, rotation and strain, additive noise): the scheme is
    affine, so its mean and covariance at T follow exactly from its one-step map (read off the code);
    against the exact mean and covariance (Van Loan) the error falls like h^1: the declared weak order."""
    P = _problem(kernels, 3, thermal=0.2).with_energy(cubic_energy=False, cubic_area=False)
    s, w, T = 2.0, 5.0, 1.0
    u0 = sphere_state(P)
    mean_ex, cov_ex = _exact_linear(P, s, w, T, u0)
    hs = np.array([0.01, 0.005, 0.0025, 0.00125])   # asymptotic range: omega h <= 0.05
    e_mean, e_cov = [], []
    for h in hs:
        M, c, S = _step_map(P, h, s, w)
        m, C = u0.copy(), np.zeros((P.n_modes, P.n_modes))
        for _ in range(int(round(T / h))):
            m = M @ m + c
            C = M @ C @ M.T + S @ S.T
        e_mean.append(np.max(np.abs(m - mean_ex)))
        e_cov.append(np.max(np.abs(C - cov_ex)))
    assert abs(_slope(hs, e_mean) - STEPPERS["exp_euler"].weak_order) < 0.15
    assert abs(_slope(hs, e_cov) - STEPPERS["exp_euler"].weak_order) < 0.15


def _common_noise(n_real, n_fine, n, seed):
    return np.random.default_rng(seed).standard_normal((n_real, n_fine, n))


def _coarsen(noise, m):
    """Standard normals of the coarse step from m fine ones: the same Brownian increments."""
    r, nf, n = noise.shape
    return noise.reshape(r, nf // m, m, n).sum(axis=2) / math.sqrt(m)


def test_linear_problem_strong_order(kernels):
    """Same linear problem, common Brownian paths: E|u_h(T) - u_ref(T)| falls like h^1 (additive noise),
    the reference being the scheme at h/8 of the finest step."""
    P = _problem(kernels, 3, thermal=0.2).with_energy(cubic_energy=False, cubic_area=False)
    flow = FlowProtocol.constant(2.0, 5.0)
    T, h_ref, n_real = 1.0, 0.00125 / 8, 64
    nf = int(round(T / h_ref))
    noise = _common_noise(n_real, nf, P.n_modes, 7)
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    ref = simulate_ensemble(P, u0, t_end=T, step=h_ref, flow=flow, constrained=False, noise=noise,
                            record_every=nf).u[:, -1]
    hs = np.array([0.01, 0.005, 0.0025, 0.00125])   # asymptotic range: omega h <= 0.05
    errs = []
    for h in hs:
        m = int(round(h / h_ref))
        uh = simulate_ensemble(P, u0, t_end=T, step=h, flow=flow, constrained=False, noise=_coarsen(noise, m),
                               record_every=int(round(T / h))).u[:, -1]
        errs.append(np.mean(np.linalg.norm(uh - ref, axis=1)))
    assert abs(_slope(hs, errs) - STEPPERS["exp_euler"].strong_order_additive) < 0.15


# ------------------------------------------------------------------ full model against a fine-step reference
def test_full_model_strong_and_weak_orders(kernels):
    """Constrained cubic model in shear with noise (q_max = 3): against the scheme at a fine step on the
    same Brownian paths, the mean pathwise error falls like h^0.5 (projected, multiplicative noise) and
    the error of the mean of an observable (u_20 at T; common random numbers) like h^1."""
    P = _problem(kernels, 3, thermal=0.2, excess_area=0.64)
    flow = FlowProtocol.constant(3.0, 3.0)
    T, h_ref, n_real = 1.0, 0.02 / 16, 400
    nf = int(round(T / h_ref))
    noise = _common_noise(n_real, nf, P.n_modes, 11)
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    ref = simulate_ensemble(P, u0, t_end=T, step=h_ref, flow=flow, noise=noise, record_every=nf).u[:, -1]
    i20 = [k for k, (l, m) in enumerate(P.modes) if (l, m) == (2, 0)][0]
    hs = np.array([0.02, 0.01, 0.005, 0.0025])
    strong, weak = [], []
    for h in hs:
        m = int(round(h / h_ref))
        uh = simulate_ensemble(P, u0, t_end=T, step=h, flow=flow, noise=_coarsen(noise, m),
                               record_every=int(round(T / h))).u[:, -1]
        strong.append(np.mean(np.linalg.norm(uh - ref, axis=1)))
        d = uh[:, i20] - ref[:, i20]
        weak.append(abs(d.mean()))
        # the weak error must be resolved: its standard error is small against it
        assert d.std() / math.sqrt(n_real) < 0.3 * abs(d.mean()) or h == hs[-1]
    assert abs(_slope(hs, strong) - STEPPERS["exp_euler"].strong_order) < 0.15
    assert abs(_slope(hs[:3], weak[:3]) - STEPPERS["exp_euler"].weak_order) < 0.15
