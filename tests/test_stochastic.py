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
def test_full_model_strong_order(kernels):
    """Constrained cubic model (q_max = 3) without flow, where the noise dominates: against the scheme at
    a fine step on the same Brownian paths, the mean pathwise error falls like h^0.5 (the projection
    makes the noise multiplicative and non-commuting; no Levy areas are simulated). In strong flow
    the drift error dominates at practical steps and the observed order is about 0.9 (README)."""
    P = _problem(kernels, 3, thermal=0.2, excess_area=0.64)
    T, h_ref, n_real = 1.0, 0.0025 / 16, 200
    nf = int(round(T / h_ref))
    noise = _common_noise(n_real, nf, P.n_modes, 11)
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    ref = simulate_ensemble(P, u0, t_end=T, step=h_ref, noise=noise, record_every=nf).u[:, -1]
    hs = np.array([0.02, 0.01, 0.005, 0.0025])
    strong = []
    for h in hs:
        m = int(round(h / h_ref))
        uh = simulate_ensemble(P, u0, t_end=T, step=h, noise=_coarsen(noise, m),
                               record_every=int(round(T / h))).u[:, -1]
        strong.append(np.mean(np.linalg.norm(uh - ref, axis=1)))
    assert abs(_slope(hs, strong) - STEPPERS["exp_euler"].strong_order) < 0.15


def test_full_model_weak_order(kernels):
    """Constrained cubic model (q_max = 2) in shear with noise: the error of the mean state at T against
    the scheme at h_ref = 0.0025 on common Brownian paths falls like h^1 (30000 paths; the standard
    error of each mean is checked to be below 15 % of the error it resolves)."""
    P = _problem(kernels, 2, thermal=0.2, excess_area=0.64)
    flow = FlowProtocol.constant(3.0, 3.0)
    T, h_ref, batch, n_batch = 1.0, 0.0025, 5000, 6
    hs = np.array([0.04, 0.02, 0.01])
    nf = int(round(T / h_ref))
    u0 = np.repeat(sphere_state(P)[None], batch, axis=0)
    rng = np.random.default_rng(1)
    diffs = {h: [] for h in hs}
    for _ in range(n_batch):
        noise = rng.standard_normal((batch, nf, P.n_modes))
        ref = simulate_ensemble(P, u0, t_end=T, step=h_ref, flow=flow, noise=noise, record_every=nf).u[:, -1]
        for h in hs:
            m = int(round(h / h_ref))
            uh = simulate_ensemble(P, u0, t_end=T, step=h, flow=flow, noise=_coarsen(noise, m),
                                   record_every=int(round(T / h))).u[:, -1]
            diffs[h].append(uh - ref)
    i22 = [k for k, (l, m) in enumerate(P.modes) if (l, m) == (2, 2)][0]
    errs = []
    for h in hs:
        d = np.concatenate(diffs[h])[:, i22]
        errs.append(abs(d.mean()))
        assert d.std() / math.sqrt(d.size) < 0.15 * abs(d.mean())
    # the reference's own error is O(h_ref): fit e(h) = C (h - h_ref)^p
    assert abs(_slope(hs - h_ref, errs) - STEPPERS["exp_euler"].weak_order) < 0.15


# ------------------------------------------------------------------ equilibrium: the fixed-area Gibbs law
def _per_realization_means(P, h, t_end, n_real, stat, seed, record_every=10, burn=0.1):
    u0 = np.array([sphere_state(P, np.random.default_rng(seed + i)) for i in range(n_real)])
    r = simulate_ensemble(P, u0, t_end=t_end, step=h, record_every=record_every, seed=seed)
    assert r.ok, r.messages
    u = r.u[:, int(burn * r.u.shape[1]):]
    return np.array([stat(u[e]).mean(axis=0) for e in range(n_real)])


def _richardson(P, h, t_end, n_real, stat, seed):
    """Weak-order-1 extrapolation 2 m(h/2) - m(h) and its standard error from independent realisations."""
    a = _per_realization_means(P, h, t_end, n_real, stat, seed)
    b = _per_realization_means(P, h / 2, t_end, n_real, stat, seed + 1000)
    m = 2 * b.mean(axis=0) - a.mean(axis=0)
    se = np.sqrt(4 * b.var(axis=0, ddof=1) / n_real + a.var(axis=0, ddof=1) / n_real)
    return m, se


def _cos3T(P):
    """cos 3T of the l = 2 shape, T the rotation-invariant angle (Bohr's gamma): sqrt6 tr Q^3/(tr Q^2)^(3/2)
    for the quadrupole tensor Q of sum_m u_2m Y_2m = x.Q.x (T = 0 prolate, T = pi/3 oblate)."""
    d = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1]], float)
    d /= np.linalg.norm(d, axis=1)[:, None]
    Y = real_harmonics(P.modes, np.arccos(d[:, 2]), np.arctan2(d[:, 1], d[:, 0]))
    sel = P.modes[:, 0] == 2

    def stat(u):
        f = u[:, sel] @ Y[:, sel].T
        xx, yy, zz = f[:, 0], f[:, 1], f[:, 2]
        xy, xz, yz = f[:, 3] - (xx + yy) / 2, f[:, 4] - (xx + zz) / 2, f[:, 5] - (yy + zz) / 2
        Q = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)
        t2 = np.einsum("nij,nji->n", Q, Q)
        t3 = np.einsum("nij,njk,nki->n", Q, Q, Q)
        c = math.sqrt(6) * t3 / t2 ** 1.5
        return np.stack([c, c**2], -1)
    return stat


def test_equilibrium_l2_shell_law(kernels):
    """q_max = 2, no flow: on the 4-sphere of the area constraint the shape angle T has the law
    p(T) ~ |sin 3T| exp(-E3(T)/kT), E3 = -(2/7) sqrt(10/pi) kappa Delta^(3/2) cos 3T, i.e. c = cos 3T has
    density ~ exp(beta c) on [-1, 1] with beta = (2/7) sqrt(10/pi) (kappa/kT) Delta^(3/2): mean
    coth(beta) - 1/beta and second moment 1 - 2 <c>/beta. The simulated (quadratic-area, effective
    cubic energy: the exact 4-sphere of the oracle) first two moments agree within 4 standard errors
    after Richardson extrapolation of the O(h) bias."""
    kT, Delta = 0.2, 1.0
    P = _problem(kernels, 2, thermal=kT, excess_area=Delta).with_energy(cubic_area=False, effective_cubic=True)
    beta = (2 / 7) * math.sqrt(10 / math.pi) / kT * Delta**1.5
    mean_c = 1 / math.tanh(beta) - 1 / beta
    m2 = 1 - 2 * mean_c / beta
    m, se = _richardson(P, 0.02, 2000.0, 8, _cos3T(P), 3)
    assert abs(m[0] - mean_c) < 4 * se[0] and abs(m[1] - m2) < 4 * se[1], (m, se, mean_c, m2)
    # and the law is really tilted: a uniform c (no cubic energy) would give 0
    assert mean_c > 20 * se[0]


def _shell_oracle(P, Delta, n=2_000_000, seed=0):
    """Per-degree mean variance <u_lm^2> of the delta law with quadratic energy and area: integrating the
    l = 2 shell out gives p(u_{l>=3}) ~ (Delta - a)^(3/2) exp(-[F_{l>=3} - 6 kappa a]/kT), i.e. Gaussian
    modes of variance (kT/kappa)/((l-1)(l+2)(l(l+1) - 6)) weighted by (Delta - a)_+^(3/2); each l = 2 mode
    then has (Delta - a)/10. Importance sampling; returns (means, relative standard errors)."""
    rng = np.random.default_rng(seed)
    l = P.degrees
    hi = l >= 3
    v = P.thermal / ((l[hi] - 1) * (l[hi] + 2) * (l[hi] * (l[hi] + 1) - 6.0))
    out, err = {}, {}
    acc = {L: [] for L in sorted(set(l))}
    for _ in range(n // 200_000):
        x = rng.normal(size=(200_000, hi.sum())) * np.sqrt(v)
        a = ((l[hi] - 1) * (l[hi] + 2) / 2 * x**2).sum(1)
        w = np.clip(Delta - a, 0, None) ** 1.5
        for L in acc:
            val = (Delta - a) / 10 if L == 2 else (x[:, l[hi] == L] ** 2).mean(1)
            acc[L].append(((w * val).sum(), w.sum()))
    for L, parts in acc.items():
        num = np.array([p[0] for p in parts])
        den = np.array([p[1] for p in parts])
        ratios = num / den
        out[L] = num.sum() / den.sum()
        err[L] = ratios.std(ddof=1) / math.sqrt(len(ratios)) / out[L]
    return out, err


@pytest.mark.parametrize("q_max,t_end", [(3, 1000.0), (6, 1000.0)])
def test_equilibrium_mode_variances_fixed_area_law(kernels, q_max, t_end):
    """Quadratic energy and area, no flow: the sampled variance per degree equals that of the exact
    fixed-area law (with the correction drift of the projected scheme; without it the law of the
    scheme's own metric is sampled, measurably different for q_max >= 3), within 4 combined standard
    errors after Richardson extrapolation in h."""
    Delta = 0.3
    P = _problem(kernels, q_max, thermal=0.2, excess_area=Delta).with_energy(cubic_energy=False, cubic_area=False)
    degrees = sorted(set(P.degrees))

    def stat(u):
        return np.stack([(u[:, P.degrees == L] ** 2).mean(1) for L in degrees], -1)
    m, se = _richardson(P, 0.005, t_end, 8, stat, 21)
    oracle, oerr = _shell_oracle(P, Delta)
    for k, L in enumerate(degrees):
        tol = 4 * math.hypot(se[k], oerr[L] * oracle[L])
        assert abs(m[k] - oracle[L]) < tol, (L, m[k], oracle[L], se[k])


def test_correction_drift_is_needed(kernels):
    """Without the correction drift the projected scheme samples exp(-F/kT) on the surface measure of the
    mobility metric, not the fixed-area law: at q_max = 3 the l = 3 variance is then off by many standard
    errors (the statement that the correction does not vanish when Gamma_l differs between degrees)."""
    Delta = 0.3
    P = _problem(kernels, 3, thermal=0.2, excess_area=Delta).with_energy(cubic_energy=False, cubic_area=False)
    oracle, _ = _shell_oracle(P, Delta)
    u0 = np.array([sphere_state(P, np.random.default_rng(i)) for i in range(8)])
    r = simulate_ensemble(P, u0, t_end=1000.0, step=0.0025, record_every=10, seed=4, correction=False)
    u = r.u[:, r.u.shape[1] // 10:]
    per = np.array([(u[e][:, P.degrees == 3] ** 2).mean() for e in range(8)])
    assert (per.mean() - oracle[3]) / (per.std(ddof=1) / math.sqrt(8)) > 5
