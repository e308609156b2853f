"""The dynamics-free reference of the fixed-area law with exact geometry (the ray chain of studies/fixed_area_reference.py).

With ``model.energy = "exact"`` the law at zero flow is

    p(u) du  proportional to  delta(A(u) - A0) exp(-F(u)/kT) du

with A and F the exact area and Helfrich energy of r = r0 (1 + u_00 + sum u_lm Y_lm) at fixed volume
(harmonicvesicle.model.exact_compiled; u_00 slaved to the volume), u the real l >= 2 modes. The chain is the
one of ``fixed_area_reference.ray_mcmc`` (u = D t w, w on the unit sphere, symmetric random walk on the sphere,
density of w the delta function integrated over t):

    p(w)  proportional to  t^(n-1) / |dA/dt(t)| exp(-F(t D w)/kT),   A(t D w) = A0.

What changes is the root: the exact area along a ray is not a polynomial. It is found by Newton steps
from the quadratic root t2 = sqrt(Delta / a2) (a2 the quadratic area coefficient along x = D w) with the
exact derivative dA/dt = grad A(t x) . x, kept inside the bracket [lo, hi] that the iterates build
(A(0) = 4 pi < A0; a shape that is not a radial graph counts as beyond; bisection when a step leaves the
bracket, growth by 1.25 while no point beyond is known), to |A - A0| <= 1e-13 A0: the crossing nearest
the quadratic root. The chain records the smallest dA/dt at the root over its quadratic part 2 a2 t
(``slope_min``: near 1 on the small-deformation sheet, 0 at a fold of the surface), so that one can check
that no state the law weighs lies near a fold (where another crossing could lie closer to 0).
Everything else
(preconditioner, tuning of eps in the burn-in, independent chains, standard errors from the chain
means, batch-mean autocorrelation times, the stationarity check) is that of ``fixed_area_reference``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from fixed_area_reference import (LawEstimate, _initial_w, accumulate_degree_sums, default_scales,
                            production_estimate)
from harmonicvesicle.model.exact_compiled import exact_evaluate


@njit(cache=True)
def _area_at(t, x, geo, y, ga):
    for i in range(x.shape[0]):
        y[i] = t * x[i]
    a, f, u00 = exact_evaluate(y, geo, 1, ga, ga)
    return a


@njit(cache=True)
def _log_density_exact(w, scales, quad, geo, area0, beta, energy0, x, y, ga, info):
    """log p(w) and info = [t, dA/dt / (2 a2 t)]; -inf if no root is found."""
    n = w.shape[0]
    a2 = 0.0
    for i in range(n):
        x[i] = scales[i] * w[i]
        a2 += quad[i, 1] * x[i] * x[i]
    delta = area0 - 4.0 * math.pi
    lo = 0.0
    hi = math.inf
    t = math.sqrt(delta / a2)
    dadt = math.nan
    ok = False
    for _ in range(100):                     # Newton from the quadratic root, kept inside the bracket
        a = _area_at(t, x, geo, y, ga)
        if not math.isfinite(a):             # not a radial graph: beyond the surface
            hi = t
            t = 0.5 * (lo + hi)
            continue
        d = 0.0
        for i in range(n):
            d += ga[i] * x[i]
        dadt = d
        res = a - area0
        if abs(res) <= 1e-13 * area0:
            ok = True
            break
        if res < 0.0:
            lo = t
        else:
            hi = t
        tn = t - res / d if d > 0.0 else math.nan
        if tn > lo and tn < hi:
            t = tn
        elif math.isfinite(hi):
            t = 0.5 * (lo + hi)
        else:
            t = 1.25 * t
    if not ok or not dadt > 0.0:
        info[0] = t
        info[1] = 0.0
        return -math.inf
    for i in range(n):
        y[i] = t * x[i]
    a, f, u00 = exact_evaluate(y, geo, 0, ga, ga)
    info[0] = t
    info[1] = dadt / (2.0 * a2 * t)
    return (n - 1) * math.log(t) - math.log(dadt) - beta * (f - energy0)


@njit(parallel=True, cache=True)
def _run_chains_exact(W, LOGP, T, SLOPE, scales, quad, geo, area0, beta, energy0, eps, XI, LOGU, record, deg_of_mode,
                      n_deg, SUMS, ACC):
    n_ch, n_st, n = XI.shape
    for c in prange(n_ch):
        x = np.empty(n)
        y = np.empty(n)
        ga = np.empty(n)
        wp = np.empty(n)
        info = np.empty(2)
        dsum = np.empty(n_deg)
        for k in range(n_st):
            nrm = 0.0
            for i in range(n):
                v = W[c, i] + eps[c] * XI[c, k, i]
                wp[i] = v
                nrm += v * v
            nrm = math.sqrt(nrm)
            for i in range(n):
                wp[i] /= nrm
            lpp = _log_density_exact(wp, scales, quad, geo, area0, beta, energy0, x, y, ga, info)
            if LOGU[c, k] < lpp - LOGP[c]:
                for i in range(n):
                    W[c, i] = wp[i]
                LOGP[c] = lpp
                T[c] = info[0]
                SLOPE[c] = min(SLOPE[c], info[1])
                ACC[c] += 1
            if record:
                accumulate_degree_sums(T[c], scales, W[c], deg_of_mode, dsum, SUMS[c])


def ray_mcmc_exact(problem, *, n_chains: int = 32, n_steps: int = 20000, n_burn: int = 20000, seed: int = 0,
                   target_acceptance: float = 0.3, chunk: int = 1000, n_batches: int = 20) -> LawEstimate:
    """The fixed-area law of an exact-geometry problem (``problem.exact``), as ``fixed_area_reference.ray_mcmc``."""
    if not problem.exact:
        raise ValueError("ray_mcmc_exact needs a problem with exact geometry (spectral.with_exact_geometry)")
    if problem.thermal <= 0:
        raise ValueError("the fixed-area law needs thermal = kT/kappa > 0")
    n = problem.n_modes
    beta = 1.0 / problem.thermal
    scales = np.ascontiguousarray(default_scales(problem), dtype=np.float64)
    degs = np.unique(problem.degrees)
    deg_of_mode = np.searchsorted(degs, problem.degrees).astype(np.int64)
    nd = degs.size
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n_chains + 1)]
    W = np.ascontiguousarray(_initial_w(problem, streams[-1], n_chains))
    LOGP, T, SLOPE = np.empty(n_chains), np.empty(n_chains), np.full(n_chains, np.inf)
    x, y, ga, info = np.empty(n), np.empty(n), np.empty(n), np.empty(2)
    geo, quad = problem.geometry, problem.quad
    for c in range(n_chains):
        LOGP[c] = _log_density_exact(W[c], scales, quad, geo, problem.area0, beta, 8 * math.pi, x, y, ga, info)
        T[c] = info[0]
    if not np.all(np.isfinite(LOGP)):
        raise RuntimeError("a start of the chain has no crossing of the exact area")
    e = np.full(n_chains, 1.0 / n)
    ACC = np.zeros(n_chains, dtype=np.int64)
    SUMS = np.zeros((n_chains, 2 * nd))

    def draw(k):
        XI = np.stack([g.standard_normal((k, n)) for g in streams[:n_chains]])
        LU = np.stack([np.log(g.random(k)) for g in streams[:n_chains]])
        return XI, LU

    def advance(k, record):
        XI, LU = draw(k)
        SUMS[:] = 0.0
        _run_chains_exact(W, LOGP, T, SLOPE, scales, quad, geo, problem.area0, beta, 8 * math.pi, e, XI, LU, record,
                          deg_of_mode, nd, SUMS, ACC)

    done, adapt_until = 0, n_burn // 2
    while done < n_burn:
        k = min(100 if done < adapt_until else chunk, n_burn - done)
        ACC[:] = 0
        advance(k, False)
        if done < adapt_until:
            e *= math.exp(2.0 * (ACC.sum() / (k * n_chains) - target_acceptance))
        done += k
    SLOPE[:] = np.inf
    ACC[:] = 0
    nb = max(2, n_batches)
    blen = n_steps // nb
    n_steps = blen * nb
    BATCH = np.zeros((n_chains, nb, nd))
    SUMS_ALL = np.zeros((n_chains, 2 * nd))
    done = 0
    while done < n_steps:
        k = min(chunk, blen - done % blen)
        advance(k, True)
        BATCH[:, done // blen] += SUMS[:, :nd]
        SUMS_ALL += SUMS
        done += k
    return production_estimate(degs, SUMS_ALL, BATCH, blen, n_steps, ACC, e, max_roots=1, root_ratio_min=math.inf,
                               slope_min=float(SLOPE.min()))
