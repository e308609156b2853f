"""A dynamics-free reference of the fixed-area law (physics.md section 3).

The law of the model at zero flow is

    p(u) du  proportional to  delta(A(u) - A0) exp(-F(u)/kT) du

with F (col 0) and A (col 1) the model's own functionals (quadratic, cubic and, for energy
order 4, quartic terms; the volume is already eliminated), u the real modes with l >= 2.
This module samples it without any dynamics, by a Markov chain Monte Carlo whose invariant law
is exactly this one (up to the statistical error of a finite chain), and provides the
closed-form laws that validate it.

Construction (``ray_mcmc``)
---------------------------
Precondition with a constant diagonal, u = D v (a linear map: constant Jacobian, dropped), and
write v = t w, t > 0, w on the unit sphere S^{n-1}: dv = t^{n-1} dt dS(w). Along a ray the
area is a polynomial in t without constant or linear part,

    A(t D w) - A0 = a2 t^2 + a3 t^3 + a4 t^4 - Delta,    a2 > 0,

(a2, a3, a4 and f2, f3, f4 of the energy are one pass over the coefficient tables at x = D w).
Integrating the delta function over t gives the density of w with respect to the uniform
measure on the sphere, a sum over the roots t_r of the area polynomial,

    p(w)  proportional to  sum_r t_r^{n-1} / |dA/dt(t_r)| exp(-F(t_r D w)/kT).

Which roots: A(0) = 4 pi < A0, so the first positive root is always an upward crossing, and it
is the one the small-deformation sheet of the constraint surface (the one that contains the
near-spherical shapes, where the dynamics lives) passes through. Further roots exist only
where a3 or a4 is negative, on rays along which the expanded area turns down again: a second
sheet of the truncated polynomial surface, far out (with the cubic area, q_max 3..6 at
Delta = 0.64, at about 20 times the first root: deformations of several r0, where the cubic
energy is unbounded below, so that summing over it would make the law meaningless). The
density keeps the first root only. The chain records, over the accepted states, the largest
number of positive roots met, the smallest ratio second root / first root (``root_ratio_min``)
and the smallest dA/dt at the first root over its quadratic part 2 a2 t (``slope_min``: 1 for a
quadratic area, 0 at a fold, where the two sheets join and the first root's Jacobian
1/|dA/dt| diverges), so that one can check that no state the law weighs lies near a fold. With
the quartic area (energy order 4, q_max = 4) a4 < 0 on some rays and there the polynomial always
turns down again: second roots at about twice the first are met, with dA/dt still above half its
quadratic value (slope_min 0.58).
The roots are found exactly: the critical points of the polynomial solve a quadratic, between
them it is monotone, and the bracketing interval is bisected to round-off.

The chain on the sphere is a symmetric random-walk Metropolis: w' = (w + eps xi)/|w + eps xi|
with xi isotropic Gaussian; the law of w' given w depends on w . w' only, so the proposal is
symmetric with respect to the uniform measure and the acceptance is min(1, p(w')/p(w)).
``eps`` is tuned in the burn-in for an acceptance near ``target_acceptance`` and then frozen
(a constant proposal in the production part, so the chain is an exact Metropolis chain there).

D: for l >= 3 the thermal standard deviation at the ground-state tension sigma = -6,
sqrt(kT / (kappa 2 (q_F - 6 q_A))), for l = 2 sqrt(Delta/10) (an l = 2 mode carries about
Delta/10 of mean square), so |v|^2 is close to n for typical states and the law of w is
roughly isotropic. ``scales=...`` replaces it (any constant D is exact; a better one mixes
faster).

Statistics: many chains run in parallel (one ``numpy`` random stream each, drawn outside the
compiled loop: the same seed gives the same numbers whatever the thread count), each from an
independent start. After the burn-in, every chain's production part gives one mean of
sum_m u_lm^2 per degree; the chains are independent, so the standard error is the spread of
the chain means over sqrt(n_chains). The integrated autocorrelation time (in steps) is
estimated from batch means within the chains (``tau``: the chains must be much longer), and
``drift_z`` compares the second half of the production with the first (a burn-in that is too
short shows up there; at q_max = 6 a burn-in of 4000 steps left l = 4 about 0.8 % low, hence the
default of 20000).

Closed forms (the validation, tests/unit/solvers/test_fixed_area_law.py)
-----------------------------------------------------------
* ``l2_shell_law``: l = 2 only on the exact 4-sphere (quadratic area, effective cubic energy
  F3 - 6 A3): c = cos 3T has density proportional to exp(b c) on [-1, 1],
  b = (2/7) sqrt(10/pi) (kappa/kT) Delta^(3/2).
* ``quadratic_shell_law``: quadratic energy and area, any q_max: integrating the l = 2 shell out,
  p(u_{l>=3}) proportional to (Delta - a)_+^(3/2) exp(-[F_{l>=3} - 6 kappa a]/kT), a the area the
  l >= 3 modes carry; sampled by importance sampling from the Gaussian of exp(-[F - 6 a]/kT)
  (independent of the chain's construction), each l = 2 mode having mean square (Delta - a)/10.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

__all__ = ["LawEstimate", "default_scales", "ray_mcmc", "quadratic_shell_law", "l2_shell_law",
           "cos3T", "degree_sums", "functional_batch", "area_polynomial_roots"]


# ------------------------------------------------------------------ compiled pieces
@njit(cache=True)
def _ray_coefficients(x, quad, ci, cc, qi, qc, out):
    """Homogeneous parts at x of the area and energy: A(t x) - A(0) = out[0] t^2 + out[1] t^3 + out[2] t^4,
    F(t x) - F(0) = out[3] t^2 + out[4] t^3 + out[5] t^4."""
    a2 = 0.0
    f2 = 0.0
    for i in range(x.shape[0]):
        xx = x[i] * x[i]
        f2 += quad[i, 0] * xx
        a2 += quad[i, 1] * xx
    a3 = 0.0
    f3 = 0.0
    for t in range(ci.shape[0]):
        m = x[ci[t, 0]] * x[ci[t, 1]] * x[ci[t, 2]]
        f3 += cc[t, 0] * m
        a3 += cc[t, 1] * m
    a4 = 0.0
    f4 = 0.0
    for t in range(qi.shape[0]):
        m = x[qi[t, 0]] * x[qi[t, 1]] * x[qi[t, 2]] * x[qi[t, 3]]
        f4 += qc[t, 0] * m
        a4 += qc[t, 1] * m
    out[0] = a2
    out[1] = a3
    out[2] = a4
    out[3] = f2
    out[4] = f3
    out[5] = f4


@njit(cache=True)
def _poly(a2, a3, a4, delta, t):
    return ((a4 * t + a3) * t + a2) * t * t - delta


@njit(cache=True)
def _bisect(a2, a3, a4, delta, lo, hi):
    """The root of the monotone increasing-or-decreasing piece on [lo, hi] (a sign change there)."""
    plo = _poly(a2, a3, a4, delta, lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        pm = _poly(a2, a3, a4, delta, mid)
        if (pm > 0.0) == (plo > 0.0):
            lo = mid
            plo = pm
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def _roots(a2, a3, a4, delta, out):
    """Positive roots of a2 t^2 + a3 t^3 + a4 t^4 = delta (a2 > 0, delta > 0), ascending, into out (3,);
    returns their number. The polynomial is monotone between its critical points (0 and the positive
    roots of 2 a2 + 3 a3 t + 4 a4 t^2), so each piece has at most one root, found by bisection."""
    crit = np.empty(4)
    nc = 0
    crit[nc] = 0.0
    nc += 1
    if a4 != 0.0:
        disc = 9.0 * a3 * a3 - 32.0 * a4 * a2
        if disc >= 0.0:
            s = math.sqrt(disc)
            r1 = (-3.0 * a3 - s) / (8.0 * a4)
            r2 = (-3.0 * a3 + s) / (8.0 * a4)
            lo, hi = min(r1, r2), max(r1, r2)
            if lo > 0.0:
                crit[nc] = lo
                nc += 1
            if hi > 0.0 and hi != lo:
                crit[nc] = hi
                nc += 1
    elif a3 < 0.0:
        crit[nc] = -2.0 * a2 / (3.0 * a3)
        nc += 1
    lead = a4 if a4 != 0.0 else (a3 if a3 != 0.0 else a2)
    nr = 0
    for k in range(nc):
        lo = crit[k]
        plo = _poly(a2, a3, a4, delta, lo)
        if k + 1 < nc:
            hi = crit[k + 1]
            phi = _poly(a2, a3, a4, delta, hi)
            if phi == 0.0:
                out[nr] = hi
                nr += 1
                continue
            if (plo < 0.0) != (phi < 0.0) and plo != 0.0:
                out[nr] = _bisect(a2, a3, a4, delta, lo, hi)
                nr += 1
        else:
            if plo != 0.0 and (plo < 0.0) != (lead < 0.0):
                # the last piece runs to sign(lead) infinity: bracket by growing from the quadratic estimate
                hi = max(2.0 * lo, math.sqrt(delta / a2))
                for _ in range(2000):
                    if (_poly(a2, a3, a4, delta, hi) < 0.0) == (lead < 0.0):
                        break
                    hi *= 2.0
                out[nr] = _bisect(a2, a3, a4, delta, lo, hi)
                nr += 1
    return nr


@njit(cache=True)
def _log_density(w, scales, quad, ci, cc, qi, qc, delta, beta, x, coef, roots, info):
    """log p(w) (first root), with info = [t, number of positive roots, second root / first root]."""
    n = w.shape[0]
    for i in range(n):
        x[i] = scales[i] * w[i]
    _ray_coefficients(x, quad, ci, cc, qi, qc, coef)
    a2, a3, a4 = coef[0], coef[1], coef[2]
    nr = _roots(a2, a3, a4, delta, roots)
    if nr == 0:
        info[0] = math.nan
        info[1] = 0.0
        info[2] = math.inf
        return -math.inf
    t = roots[0]
    dadt = ((4.0 * a4 * t + 3.0 * a3) * t + 2.0 * a2) * t
    if not dadt > 0.0:
        info[0] = t
        info[1] = nr
        info[2] = 1.0
        return -math.inf
    f = ((coef[5] * t + coef[4]) * t + coef[3]) * t * t
    info[0] = t
    info[1] = nr
    info[2] = roots[1] / t if nr > 1 else math.inf
    return (n - 1) * math.log(t) - math.log(dadt) - beta * f


CHAIN_BLOCK = 16      # chains advanced together: the table loops run over a contiguous block (SIMD)


@njit(cache=True)
def _block_coefficients(X, quad, ci, cc, qi, qc, C, nb):
    """_ray_coefficients for the columns e < nb of X (n, CHAIN_BLOCK) into C (6, CHAIN_BLOCK)."""
    for p in range(6):
        for e in range(nb):
            C[p, e] = 0.0
    for i in range(X.shape[0]):
        q0 = quad[i, 0]
        q1 = quad[i, 1]
        for e in range(nb):
            xx = X[i, e] * X[i, e]
            C[3, e] += q0 * xx
            C[0, e] += q1 * xx
    for t in range(ci.shape[0]):
        i = ci[t, 0]
        j = ci[t, 1]
        k = ci[t, 2]
        c0 = cc[t, 0]
        c1 = cc[t, 1]
        for e in range(nb):
            m = X[i, e] * X[j, e] * X[k, e]
            C[4, e] += c0 * m
            C[1, e] += c1 * m
    for t in range(qi.shape[0]):
        i = qi[t, 0]
        j = qi[t, 1]
        k = qi[t, 2]
        l = qi[t, 3]
        c0 = qc[t, 0]
        c1 = qc[t, 1]
        for e in range(nb):
            m = X[i, e] * X[j, e] * X[k, e] * X[l, e]
            C[5, e] += c0 * m
            C[2, e] += c1 * m


@njit(cache=True)
def accumulate_degree_sums(t, scales, w, deg_of_mode, dsum, sums):
    """Add sum_m u_lm^2 per degree of the state u = t scales w to sums[:n_deg] and its square to sums[n_deg:]."""
    n_deg = dsum.shape[0]
    for d in range(n_deg):
        dsum[d] = 0.0
    for i in range(w.shape[0]):
        ui = t * scales[i] * w[i]
        dsum[deg_of_mode[i]] += ui * ui
    for d in range(n_deg):
        sums[d] += dsum[d]
        sums[n_deg + d] += dsum[d] * dsum[d]


@njit(parallel=True, cache=True)
def _run_chains(W, LOGP, T, NR, RATIO, SLOPE, scales, quad, ci, cc, qi, qc, delta, beta, eps, XI, LOGU, record,
                deg_of_mode, n_deg, SUMS, ACC, SAMPLES, thin, sample_offset):
    """Advance every chain by XI.shape[1] Metropolis steps. record: accumulate per-degree sums of
    sum_m u^2 into SUMS[c, d] (and sum_m u^2 squared into SUMS[c, n_deg + d]) and the acceptances into ACC;
    every thin-th state goes to SAMPLES[c, (sample_offset + k) // thin] (thin 0: none). Chains go in blocks
    of CHAIN_BLOCK (each chain's arithmetic is that of _log_density, in the same order)."""
    n_ch, n_st, n = XI.shape
    n_blocks = (n_ch + CHAIN_BLOCK - 1) // CHAIN_BLOCK
    for b in prange(n_blocks):
        c0 = b * CHAIN_BLOCK
        nb = min(CHAIN_BLOCK, n_ch - c0)
        X = np.empty((n, CHAIN_BLOCK))
        WP = np.empty((n, CHAIN_BLOCK))
        C = np.empty((6, CHAIN_BLOCK))
        roots = np.empty(3)
        dsum = np.empty(n_deg)
        for k in range(n_st):
            for e in range(nb):
                c = c0 + e
                nrm = 0.0
                for i in range(n):
                    v = W[c, i] + eps[c] * XI[c, k, i]
                    WP[i, e] = v
                    nrm += v * v
                nrm = math.sqrt(nrm)
                for i in range(n):
                    WP[i, e] /= nrm
                    X[i, e] = scales[i] * WP[i, e]
            _block_coefficients(X, quad, ci, cc, qi, qc, C, nb)
            for e in range(nb):
                c = c0 + e
                a2, a3, a4 = C[0, e], C[1, e], C[2, e]
                nr = _roots(a2, a3, a4, delta, roots)
                lpp = -math.inf
                t = math.nan
                dadt = 0.0
                if nr > 0:
                    t = roots[0]
                    dadt = ((4.0 * a4 * t + 3.0 * a3) * t + 2.0 * a2) * t
                    if dadt > 0.0:
                        f = ((C[5, e] * t + C[4, e]) * t + C[3, e]) * t * t
                        lpp = (n - 1) * math.log(t) - math.log(dadt) - beta * f
                if LOGU[c, k] < lpp - LOGP[c]:
                    for i in range(n):
                        W[c, i] = WP[i, e]
                    LOGP[c] = lpp
                    T[c] = t
                    NR[c] = max(NR[c], nr)
                    RATIO[c] = min(RATIO[c], roots[1] / t if nr > 1 else math.inf)
                    SLOPE[c] = min(SLOPE[c], dadt / (2.0 * a2 * t))
                    ACC[c] += 1
                if record:
                    tc = T[c]
                    accumulate_degree_sums(tc, scales, W[c], deg_of_mode, dsum, SUMS[c])
                    if thin > 0 and (sample_offset + k) % thin == 0:
                        j = (sample_offset + k) // thin
                        if j < SAMPLES.shape[1]:
                            for i in range(n):
                                SAMPLES[c, j, i] = tc * scales[i] * W[c, i]


# ------------------------------------------------------------------ the sampler
@dataclass
class LawEstimate:
    """Per-degree sum_m <u_lm^2> of the fixed-area law with standard errors, and the chain's diagnostics."""

    degrees: np.ndarray          # the degrees l present, ascending
    mean: np.ndarray             # sum_m <u_lm^2> per degree
    se: np.ndarray               # standard error (spread of the independent chain means / sqrt(n_chains))
    var: np.ndarray              # variance of sum_m u_lm^2 under the law
    tau: np.ndarray              # integrated autocorrelation time per degree, in chain steps (batch means)
    acceptance: float
    eps: float
    n_chains: int
    n_steps: int                 # production steps per chain
    max_roots: int               # largest number of positive roots of the area polynomial met by the chains
    root_ratio_min: float        # smallest (second root / first root) among accepted states (inf: never two)
    slope_min: float = math.inf  # smallest dA/dt at the first root over its quadratic part 2 a2 t (0 at a fold)
    chain_means: np.ndarray | None = None   # (n_chains, n_degrees): each chain's production mean
    drift_z: np.ndarray | None = None   # (second half - first half of the production) / its se, per degree
    samples: np.ndarray | None = field(default=None, repr=False)   # (n_chains, n_kept, n_modes) if thin > 0

    def relative_se(self) -> np.ndarray:
        return self.se / self.mean

    def as_dict(self) -> dict:
        return {int(L): (float(m), float(s)) for L, m, s in zip(self.degrees, self.mean, self.se)}


def default_scales(problem) -> np.ndarray:
    """The diagonal preconditioner D: thermal std at sigma = -6 for l >= 3, sqrt(Delta/10) for l = 2."""
    l = problem.degrees
    delta = problem.area0 - problem.area_constant
    kT = problem.thermal
    stiff = 2.0 * (problem.quad[:, 0] - 6.0 * problem.quad[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sqrt(kT / stiff)
    return np.where(l == 2, math.sqrt(delta / 10.0), s)


def degree_sums(problem, U: np.ndarray) -> np.ndarray:
    """sum_m u_lm^2 per degree (last axis: the degrees ascending) of states U (..., n_modes)."""
    degs = np.unique(problem.degrees)
    return np.stack([(U[..., problem.degrees == L] ** 2).sum(-1) for L in degs], -1)


def _initial_w(problem, rng, n_chains):
    """Independent starts: the Gaussian approximation in v (l >= 3 unit normals, l = 2 on the shell)."""
    n = problem.n_modes
    v = rng.standard_normal((n_chains, n))
    l2 = problem.degrees == 2
    v2 = v[:, l2]
    v[:, l2] = v2 / np.linalg.norm(v2, axis=1, keepdims=True) * math.sqrt(l2.sum())
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def ray_mcmc(problem, *, n_chains: int = 32, n_steps: int = 20000, n_burn: int = 20000, seed: int = 0,
             target_acceptance: float = 0.3, eps: float | None = None, scales: np.ndarray | None = None,
             thin: int = 0, chunk: int = 1000, n_batches: int = 20) -> LawEstimate:
    """Sample the fixed-area law of ``problem`` (its thermal = kT/kappa and area0) by the ray chain.

    n_steps production steps per chain after n_burn burn-in steps (eps tuned in the first half of
    the burn-in, frozen afterwards). thin > 0 keeps every thin-th production state in ``samples``.
    """
    if problem.thermal <= 0:
        raise ValueError("the fixed-area law needs thermal = kT/kappa > 0")
    n = problem.n_modes
    delta = problem.area0 - problem.area_constant
    beta = 1.0 / problem.thermal
    scales = np.ascontiguousarray(default_scales(problem) if scales is None else scales, dtype=np.float64)
    tabs = problem.tables
    degs = np.unique(problem.degrees)
    deg_of_mode = np.searchsorted(degs, problem.degrees).astype(np.int64)
    nd = degs.size
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n_chains + 1)]
    W = np.ascontiguousarray(_initial_w(problem, streams[-1], n_chains))
    LOGP = np.empty(n_chains)
    T = np.empty(n_chains)
    NR = np.zeros(n_chains)
    RATIO = np.full(n_chains, np.inf)
    SLOPE = np.full(n_chains, np.inf)
    x, coef, roots, info = np.empty(n), np.empty(6), np.empty(3), np.empty(3)
    for c in range(n_chains):
        LOGP[c] = _log_density(W[c], scales, *tabs, delta, beta, x, coef, roots, info)
        T[c] = info[0]
    if not np.all(np.isfinite(LOGP)):
        raise RuntimeError("a start of the chain has no root of the area polynomial")
    e = np.full(n_chains, 1.0 / n if eps is None else float(eps))
    ACC = np.zeros(n_chains, dtype=np.int64)
    SUMS = np.zeros((n_chains, 2 * nd))
    SAMPLES = np.zeros((n_chains, 0, n))

    def draw(k):
        XI = np.stack([g.standard_normal((k, n)) for g in streams[:n_chains]])
        LU = np.stack([np.log(g.random(k)) for g in streams[:n_chains]])
        return XI, LU

    # burn-in; the first half adapts eps (one value for all chains: the law is the same)
    done = 0
    adapt_until = n_burn // 2
    while done < n_burn:
        k = min(100 if done < adapt_until else chunk, n_burn - done)
        XI, LU = draw(k)
        ACC[:] = 0
        _run_chains(W, LOGP, T, NR, RATIO, SLOPE, scales, *tabs, delta, beta, e, XI, LU, False, deg_of_mode, nd, SUMS,
                    ACC, SAMPLES, 0, 0)
        if eps is None and done < adapt_until:
            rate = ACC.sum() / (k * n_chains)
            e *= math.exp(2.0 * (rate - target_acceptance))
        done += k
    # production: per-chain batch sums for the autocorrelation time
    NR[:] = 0
    RATIO[:] = np.inf
    SLOPE[:] = np.inf
    ACC[:] = 0
    nb = max(2, n_batches)
    blen = n_steps // nb
    n_steps = blen * nb
    SAMPLES = np.zeros((n_chains, -(-n_steps // thin) if thin > 0 else 0, n))
    BATCH = np.zeros((n_chains, nb, nd))
    SUMS_ALL = np.zeros((n_chains, 2 * nd))
    done = 0
    while done < n_steps:
        k = min(chunk, blen - done % blen)
        XI, LU = draw(k)
        SUMS[:] = 0.0
        _run_chains(W, LOGP, T, NR, RATIO, SLOPE, scales, *tabs, delta, beta, e, XI, LU, True, deg_of_mode, nd, SUMS,
                    ACC, SAMPLES, thin, done)
        BATCH[:, done // blen] += SUMS[:, :nd]
        SUMS_ALL += SUMS
        done += k
    return production_estimate(degs, SUMS_ALL, BATCH, blen, n_steps, ACC, e, max_roots=int(NR.max()),
                               root_ratio_min=float(RATIO.min()), slope_min=float(SLOPE.min()),
                               samples=SAMPLES if thin > 0 else None)


def production_estimate(degs, SUMS_ALL, BATCH, blen, n_steps, ACC, e, **diagnostics) -> LawEstimate:
    """The law's estimate from the production sums of independent chains: means, standard errors from
    the chain means, variance, batch-mean autocorrelation times, and the stationarity z of the second
    half of the production against the first."""
    n_chains, nd = SUMS_ALL.shape[0], len(degs)
    nb = BATCH.shape[1]
    chain_mean = SUMS_ALL[:, :nd] / n_steps
    mean = chain_mean.mean(0)
    se = chain_mean.std(0, ddof=1) / math.sqrt(n_chains)
    var = SUMS_ALL[:, nd:].sum(0) / (n_steps * n_chains) - mean ** 2
    bm = BATCH / blen
    bvar = bm.var(axis=1, ddof=1).mean(0)          # variance of batch means within the chains
    half = (bm[:, nb // 2:].mean(1) - bm[:, :nb // 2].mean(1))
    with np.errstate(divide="ignore", invalid="ignore"):    # a constant statistic (l = 2 on a sphere): 0/0
        tau = np.where(var > 0, blen * bvar / var, 0.0)
        drift_z = np.nan_to_num(half.mean(0) / (half.std(0, ddof=1) / math.sqrt(n_chains)))
    return LawEstimate(degrees=degs, mean=mean, se=se, var=var, tau=tau, acceptance=float(ACC.sum()) /
                       (n_steps * n_chains), eps=float(e[0]), n_chains=n_chains, n_steps=n_steps,
                       drift_z=drift_z, chain_means=chain_mean, **diagnostics)


def area_polynomial_roots(a2, a3, a4, delta) -> np.ndarray:
    """The positive roots of a2 t^2 + a3 t^3 + a4 t^4 = delta, ascending (the chain's root finder)."""
    out = np.empty(3)
    k = _roots(float(a2), float(a3), float(a4), float(delta), out)
    return out[:k].copy()


# ------------------------------------------------------------------ vectorised functionals (for checks)
def functional_batch(problem, U: np.ndarray, col: int) -> np.ndarray:
    """F/kappa (col 0) or A/r0^2 (col 1) of the states U (m, n) from the tables, vectorised."""
    quad, ci, cc, qi, qc = problem.tables
    const = problem.energy_constant if col == 0 else problem.area_constant
    s = const + (U ** 2) @ quad[:, col]
    if ci.shape[0]:
        s = s + (U[:, ci[:, 0]] * U[:, ci[:, 1]] * U[:, ci[:, 2]]) @ cc[:, col]
    if qi.shape[0]:
        s = s + (U[:, qi[:, 0]] * U[:, qi[:, 1]] * U[:, qi[:, 2]] * U[:, qi[:, 3]]) @ qc[:, col]
    return s


# ------------------------------------------------------------------ closed-form laws
def quadratic_shell_law(problem, n: int = 2_000_000, seed: int = 0, batch: int = 200_000):
    """Reference moments of the quadratic-energy, quadratic-area fixed-area law (any q_max).

    p(u_{l>=3}) ~ (Delta - a)_+^(3/2) exp(-[F_{l>=3} - 6 kappa a]/kT): importance sampling from the
    Gaussian exp(-[F_{l>=3} - 6 kappa a]/kT) (independent modes, variance kT/(kappa 2 (q_F - 6 q_A))) with
    weights (Delta - a)_+^(3/2); an l = 2 mode has conditional mean square (Delta - a)/10. Returns
    (degrees, mean sum_m <u_lm^2>, its standard error, <a>, se of <a>), the standard errors from the
    spread of batch ratio estimates.
    """
    rng = np.random.default_rng(seed)
    l = problem.degrees
    delta = problem.area0 - problem.area_constant
    hi = l >= 3
    qA = problem.quad[hi, 1]
    var = problem.thermal / (2.0 * (problem.quad[hi, 0] - 6.0 * problem.quad[hi, 1]))
    degs = np.unique(l)
    lhi = l[hi]
    n2 = int(np.sum(l == 2))
    nums, dens = [], []
    for _ in range(max(2, n // batch)):
        x = rng.standard_normal((batch, hi.sum())) * np.sqrt(var)
        a = (x ** 2) @ qA
        w = np.clip(delta - a, 0.0, None) ** 1.5
        vals = [n2 * (delta - a) / 10.0 if L == 2 else (x[:, lhi == L] ** 2).sum(1) for L in degs] + [a]
        nums.append([(w * v).sum() for v in vals])
        dens.append(w.sum())
    nums = np.array(nums)
    dens = np.array(dens)[:, None]
    est = nums.sum(0) / dens.sum()
    ratios = nums / dens
    se = ratios.std(0, ddof=1) / math.sqrt(len(ratios))
    return degs, est[:-1], se[:-1], est[-1], se[-1]


def thin_shell_law(problem, n: int = 1_000_000, window: float = 0.004, bracket=(0.8, 1.25), seed: int = 0,
                   batch: int = 100_000, cos3t: bool = False):
    """An estimate of the fixed-area law that uses neither the roots nor the Jacobian of the chain.

    The delta function is replaced by the window 1{|A(u) - A0| < eps}/(2 eps) and the smoothed law is
    sampled by importance sampling: the l >= 3 modes from the Gaussian of default_scales, the l = 2 modes
    as r omega with omega uniform on S^4 and r uniform in bracket * sqrt(Delta/2) (the l = 2 volume element
    r^4 dr dOmega goes into the weight). The smoothing bias is even in eps and, because exp(-F/kT) varies
    across the window (by exp(+-6 Delta-slope eps/kT)), of relative order 6 eps^2/(kT Delta) (0.1 % at
    eps = 0.004, kT = 0.04, Delta = 0.64): it is removed by Richardson extrapolation in eps^2 from the
    nested windows eps = ``window`` and eps/2 (same samples), (4 m(eps/2) - m(eps))/3, leaving O(eps^4).

    Returns (degrees, mean, se, extra) with per-degree sum_m <u_lm^2>; extra holds <cos 3T> and its se if
    cos3t, the unextrapolated means of both windows, the fraction of samples in the window, the effective
    sample size of the narrow window, and the largest |r - centre|/half width of the bracket among the
    samples in the window (must stay below 1: the window lies inside the bracket). Standard errors from the
    spread of batch estimates.
    """
    rng = np.random.default_rng(seed)
    delta = problem.area0 - problem.area_constant
    l = problem.degrees
    l2 = l == 2
    hi = ~l2
    s = default_scales(problem)[hi]
    rq = math.sqrt(delta / 2.0)
    r_lo, r_hi = bracket[0] * rq, bracket[1] * rq
    degs = np.unique(l)
    nd = degs.size
    beta = 1.0 / problem.thermal
    parts = {1: ([], []), 2: ([], [])}
    ess_n, ess_d, inside, edge = 0.0, 0.0, 0, 0.0
    n_batch = max(2, n // batch)
    for _ in range(n_batch):
        U = np.zeros((batch, problem.n_modes))
        z = rng.standard_normal((batch, int(hi.sum())))
        U[:, hi] = z * s
        om = rng.standard_normal((batch, int(l2.sum())))
        om /= np.linalg.norm(om, axis=1, keepdims=True)
        r = rng.uniform(r_lo, r_hi, batch)
        U[:, l2] = om * r[:, None]
        dA = np.abs(functional_batch(problem, U, 1) - problem.area0)
        keep = dA < window
        Uk, zk, rk, dk = U[keep], z[keep], r[keep], dA[keep]
        inside += int(keep.sum())
        if keep.any():
            edge = max(edge, float(np.max(np.abs(rk - 0.5 * (r_lo + r_hi)) / (0.5 * (r_hi - r_lo)))))
        F = functional_batch(problem, Uk, 0)
        logw = -beta * (F - problem.energy_constant) + 0.5 * (zk ** 2).sum(1) + 4.0 * np.log(rk)
        w1 = np.exp(logw + beta * 6.0 * delta) / (2.0 * window)   # fixed shift: the l = 2 shell's energy
        w2 = np.where(dk < 0.5 * window, 2.0 * w1, 0.0)              # the window of half width
        vals = [(Uk[:, l == L] ** 2).sum(1) for L in degs]
        if cos3t:
            vals.append(cos3T(problem, Uk) if Uk.shape[0] else np.zeros(0))
        for key, w in ((1, w1), (2, w2)):
            parts[key][0].append([(w * v).sum() for v in vals])
            parts[key][1].append(w.sum())
        ess_n += w2.sum()
        ess_d += (w2 ** 2).sum()
    ratio = {}
    for key, (num, den) in parts.items():
        num, den = np.array(num), np.array(den)[:, None]
        ratio[key] = (num.sum(0) / den.sum(), num / den)
    est = (4.0 * ratio[2][0] - ratio[1][0]) / 3.0
    per_batch = (4.0 * ratio[2][1] - ratio[1][1]) / 3.0
    se = per_batch.std(0, ddof=1) / math.sqrt(n_batch)
    extra = {"in_window": inside / (n_batch * batch), "ess": ess_n ** 2 / ess_d if ess_d > 0 else 0.0,
             "edge": edge, "window_means": (ratio[1][0][:nd], ratio[2][0][:nd])}
    if cos3t:
        extra["cos3T"] = (float(est[nd]), float(se[nd]))
    return degs, est[:nd], se[:nd], extra


def l2_shell_law(kT_over_kappa: float, delta: float):
    """The l = 2 oracle: c = cos 3T ~ exp(b c) on [-1, 1]; returns (b, <c>, <c^2>, cdf(c))."""
    b = (2.0 / 7.0) * math.sqrt(10.0 / math.pi) / kT_over_kappa * delta ** 1.5
    mean = 1.0 / math.tanh(b) - 1.0 / b
    m2 = 1.0 - 2.0 * mean / b

    def cdf(c):
        return (np.exp(b * (np.asarray(c) + 1.0)) - 1.0) / math.expm1(2.0 * b)
    return b, mean, m2, cdf


def cos3T(problem, U: np.ndarray) -> np.ndarray:
    """cos 3T of the l = 2 part of states U (m, n): sqrt6 tr Q^3 / (tr Q^2)^(3/2), Q the quadrupole tensor
    with sum_m u_2m Y_2m(x) = x.Q.x on the unit sphere (T = 0 prolate, T = pi/3 oblate). Q is read off
    the real harmonics (scipy) at the six directions x, y, z, (x+y), (x+z), (y+z) normalised."""
    from scipy.special import sph_harm_y

    d = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1]], float)
    d /= np.linalg.norm(d, axis=1)[:, None]
    theta, phi = np.arccos(d[:, 2]), np.arctan2(d[:, 1], d[:, 0])
    sel = np.nonzero(problem.degrees == 2)[0]
    Y = np.empty((6, sel.size))
    for k, i in enumerate(sel):
        m = int(problem.modes[i, 1])
        y = sph_harm_y(2, abs(m), theta, phi)
        Y[:, k] = y.real if m == 0 else (math.sqrt(2.0) * (y.real if m > 0 else y.imag))
    f = U[:, sel] @ Y.T
    xx, yy, zz = f[:, 0], f[:, 1], f[:, 2]
    xy, xz, yz = f[:, 3] - (xx + yy) / 2, f[:, 4] - (xx + zz) / 2, f[:, 5] - (yy + zz) / 2
    Q = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)
    Q = Q - np.eye(3) * (np.trace(Q, axis1=1, axis2=2) / 3)[:, None, None]
    t2 = np.einsum("nij,nji->n", Q, Q)
    t3 = np.einsum("nij,njk,nki->n", Q, Q, Q)
    return math.sqrt(6.0) * t3 / t2 ** 1.5


def pilot_scales(problem, estimate: LawEstimate) -> np.ndarray:
    """A preconditioner from a pilot estimate: per degree the root mean square of a mode,
    sqrt(sum_m <u_lm^2> / (2l + 1)) (any constant D is exact; this one mixes faster where the cubic
    couplings make some degrees larger than their thermal width, e.g. l = 4 driven by u_2 u_2)."""
    by_l = dict(zip(estimate.degrees.tolist(), estimate.mean.tolist()))
    return np.array([math.sqrt(by_l[int(L)] / (2 * L + 1)) for L in problem.degrees])


# ------------------------------------------------------------------ the integrator side: paired ensembles
def paired_ensemble_means(problem, *, h_fine: float, multiples=(1, 2), settings=("full",), n_real: int = 16,
                          t_burn: float = 20.0, t_run: float = 300.0, seed: int = 0, record_dt: float = 0.05,
                          segment: float = 10.0, u0: np.ndarray | None = None):
    """Time averages of sum_m u_lm^2 per degree from ``simulate_ensemble`` at zero flow, for the steps
    m h_fine (m in ``multiples``) and each setting ("full" and "quadratic": exp_euler with that
    ``ito_tension``; "heun": exp_heun, the run's default), all on common Brownian paths: one
    standard normal per fine step and mode, the coarse step's normal the sum of its m fine ones over
    sqrt(m) (each run's noise is still i.i.d. standard normal: its law is untouched; the paths are
    shared, so differences between steps and settings are measured with much less noise).

    The runs advance in segments of about ``segment`` t_kappa (the state carried over); records every
    ~record_dt; those at t <= t_burn are discarded. Returns (degrees, {(setting, m): (n_real, n_degrees)
    per-realisation time means}, info) with info the number of records averaged per realisation.
    """
    from harmonicvesicle.solvers import simulate_ensemble
    from harmonicvesicle.model.spectral import sphere_state

    n = problem.n_modes
    degs = np.unique(problem.degrees)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n_real + 1)]
    if u0 is None:
        u0 = np.array([sphere_state(problem, streams[-1]) for _ in range(n_real)])
    rec = {m: max(1, int(round(record_dt / (m * h_fine)))) for m in multiples}
    unit = int(np.lcm.reduce([m * rec[m] for m in multiples]))          # fine steps of one record cycle
    K = unit * max(1, int(round(segment / (unit * h_fine))))             # fine steps per segment
    n_seg = int(math.ceil((t_burn + t_run) / (K * h_fine)))
    states = {(s, m): np.array(u0, dtype=float, copy=True) for s in settings for m in multiples}
    sums = {key: np.zeros((n_real, degs.size)) for key in states}
    counts = {key: 0 for key in states}
    for g in range(n_seg):
        fine = np.stack([st.standard_normal((K, n)) for st in streams[:n_real]])
        t_start = g * K * h_fine
        for m in multiples:
            noise = fine if m == 1 else fine.reshape(n_real, K // m, m, n).sum(axis=2) / math.sqrt(m)
            noise = np.ascontiguousarray(noise)
            t_rec = t_start + m * h_fine * rec[m] * (np.arange(K // (m * rec[m])) + 1)
            use = t_rec > t_burn
            for s in settings:
                key = (s, m)
                r = simulate_ensemble(problem, states[key], t_end=(K // m) * m * h_fine, step=m * h_fine,
                                      record_every=rec[m], noise=noise, ito_tension="full" if s == "heun" else s,
                                      scheme="exp_heun" if s == "heun" else "exp_euler")
                if not r.ok:
                    raise RuntimeError(f"{key}: {r.message}")
                states[key] = np.ascontiguousarray(r.u[:, -1])
                if use.any():
                    sums[key] += degree_sums(problem, r.u[:, use]).sum(axis=1)
                    counts[key] += int(use.sum())
    means = {key: sums[key] / counts[key] for key in states}
    return degs, means, {"records": counts, "segments": n_seg, "fine_steps_per_segment": K}
