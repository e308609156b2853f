"""Helpers of benchmarks/equal_accuracy.py: the soft-constraint law by exact reweighting of the hard
ray chain, and the jitcsde build of the soft-constraint SDE.

Soft law (penalty K (A - A0)^2 / 2, in units of kappa, added to the energy):

    p_K(u)  proportional to  exp(-[F(u) + K (A(u) - A0)^2 / 2] / kT),

restricted, like the hard law, to the neighbourhood of the small-deformation sheet of the constraint
surface (the cubic energy is unbounded below far out; along a ray the penalty confines the radius to
a few widths sqrt(kT/K)/|dA/dt| around the first root, and the window of the radial integral below is
+-14 widths around the maximum, far inside the second root, which is at ~20 times the first).

In ray coordinates u = s x with x on the hard surface (A(x) = A0, the first root of its ray), the
soft density of the ray direction relative to the hard one, and the soft conditional mean of s^2, are
one-dimensional integrals of polynomials (A and F along a ray are a2 s^2 + a3 s^3 (+ a4 s^4) plus a
constant, from one pass over the tables at x):

    p_K(w) / p_hard(w) = |dA/ds(1)| * I_0 ,   E_K[s^2 | w] = I_2 / I_0,
    I_k = int s^(n-1+k) exp(-beta [F(s x) - F(x) + K (A(s x) - A0)^2 / 2]) ds

(the hard density being t^(n-1)/|dA/dt| exp(-beta F) at the root, see studies/fixed_area_reference.py; the
preconditioner and the root's own t cancel in the ratio). So with states x_i of the hard chain,

    sum_m <u_lm^2>_K = sum_i r_i E_K[s^2 | w_i] S_l(x_i) / sum_i r_i ,   r_i = p_K / p_hard at w_i,

an exact importance-sampling identity (self-normalised; the weights r_i are nearly constant for large
K, so the penalty bias m_K - m_hard is measured on the same states with the chain noise largely
cancelling). The integrals are done on a uniform grid of 281 points over +-14 local widths around the
Newton estimate of the maximum (a Gaussian-like peak: the trapezoid rule is spectrally accurate
there); the largest integrand at the window's ends over its maximum is returned as a check.
"""

from __future__ import annotations

import math
import os
import tempfile
import time

import numpy as np

GRID = np.linspace(-14.0, 14.0, 281)


def ray_polynomials(problem, U):
    """a2, a3, a4, f2, f3, f4 (homogeneous parts of A and F along the rays through the states U (N, n))."""
    quad, ci, cc, qi, qc = problem.tables
    U2 = U * U
    a2, f2 = U2 @ quad[:, 1], U2 @ quad[:, 0]
    m3 = U[:, ci[:, 0]] * U[:, ci[:, 1]] * U[:, ci[:, 2]]
    a3, f3 = m3 @ cc[:, 1], m3 @ cc[:, 0]
    if qi.shape[0]:
        m4 = U[:, qi[:, 0]] * U[:, qi[:, 1]] * U[:, qi[:, 2]] * U[:, qi[:, 3]]
        a4, f4 = m4 @ qc[:, 1], m4 @ qc[:, 0]
    else:
        a4 = f4 = np.zeros(U.shape[0])
    return a2, a3, a4, f2, f3, f4


def soft_weights(problem, U, K, chunk=20000):
    """Per hard-chain state x (rows of U): log r (soft/hard density of its ray, up to a constant),
    E_K[s^2 | ray], and the largest end-of-window integrand over the peak (should be ~0)."""
    n = problem.n_modes
    beta = 1.0 / problem.thermal
    delta = problem.area0 - problem.area_constant
    out_lr, out_s2, tail = [], [], 0.0
    for c0 in range(0, U.shape[0], chunk):
        a2, a3, a4, f2, f3, f4 = ray_polynomials(problem, U[c0:c0 + chunk])
        ap = 2 * a2 + 3 * a3 + 4 * a4
        fp = 2 * f2 + 3 * f3 + 4 * f4
        fpp = 2 * f2 + 6 * f3 + 12 * f4
        pen = beta * K * ap * ap                         # the penalty's part of -d2/ds2 of the log integrand at s = 1
        curv = np.maximum(pen + (n - 1) + beta * fpp, 0.25 * pen)
        shift = ((n - 1) - beta * fp) / curv              # one Newton step for the maximum
        width = 1.0 / np.sqrt(curv)
        s = 1.0 + shift[:, None] + width[:, None] * GRID[None, :]
        if np.any(s <= 0):
            raise RuntimeError(f"K = {K}: the radial window reaches s <= 0 (penalty too soft)")
        A = ((a4[:, None] * s + a3[:, None]) * s + a2[:, None]) * s * s - delta
        dF = ((f4[:, None] * s + f3[:, None]) * s + f2[:, None]) * s * s - (f2 + f3 + f4)[:, None]
        lg = (n - 1) * np.log(s) - beta * (dF + 0.5 * K * A * A)
        mx = lg.max(axis=1, keepdims=True)
        e = np.exp(lg - mx)
        tail = max(tail, float(np.max(np.maximum(e[:, 0], e[:, -1]))))
        i0 = e.sum(1)
        i2 = (e * s * s).sum(1)
        out_lr.append(np.log(ap) + np.log(i0 * width) + mx[:, 0])
        out_s2.append(i2 / i0)
    return np.concatenate(out_lr), np.concatenate(out_s2), tail


def penalty_bias(problem, samples, K):
    """Soft minus hard per-degree sum_m <u_lm^2> on the hard chain's states samples (n_chains, n_kept, n).

    Returns (diff, se_diff, tail): diff from all states (ratio estimator), se from the spread over the
    independent chains of each chain's own difference, divided by sqrt(n_chains)."""
    from fixed_area_reference import degree_sums

    nch, nk, n = samples.shape
    U = samples.reshape(-1, n)
    lr, s2, tail = soft_weights(problem, U, K)
    r = np.exp(lr - lr.max()).reshape(nch, nk)
    S = degree_sums(problem, U).reshape(nch, nk, -1)
    g = S * s2.reshape(nch, nk)[:, :, None]
    soft_c = (r[:, :, None] * g).sum(1) / r.sum(1)[:, None]
    hard_c = S.mean(1)
    d_c = soft_c - hard_c
    diff = (r[:, :, None] * g).sum((0, 1)) / r.sum() - S.mean((0, 1))
    return diff, d_c.std(0, ddof=1) / math.sqrt(nch), tail


# ------------------------------------------------------------------ jitcsde: the soft-constraint SDE
def jitcsde_soft_system(problem):
    """f_i = -Gamma_i (dF/du_i + K (A - A0) dA/du_i), g_i = sqrt(2 kT Gamma_i); K a control parameter.
    gE, gA and K (A - A0) are helpers (evaluated once per drift call)."""
    import symengine
    from jitcsde import y

    P = problem
    n = P.n_modes
    Y = [y(i) for i in range(n)]
    R = symengine.RealDouble
    gE_terms = [[R(2.0 * P.quad[i, 0]) * Y[i]] for i in range(n)]
    gA_terms = [[R(2.0 * P.quad[i, 1]) * Y[i]] for i in range(n)]
    area_terms = [R(P.area_constant - P.area0)] + [R(float(P.quad[i, 1])) * Y[i] * Y[i] for i in range(n)]
    for idx, coef in ((P.cubic_index, P.cubic_coef), (P.quartic_index, P.quartic_coef)):
        for t in range(idx.shape[0]):
            ind = [int(a) for a in idx[t]]
            full = Y[ind[0]]
            for o in ind[1:]:
                full = full * Y[o]
            if coef[t, 1] != 0.0:
                area_terms.append(R(float(coef[t, 1])) * full)
            for pos, i in enumerate(ind):
                others = ind[:pos] + ind[pos + 1:]
                prod = Y[others[0]]
                for o in others[1:]:
                    prod = prod * Y[o]
                if coef[t, 0] != 0.0:
                    gE_terms[i].append(R(float(coef[t, 0])) * prod)
                if coef[t, 1] != 0.0:
                    gA_terms[i].append(R(float(coef[t, 1])) * prod)
    Kp = symengine.Symbol("penalty_K")
    gE = [symengine.Symbol(f"gE_{i}") for i in range(n)]
    gA = [symengine.Symbol(f"gA_{i}") for i in range(n)]
    pen = symengine.Symbol("penalty_force")
    helpers = []
    for i in range(n):
        helpers.append((gE[i], symengine.Add(*gE_terms[i])))
        helpers.append((gA[i], symengine.Add(*gA_terms[i])))
    helpers.append((pen, Kp * symengine.Add(*area_terms)))
    G = [R(float(gm)) for gm in P.gamma]
    f = [-G[i] * (gE[i] + pen * gA[i]) for i in range(n)]
    g = [R(float(a)) for a in np.sqrt(2.0 * P.thermal * P.gamma)]
    return f, g, helpers, Kp


def check_soft_expressions(problem, u, K):
    """The symbolic helpers (gE, gA, K (A - A0)) lambdified at u against spectral.gradients and functional."""
    import symengine
    from jitcsde import y

    from harmonicvesicle.model.spectral import functional, gradients

    P = problem
    u = 1.01 * np.asarray(u, dtype=float)              # off the surface, so that K (A - A0) is not round-off
    f, g, helpers, Kp = jitcsde_soft_system(P)
    z = [symengine.Symbol(f"z_{i}") for i in range(P.n_modes)]
    sub = {y(i): z[i] for i in range(P.n_modes)}
    lam = symengine.Lambdify(z + [Kp], [h[1].subs(sub) for h in helpers])
    vals = np.asarray(lam(list(u) + [K]), dtype=float).ravel()
    n = P.n_modes
    ge, ga = np.empty(n), np.empty(n)
    gradients(np.ascontiguousarray(u), *P.tables, ge, ga)
    pen = K * (functional(np.ascontiguousarray(u), *P.tables, 1, P.area_constant) - P.area0)
    got_e, got_a, got_p = vals[0:2 * n:2], vals[1:2 * n:2], vals[2 * n]
    rel = max(float(np.max(np.abs(got_e - ge)) / np.max(np.abs(ge))),
              float(np.max(np.abs(got_a - ga)) / np.max(np.abs(ga))),
              float(abs(got_p - pen) / max(abs(pen), 1e-300)) if pen != 0 else float(abs(got_p)))
    return dict(K=float(K), max_rel=rel)


def jitcsde_soft_build(problem):
    """Symbolic build and compile_C of the soft SDE; returns (sde, symbolic s, compile s (wall), compile s (CPU
    of this process and its children, i.e. gcc))."""
    from jitcsde import jitcsde as JiTCSDE

    t0 = time.perf_counter()
    f, g, helpers, Kp = jitcsde_soft_system(problem)
    sde = JiTCSDE(f, g, helpers=helpers, n=problem.n_modes, additive=True, control_pars=[Kp], verbose=False)
    t1 = time.perf_counter()
    c0 = _cpu_with_children()
    tmp = tempfile.mkdtemp(prefix="jitcsde_soft_")
    cwd = os.getcwd()
    try:
        os.chdir(tmp)
        # chunk_size=0: see benchmarks/stochastic_throughput.py (jitcsde 1.6.2's chunked helpers do not compile)
        sde.compile_C(simplify=False, chunk_size=0)
    finally:
        os.chdir(cwd)
    t2 = time.perf_counter()
    if not sde.compile_attempt:
        raise RuntimeError("jitcsde did not compile C code")
    return sde, t1 - t0, t2 - t1, _cpu_with_children() - c0


def _cpu_with_children():
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system
