"""The ``lawson_dp5`` stepper: integrating-factor (Lawson) Dormand-Prince 5(4), one trajectory.

Stage: solvers. Owns the compiled adaptive loop ``_lawson_run`` and its phases (the next stop, the frozen
stiff diagonal, the stages with the error norm, the records). The driver is
:func:`harmonicvesicle.solvers.deterministic.integrate_deterministic`.
May import: harmonicvesicle.model (through the package), the rk, registry, flow and core modules.

``lawson_dp5`` (deterministic, adaptive; order 5 with an embedded 4)
    Integrating-factor (Lawson) Dormand-Prince 5(4): the same stiff diagonal,
    frozen per step, is integrated exactly and the rest by the explicit pair,
    so the step is limited by the accuracy of the slow dynamics, not by the
    fastest relaxation rate (which grows like l^4). Projection onto the area
    constraint after every accepted step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harmonicvesicle.model import flow_rates, hessian_diagonal, model_drift, model_gradients, model_project, tension
from harmonicvesicle.solvers.core import AREA_TOL, _shape_deviation
from harmonicvesicle.solvers.flow import _flow_at
from harmonicvesicle.solvers.registry import LEFT_SMALL_DEFORMATION, NON_FINITE, OK, STEP_SIZE_UNDERFLOW
from harmonicvesicle.solvers.rk import DP_A as _DP_A, DP_B as _DP_B, DP_BHAT as _DP_BHAT, DP_C as _DP_C, new_step


@njit(cache=True)
def _nonlinear(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, Ldiag, out):
    """N(u) = f(u) - L u for the frozen diagonal L."""
    model_drift(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, out)
    for i in range(u.shape[0]):
        out[i] -= Ldiag[i] * u[i]


@njit(cache=True)
def _set_status(status, code, steps, t):
    status[0] = code
    status[1] = steps
    status[2] = t


@njit(cache=True)
def _next_stop(t, t_next_out, starts):
    """The next stop: an output time or a change of the flow."""
    t_stop = t_next_out
    for q in range(starts.shape[0]):
        if starts[q] > t * (1.0 + 1e-15) and starts[q] < t_stop:
            t_stop = starts[q]
    return t_stop


@njit(cache=True)
def _frozen_diagonal(u, hh, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, ge, ga, f, Ldiag, dirv,
                     ex):
    """The step's stiff diagonal L (Ldiag), the projection direction Gamma grad A (dirv) and
    ex[a, b] = exp((c_a - c_b) h L)."""
    n = u.shape[0]
    model_gradients(u, quad, ci, cc, qi, qc, geo, ge, ga)
    flow_rates(u, s, w, strain_c, ri, rc, si, sv, f)
    sig = tension(f, gamma, ge, ga)
    # the stiff diagonal: Gamma times the Hessian diagonal of F + sigma A at the step's start
    # (bending, tension, and the curvature couplings of the cubic/quartic terms; with exact geometry the
    # expansion's diagonal: the splitting is exact for any L, only its efficiency depends on it)
    hessian_diagonal(u, quad, ci, cc, qi, qc, sig, Ldiag)
    for i in range(n):
        Ldiag[i] = -gamma[i] * Ldiag[i]
        dirv[i] = gamma[i] * ga[i]
    for a in range(7):
        for b in range(7):
            dc = _DP_C[a] - _DP_C[b]
            for i in range(n):
                ex[a, b, i] = math.exp(dc * hh * Ldiag[i]) if dc != 0.0 else 1.0


@njit(cache=True)
def _lawson_stages(u, hh, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, Ldiag, ex, K, Y, unew,
                   err, rtol, atol):
    """The seven stages, the 5th-order solution (unew) and the embedded error; returns the error norm."""
    n = u.shape[0]
    # stages in the original variables: Y_a = e^{c_a h L} u + h sum_b A_ab e^{(c_a - c_b) h L} K_b
    _nonlinear(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, Ldiag, K[0])
    for a in range(1, 7):
        for i in range(n):
            acc = ex[a, 0, i] * u[i]
            for b in range(a):
                acc += hh * _DP_A[a, b] * ex[a, b, i] * K[b, i]
            Y[i] = acc
        _nonlinear(Y, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, Ldiag, K[a])
    enorm = 0.0
    for i in range(n):
        y5 = ex[6, 0, i] * u[i]
        y4 = y5
        for b in range(7):
            y5 += hh * _DP_B[b] * ex[6, b, i] * K[b, i]
            y4 += hh * _DP_BHAT[b] * ex[6, b, i] * K[b, i]
        unew[i] = y5
        err[i] = y5 - y4
        sc = atol + rtol * max(abs(u[i]), abs(y5))
        enorm += (err[i] / sc) ** 2
    return math.sqrt(enorm / n)


@njit(cache=True)
def _record_outputs(u, t, j, t_out, starts, ss, ws, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, f,
                    rec_u, rec_sigma):
    """Record the state (and its tension) at every output time reached; returns the next output's index."""
    n = u.shape[0]
    while j < t_out.shape[0] and t_out[j] <= t:
        for i in range(n):
            rec_u[j, i] = u[i]
        s2, w2 = _flow_at(t, starts, ss, ws)
        rec_sigma[j] = model_drift(u, s2, w2, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, f)
        j += 1
    return j


@njit(cache=True)
def _lawson_run(u, t0, t_out, starts, ss, ws, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy,
                area_constant, area0, rtol, atol, h0, max_steps, ygrid, max_def, rec_u, rec_sigma, status,
                counters):
    """Adaptive Lawson-DP5 from t0 through the output times t_out (non-decreasing, >= t0)."""
    n = u.shape[0]
    K = np.empty((7, n))
    Y = np.empty(n)
    unew = np.empty(n)
    err = np.empty(n)
    Ldiag = np.empty(n)
    ge = np.empty(n)
    ga = np.empty(n)
    f = np.empty(n)
    dirv = np.empty(n)
    ex = np.empty((7, 7, n))   # exp((c_i - c_j) h L)
    t = t0
    h = h0
    steps = 0
    rejected = 0
    j = 0
    while j < t_out.shape[0] and t_out[j] <= t:
        for i in range(n):
            rec_u[j, i] = u[i]
        rec_sigma[j] = math.nan
        j += 1
    while j < t_out.shape[0]:
        if steps >= max_steps:
            _set_status(status, STEP_SIZE_UNDERFLOW, steps, t)
            return
        t_stop = _next_stop(t, t_out[j], starts)
        hh = min(h, t_stop - t)
        s, w = _flow_at(t, starts, ss, ws)
        _frozen_diagonal(u, hh, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, ge, ga, f, Ldiag,
                         dirv, ex)
        enorm = _lawson_stages(u, hh, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, Ldiag, ex,
                               K, Y, unew, err, rtol, atol)
        if not math.isfinite(enorm):
            h = hh * 0.2
            rejected += 1
            if not h >= 1e-14 * max(1.0, abs(t)):      # a NaN step (NaN parameters) fails too
                _set_status(status, NON_FINITE, steps, t)
                return
            continue
        if enorm > 1.0:
            h = new_step(hh, enorm, 1.0)
            rejected += 1
            if not h >= 1e-14 * max(1.0, abs(t)):      # a NaN step (NaN parameters) fails too
                _set_status(status, STEP_SIZE_UNDERFLOW, steps, t)
                return
            continue
        model_project(unew, dirv, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
        for i in range(n):
            u[i] = unew[i]
        t = t + hh
        if abs(t - t_stop) <= 1e-13 * max(1.0, abs(t_stop)):
            t = t_stop
        steps += 1
        dev = _shape_deviation(u, ygrid)
        if dev > max_def or not math.isfinite(dev):
            _set_status(status, LEFT_SMALL_DEFORMATION if math.isfinite(dev) else NON_FINITE, steps, t)
            counters[0] = steps
            counters[1] = rejected
            return
        h = new_step(hh, enorm, 5.0)
        j = _record_outputs(u, t, j, t_out, starts, ss, ws, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv,
                            hy, f, rec_u, rec_sigma)
    _set_status(status, OK, steps, t)
    counters[0] = steps
    counters[1] = rejected
