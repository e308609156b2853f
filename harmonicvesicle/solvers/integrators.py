"""Integrators for the spectral model, registered by name with their declared orders.

Stage: integrator. Input: a :class:`~harmonicvesicle.model.spectral.SpectralProblem`
(tables and numbers; no spherical harmonics), a piecewise-constant flow
protocol, initial states and random streams. Output: recorded states, tensions
and a status per realisation.

Steppers (``STEPPERS``):

``exp_euler`` (stochastic, fixed step; strong order 0.5, weak order 1)
    Exponential Euler for du = [L u + N(u)] dt + B dW with the stiff diagonal
    L_i = -Gamma_i (l-1)(l+2) [l(l+1) + sigma_n] (the quadratic energy and the
    tension of the step's start) integrated exactly, including the exact
    Ornstein-Uhlenbeck increment of each mode: a mode relaxing much faster
    than the step keeps its equilibrium variance at any step size. N holds the
    flow, the cubic (quartic) forces and the correction drift below. After the
    step the state is projected back onto A(u) = A0 along Gamma grad A(u_n)
    (the Lagrange-multiplier direction of the mobility metric; a scalar Newton
    solve), so the constraint holds to round-off at every step.

    Invariant law. A projected scheme samples exp(-F/kT) times the surface
    measure of its own metric (here the inverse mobility); the physical
    fixed-area ensemble is Z = int delta(A - A0) exp(-F/kT) du, whose density
    with respect to that surface measure carries the extra factor
    1/|grad A|_Gamma, |grad A|_Gamma^2 = grad A . Gamma grad A. The scheme therefore
    adds the correction drift -(kT/kappa) Gamma grad ln |grad A|_Gamma =
    -(kT/kappa) Gamma H_A Gamma grad A / |grad A|_Gamma^2 (H_A the Hessian of the
    area). With only l = 2 and the quadratic area it vanishes on the constraint
    sphere; with several degrees it does not (Gamma_l differs between degrees).
    Projection makes the noise multiplicative and non-commuting, hence strong
    order 0.5; the weak order is 1.

``lawson_dp5`` (deterministic, adaptive; order 5 with an embedded 4)
    Integrating-factor (Lawson) Dormand-Prince 5(4): the same stiff diagonal,
    frozen per step, is integrated exactly and the rest by the explicit pair,
    so the step is limited by the accuracy of the slow dynamics, not by the
    fastest relaxation rate (which grows like l^4). Projection onto the area
    constraint after every accepted step.

Validity monitor: after every step the shape's largest relative radius
deviation max |r/r0 - 1 - u_00| over a set of directions is compared with
``max_deformation`` (default 0.8: a local radius below 0.2 r0 or above 1.8 r0);
beyond it the small-deformation expansion is meaningless (budding, pinching) and the realisation stops with status
``left_small_deformation``, the time and the value. Non-finite states stop
with status ``non_finite``.

Random numbers: every realisation has its own ``numpy.random.Generator``
(``SeedSequence(seed).spawn``); noise blocks are drawn outside the compiled
loop, so the same seed gives the same bits whatever the thread count.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass, field
from typing import Callable

import numba
import numpy as np
from numba import njit, prange

from harmonicvesicle.model import single_thread_blas
from harmonicvesicle.solvers.rk import DP_A as _DP_A, DP_B as _DP_B, DP_BHAT as _DP_BHAT, DP_C as _DP_C, new_step
from harmonicvesicle.model import (SpectralProblem, real_harmonics, flow_rates, hessian_diagonal, model_area_hessian_times,
                       model_drift, model_gradients, model_project, tension)


class Status(enum.IntEnum):
    """How a realisation's integration ended (the first field of its status row)."""

    OK = 0
    LEFT_SMALL_DEFORMATION = 1
    NON_FINITE = 2
    STEP_SIZE_UNDERFLOW = 3
    CONSTRAINT_FAILED = 4
    ENERGY_EXPANSION_INVALID = 5    # set by the run stage's energy monitor (harmonicvesicle.runtime.run), not by a stepper


OK, LEFT_SMALL_DEFORMATION, NON_FINITE, STEP_SIZE_UNDERFLOW, CONSTRAINT_FAILED, ENERGY_EXPANSION_INVALID = \
    (int(s) for s in Status)
STATUS_NAMES = {int(s): s.name.lower() for s in Status}


@dataclass(frozen=True)
class Stepper:
    """A registered time stepper: its properties and the function that advances an ensemble with it.

    ``advance(problem, U, *, t0, record_dt, n_records, flow, streams, status, max_deformation, step,
    rtol, atol) -> SolverResult`` advances the states U (n_realizations, n_modes) in place from t0
    through n_records records spaced record_dt; realisations whose status is not OK stay as they are.
    """

    name: str
    stochastic: bool
    adaptive: bool
    strong_order: float | None
    weak_order: float | None
    deterministic_order: int
    description: str
    advance: Callable = field(repr=False, compare=False, default=None)
    strong_order_additive: float | None = None   # without the constraint (additive noise)


STEPPERS: dict[str, Stepper] = {}


def register(st: Stepper) -> Stepper:
    STEPPERS[st.name] = st
    return st


def choose_stepper(noise: bool, q_max: int) -> str:
    """The stepper a scene runs with: the one place where it is chosen.

    With noise ``exp_heun`` (at equal accuracy far cheaper than ``exp_euler``: its deterministic
    error is second order; README, "default step"); noise free ``lawson_dp5`` up to q_max 7 and
    ``radau`` from q_max 8 on,
    where the off-diagonal couplings (l^4 growth of the cubic forces' Jacobian) make the explicit
    pair's stability limit, not its accuracy, set the step.
    """
    if noise:
        return "exp_heun"
    return "radau" if q_max >= 8 else "lawson_dp5"


DEFAULT_MAX_DEFORMATION = 0.8   # |r/r0 - 1| beyond which the shape is budding or pinching
AREA_TOL = 1e-14


@dataclass(frozen=True)
class FlowProtocol:
    """Piecewise-constant flow: segment start times (first 0) with strain rate and vorticity (1/t_kappa)."""

    starts: np.ndarray
    strain_rate: np.ndarray
    vorticity: np.ndarray

    @classmethod
    def constant(cls, strain_rate: float, vorticity: float) -> "FlowProtocol":
        return cls(np.array([0.0]), np.array([float(strain_rate)]), np.array([float(vorticity)]))

    @classmethod
    def segments(cls, durations, strain_rates, vorticities) -> "FlowProtocol":
        starts = np.concatenate([[0.0], np.cumsum(np.asarray(durations, dtype=float))[:-1]])
        return cls(starts, np.asarray(strain_rates, dtype=float), np.asarray(vorticities, dtype=float))


# ------------------------------------------------------------------ compiled steppers
@njit(cache=True)
def _flow_at(t, starts, ss, ws):
    k = 0
    for j in range(starts.shape[0]):
        if t >= starts[j] - 1e-12 * max(1.0, abs(t)):
            k = j
    return ss[k], ws[k]


@njit(cache=True)
def _shape_deviation(u, ygrid):
    """max over the directions of |sum u_i Y_i(x)|."""
    best = 0.0
    for p in range(ygrid.shape[0]):
        s = 0.0
        for i in range(u.shape[0]):
            s += u[i] * ygrid[p, i]
        if abs(s) > best:
            best = abs(s)
    return best


@njit(cache=True)
def _ou_factors(L, h):
    """The exact factors of du = L u dt + N dt + b dW over a step h: x = L h, e^x - 1, E = e^x,
    phi1 = (e^x - 1)/x and the Ornstein-Uhlenbeck variance per unit b^2, (e^{2x} - 1)/(2L)."""
    x = L * h
    if abs(x) < 1e-12:
        return x, x, 1.0 + x, 1.0 + 0.5 * x, h * (1.0 + x)
    em1 = math.expm1(x)
    return x, em1, em1 + 1.0, em1 / x, math.expm1(2.0 * x) / (2.0 * L)


@njit(cache=True)
def _phi2(x, em1):
    """phi2(x) = (e^x - 1 - x)/x^2 of the exponential Heun corrector (series near 0)."""
    return 0.5 + x / 6.0 if abs(x) < 1e-5 else (em1 - x) / (x * x)


@njit(cache=True)
def _exp_euler_step(u, h, s, w, strain_c, gamma, amp, thermal, correction, ito_full, heun, constrained, quad, ci, cc, qi, qc,
                    geo, ri, rc, si, sv, area_constant, area0, xi, work):
    """One exponential-Euler step in place; returns the tension acting in the step (the deterministic
    Lagrange multiplier plus the Ito part of the constraint force, sigma r0^2/kappa).

    constrained=False drops the tension, the projection and the correction (a linear test problem
    when the cubic tables are empty: additive noise, exact OU diagonal, explicit rotation)."""
    n = u.shape[0]
    ge = work[0]
    ga = work[1]
    f = work[2]
    v = work[3]
    hv = work[4]
    model_gradients(u, quad, ci, cc, qi, qc, geo, ge, ga)
    flow_rates(u, s, w, strain_c, ri, rc, si, sv, f)
    sig = tension(f, gamma, ge, ga) if constrained else 0.0
    g = 0.0
    fdet = work[5]
    for i in range(n):
        f[i] -= gamma[i] * (ge[i] + sig * ga[i])
        v[i] = gamma[i] * ga[i]
        g += ga[i] * v[i]
        fdet[i] = f[i]
    # tension of the exact diagonal: the deterministic tension plus the Ito part of the constraint
    # force, sigma_Ito = (kT/kappa) [sum_i Gamma_i H_ii - v.H v / g] / g (v = Gamma grad A,
    # g = grad A . v, H the area Hessian, its diagonal taken from the quadratic area): the normal
    # drift that keeps A constant against the noise (Ito's formula for dA = 0). Its diagonal part
    # sigma_Ito Gamma 2 A2 u is applied through the integrating factor, so the stiff modes relax at the
    # rate they actually see. The force of a tension acts along Gamma grad A, not along the gradient of
    # the quadratic area: with the cubic (quartic) area the difference,
    # -sigma_Ito Gamma (grad A - 2 A2 u), is added to N (ito_full). Without it the scheme carries a
    # tangential drift of order kT Gamma (grad A - grad A_quadratic) that no step refinement removes
    # (a bias of the sampled law of a few per cent at l >= 4, excess area 0.64, kappa = 25 kT). The
    # normal part is then fixed by the projection, so the limit is the projected scheme's.
    sig_ref = sig
    if constrained and thermal > 0.0 and g > 0.0:
        model_area_hessian_times(u, v, quad, ci, cc, qi, qc, geo, hv)
        vhv = 0.0
        tr = 0.0
        for i in range(n):
            vhv += v[i] * hv[i]
            tr += gamma[i] * 2.0 * quad[i, 1]
        sig_ref = sig + thermal * (tr - vhv / g) / g
        if ito_full:
            for i in range(n):
                f[i] -= (sig_ref - sig) * gamma[i] * (ga[i] - 2.0 * quad[i, 1] * u[i])
        if correction:
            for i in range(n):
                f[i] -= thermal * gamma[i] * hv[i] / g
    u0 = work[6]
    Lk = work[7]
    phi2 = work[10]
    for i in range(n):
        L = -gamma[i] * 2.0 * (quad[i, 0] + sig_ref * quad[i, 1])
        L_det = -gamma[i] * 2.0 * (quad[i, 0] + sig * quad[i, 1])
        x, em1, E, phi1, var = _ou_factors(L, h)
        N = f[i] - L_det * u[i]
        if heun:
            u0[i] = u[i]
            Lk[i] = L
            phi2[i] = _phi2(x, em1)
        u[i] = E * u[i] + phi1 * h * N + amp[i] * math.sqrt(var) * xi[i]
    if heun:
        # exponential Heun (Cox-Matthews ETD2) on the deterministic drift: the predictor above (with its
        # noise) and u += h phi2(hL) [D(a) - D(u_n) - L (a - u_n)], D = rates - Gamma (grad F + sigma grad A)
        # with sigma of the point itself; the Ito and correction terms stay at u_n (weak order 1)
        g2e = work[8]
        g2a = work[9]
        model_gradients(u, quad, ci, cc, qi, qc, geo, g2e, g2a)
        flow_rates(u, s, w, strain_c, ri, rc, si, sv, hv)
        sig2 = tension(hv, gamma, g2e, g2a) if constrained else 0.0
        for i in range(n):
            d2 = hv[i] - gamma[i] * (g2e[i] + sig2 * g2a[i])
            u[i] += h * phi2[i] * (d2 - fdet[i] - Lk[i] * (u[i] - u0[i]))
    if constrained and not _project_robust(u, v, quad, ci, cc, qi, qc, geo, area_constant, area0, ge, ga, hv):
        return math.nan
    return sig_ref


@njit(cache=True)
def _project_robust(u, v, quad, ci, cc, qi, qc, geo, area_constant, area0, ge, ga, dirv):
    """Project onto A = A0 along v; if that line misses the surface (a step too large for the
    shape), along Gamma grad A at the new point, then radially. False if all fail."""
    save = u.copy()
    res = model_project(u, v, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
    if abs(res) <= 1e-12 * area0:
        return True
    for i in range(u.shape[0]):
        u[i] = save[i]
    model_gradients(u, quad, ci, cc, qi, qc, geo, ge, ga)
    for i in range(u.shape[0]):
        dirv[i] = ga[i]
    res = model_project(u, dirv, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
    if abs(res) <= 1e-12 * area0:
        return True
    for i in range(u.shape[0]):
        u[i] = save[i]
    res = model_project(u, save, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
    return abs(res) <= 1e-12 * area0


@njit(cache=True)
def _exp_euler_run(u, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal, correction, ito_full,
                   heun,
                   constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant, area0, xi, ygrid, max_def,
                   rec_u, rec_sigma, status):
    """n_steps steps from time t0, recording every record_every-th state; status = [code, step, value]."""
    n = u.shape[0]
    work = np.empty((11, n))
    r = 0
    for k in range(n_steps):
        t = t0 + k * h
        s, w = _flow_at(t, starts, ss, ws)
        sig = _exp_euler_step(u, h, s, w, strain_c, gamma, amp, thermal, correction, ito_full, heun, constrained, quad,
                              ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant, area0, xi[k], work)
        finite = True
        for i in range(n):
            if not math.isfinite(u[i]):
                finite = False
        if not math.isfinite(sig) and finite:
            status[0] = CONSTRAINT_FAILED
            status[1] = k
            status[2] = math.nan
            return
        if not finite:
            status[0] = NON_FINITE
            status[1] = k
            status[2] = math.nan
            return
        if (k + 1) % record_every == 0:
            dev = _shape_deviation(u, ygrid)
            if dev > max_def:
                status[0] = LEFT_SMALL_DEFORMATION
                status[1] = k
                status[2] = dev
                return
            for i in range(n):
                rec_u[r, i] = u[i]
            rec_sigma[r] = sig
            r += 1
    status[0] = OK
    status[1] = n_steps
    status[2] = 0.0


@njit(parallel=True, cache=True)
def _exp_euler_ensemble(U, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal, correction, ito_full,
                        heun,
                        constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant, area0, XI, ygrid, max_def,
                        REC_U, REC_SIG, STATUS):
    for e in prange(U.shape[0]):
        if STATUS[e, 0] != OK:
            continue
        _exp_euler_run(U[e], t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal,
                       correction, ito_full, heun, constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant, area0,
                       XI[e], ygrid, max_def, REC_U[e], REC_SIG[e], STATUS[e])


# ------------------------------------------------------------------ batched ensembles (structure of arrays)
# The realisations of an ensemble are independent, so one pass over the coupling tables can serve a
# block of them: the state is laid out U[mode, realisation] with the realisations contiguous, and every
# table loop has an inner loop over the block that the compiler vectorises. Each realisation sees the
# same operations in the same order as in _exp_euler_step (no reassociation: same bits).

BATCH_MAX_BLOCK = 64       # realisations per block at most (wider blocks gain little and use one thread)
BATCH_MIN_ENSEMBLE = 8     # smaller ensembles take the single-realisation path


def batch_block(n_real: int, n_threads: int) -> int:
    """Realisations per block: the ensemble split evenly over the threads, a multiple of 8, 8 .. 64."""
    per_thread = -(-n_real // max(1, n_threads))
    return int(min(BATCH_MAX_BLOCK, max(8, -(-per_thread // 8) * 8)))


def output_ordered_tables(problem: SpectralProblem):
    """The cubic and quartic tables re-ordered by output mode, for the batched gradients and Hessian.

    A term c u_i u_j u_k adds c u_j u_k to component i, c u_i u_k to j and c u_i u_j to k. Listed per
    output mode (ptr[i] .. ptr[i+1] the entries of mode i, each with its partner indices and its energy
    and area coefficients), the inner loop over a block of realisations only reads the state and
    accumulates in registers. Entries keep the order (term, slot) of the flat tables, so every output
    receives its contributions in the same order as in :func:`spectral.gradients`: the same bits.
    Returns (gradient tables, area-Hessian tables); the Hessian's leave out terms without area part.
    """
    n = problem.n_modes

    def order(index, coef, keep):
        index, coef = index[keep], coef[keep]
        order_ = index.shape[1]
        out = index.reshape(-1)
        partners = np.stack([np.delete(index, s_, axis=1) for s_ in range(order_)], axis=1).reshape(-1, order_ - 1)
        c = np.repeat(coef, order_, axis=0)
        perm = np.argsort(out, kind="stable")
        ptr = np.concatenate([[0], np.cumsum(np.bincount(out, minlength=n))]).astype(np.int64)
        return ptr, np.ascontiguousarray(partners[perm]), np.ascontiguousarray(c[perm])

    ci, cc, qi, qc = problem.cubic_index, problem.cubic_coef, problem.quartic_index, problem.quartic_coef
    every3, every4 = np.ones(len(ci), bool), np.ones(len(qi), bool)
    grad = order(ci, cc, every3) + order(qi, qc, every4)
    hess = order(ci, cc[:, 1], cc[:, 1] != 0.0) + order(qi, qc[:, 1], qc[:, 1] != 0.0)
    return grad, hess


@njit(cache=True)
def _gradients_b(u, quad, p3, i3, c3, p4, i4, c4, ge, ga, nb, acc_e, acc_a):
    for i in range(u.shape[0]):
        a = 2.0 * quad[i, 0]
        b = 2.0 * quad[i, 1]
        for e in range(nb):
            acc_e[e] = a * u[i, e]
            acc_a[e] = b * u[i, e]
        for q in range(p3[i], p3[i + 1]):
            x = i3[q, 0]
            y = i3[q, 1]
            c0 = c3[q, 0]
            c1 = c3[q, 1]
            for e in range(nb):
                prod = u[x, e] * u[y, e]
                acc_e[e] += c0 * prod
                acc_a[e] += c1 * prod
        for q in range(p4[i], p4[i + 1]):
            x = i4[q, 0]
            y = i4[q, 1]
            z = i4[q, 2]
            c0 = c4[q, 0]
            c1 = c4[q, 1]
            for e in range(nb):
                prod = u[x, e] * u[y, e] * u[z, e]
                acc_e[e] += c0 * prod
                acc_a[e] += c1 * prod
        for e in range(nb):
            ge[i, e] = acc_e[e]
            ga[i, e] = acc_a[e]


@njit(cache=True)
def _area_hessian_times_b(u, v, quad, p3, i3, c3, p4, i4, c4, out, nb, acc):
    for i in range(u.shape[0]):
        b = 2.0 * quad[i, 1]
        for e in range(nb):
            acc[e] = b * v[i, e]
        for q in range(p3[i], p3[i + 1]):
            x = i3[q, 0]
            y = i3[q, 1]
            c = c3[q]
            for e in range(nb):
                acc[e] += c * (v[x, e] * u[y, e] + u[x, e] * v[y, e])
        for q in range(p4[i], p4[i + 1]):
            x = i4[q, 0]
            y = i4[q, 1]
            z = i4[q, 2]
            c = c4[q]
            for e in range(nb):
                acc[e] += c * (v[x, e] * u[y, e] * u[z, e] + u[x, e] * v[y, e] * u[z, e] + u[x, e] * u[y, e] * v[z, e])
        for e in range(nb):
            out[i, e] = acc[e]


@njit(cache=True)
def _area_along_b(u, v, quad, ci, cc, qi, qc, area_constant, coef, nb):
    """coef[p, e]: A(u_e + mu v_e) = sum_p coef[p, e] mu^p, as area_along, for a block."""
    for p in range(5):
        for e in range(nb):
            coef[p, e] = 0.0
    for e in range(nb):
        coef[0, e] = area_constant
    for i in range(u.shape[0]):
        q = quad[i, 1]
        for e in range(nb):
            coef[0, e] += q * u[i, e] * u[i, e]
            coef[1, e] += 2.0 * q * u[i, e] * v[i, e]
            coef[2, e] += q * v[i, e] * v[i, e]
    for t in range(ci.shape[0]):
        c = cc[t, 1]
        if c == 0.0:
            continue
        i = ci[t, 0]
        j = ci[t, 1]
        k = ci[t, 2]
        for e in range(nb):
            ui, uj, uk, vi, vj, vk = u[i, e], u[j, e], u[k, e], v[i, e], v[j, e], v[k, e]
            coef[0, e] += c * ui * uj * uk
            coef[1, e] += c * (vi * uj * uk + ui * vj * uk + ui * uj * vk)
            coef[2, e] += c * (ui * vj * vk + vi * uj * vk + vi * vj * uk)
            coef[3, e] += c * vi * vj * vk
    for t in range(qi.shape[0]):
        c = qc[t, 1]
        if c == 0.0:
            continue
        for e in range(nb):
            a0, a1, a2, a3 = u[qi[t, 0], e], u[qi[t, 1], e], u[qi[t, 2], e], u[qi[t, 3], e]
            b0, b1, b2, b3 = v[qi[t, 0], e], v[qi[t, 1], e], v[qi[t, 2], e], v[qi[t, 3], e]
            p01_0, p01_1, p01_2 = a0 * a1, a0 * b1 + b0 * a1, b0 * b1
            p23_0, p23_1, p23_2 = a2 * a3, a2 * b3 + b2 * a3, b2 * b3
            coef[0, e] += c * p01_0 * p23_0
            coef[1, e] += c * (p01_0 * p23_1 + p01_1 * p23_0)
            coef[2, e] += c * (p01_0 * p23_2 + p01_1 * p23_1 + p01_2 * p23_0)
            coef[3, e] += c * (p01_1 * p23_2 + p01_2 * p23_1)
            coef[4, e] += c * p01_2 * p23_2


@njit(cache=True)
def _flow_rates_b(u, c, w, ri, rc, si, sv, out, nb):
    """flow_rates for a block: rotation w R u plus the strain forcing c e (c = s times c(lambda))."""
    for i in range(u.shape[0]):
        for e in range(nb):
            out[i, e] = 0.0
    for q in range(ri.shape[0]):
        a = ri[q, 0]
        b = ri[q, 1]
        wr = w * rc[q]
        for e in range(nb):
            out[a, e] += wr * u[b, e]
    for q in range(si.shape[0]):
        for e in range(nb):
            out[si[q], e] += c * sv[q]


@njit(cache=True)
def _tension_b(rates, gamma, ge, ga, constrained, out, nb):
    """spectral.tension per realisation of a block (0 where unconstrained or at the sphere)."""
    for e in range(nb):
        out[e] = 0.0
        if constrained:
            num = 0.0
            den = 0.0
            for i in range(rates.shape[0]):
                num += ga[i, e] * (rates[i, e] - gamma[i] * ge[i, e])
                den += gamma[i] * ga[i, e] * ga[i, e]
            out[e] = 0.0 if den == 0.0 else num / den


@njit(cache=True)
def _shape_deviation_b(u, ygrid, nb, acc, best):
    """best[e] = max over the directions of |sum_i u[i, e] Y_i(x)| (the same sums as _shape_deviation)."""
    for e in range(nb):
        best[e] = 0.0
    for p in range(ygrid.shape[0]):
        for e in range(nb):
            acc[e] = 0.0
        for i in range(u.shape[0]):
            y = ygrid[p, i]
            for e in range(nb):
                acc[e] += u[i, e] * y
        for e in range(nb):
            if abs(acc[e]) > best[e]:
                best[e] = abs(acc[e])


@njit(cache=True)
def _newton_on_polynomial(coef, e, area0, tol):
    """The root nearest 0 of A(mu) = area0 (as project_to_area); returns (mu, residual)."""
    mu = 0.0
    res = coef[0, e] - area0
    for _ in range(50):
        res = (((coef[4, e] * mu + coef[3, e]) * mu + coef[2, e]) * mu + coef[1, e]) * mu + coef[0, e] - area0
        if abs(res) <= tol * area0:
            break
        d = ((4.0 * coef[4, e] * mu + 3.0 * coef[3, e]) * mu + 2.0 * coef[2, e]) * mu + coef[1, e]
        if d == 0.0 or not math.isfinite(d):
            break
        mu -= res / d
    return mu, res


@njit(cache=True)
def _exp_euler_block(U, e0, nb, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal,
                     correction, ito_full, heun, constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant,
                     area0, XI, ygrid, max_def, REC_U, REC_SIG, STATUS, gp3, gi3, gc3, gp4, gi4, gc4, hp3, hi3, hc3, hp4, hi4,
                     hc4):
    """_exp_euler_run for the realisations e0 .. e0 + nb - 1 together (structure of arrays)."""
    n = U.shape[1]
    u = np.empty((n, nb))
    ge = np.empty((n, nb))
    ga = np.empty((n, nb))
    f = np.empty((n, nb))
    v = np.empty((n, nb))
    hv = np.empty((n, nb))
    pre = np.empty((n, nb))
    coef = np.empty((5, nb))
    fdet = np.empty((n, nb))
    u0 = np.empty((n, nb)) if heun else fdet
    Lk = np.empty((n, nb)) if heun else fdet
    phi2 = np.empty((n, nb)) if heun else fdet
    acc1 = np.empty(nb)
    acc2 = np.empty(nb)
    sig = np.empty(nb)
    sig_ref = np.empty(nb)
    g = np.empty(nb)
    active = np.zeros(nb, dtype=np.bool_)
    col = np.empty(n)
    vcol = np.empty(n)
    w1 = np.empty(n)
    w2 = np.empty(n)
    w3 = np.empty(n)
    for e in range(nb):
        active[e] = STATUS[e0 + e, 0] == OK
        for i in range(n):
            u[i, e] = U[e0 + e, i]
    tr = 0.0
    for i in range(n):
        tr += gamma[i] * 2.0 * quad[i, 1]
    r = 0
    for k in range(n_steps):
        t = t0 + k * h
        s, w = _flow_at(t, starts, ss, ws)
        _gradients_b(u, quad, gp3, gi3, gc3, gp4, gi4, gc4, ge, ga, nb, acc1, acc2)
        _flow_rates_b(u, s * strain_c, w, ri, rc, si, sv, f, nb)
        for e in range(nb):
            g[e] = 0.0
        _tension_b(f, gamma, ge, ga, constrained, sig, nb)
        for i in range(n):
            for e in range(nb):
                f[i, e] -= gamma[i] * (ge[i, e] + sig[e] * ga[i, e])
                v[i, e] = gamma[i] * ga[i, e]
                fdet[i, e] = f[i, e]
        for e in range(nb):
            acc = 0.0
            for i in range(n):
                acc += ga[i, e] * v[i, e]
            g[e] = acc
            sig_ref[e] = sig[e]
        if constrained and thermal > 0.0:
            _area_hessian_times_b(u, v, quad, hp3, hi3, hc3, hp4, hi4, hc4, hv, nb, acc1)
            for e in range(nb):
                if g[e] > 0.0:
                    vhv = 0.0
                    for i in range(n):
                        vhv += v[i, e] * hv[i, e]
                    sig_ref[e] = sig[e] + thermal * (tr - vhv / g[e]) / g[e]
            for i in range(n):
                for e in range(nb):
                    if g[e] > 0.0:
                        if ito_full:
                            f[i, e] -= (sig_ref[e] - sig[e]) * gamma[i] * (ga[i, e] - 2.0 * quad[i, 1] * u[i, e])
                        if correction:
                            f[i, e] -= thermal * gamma[i] * hv[i, e] / g[e]
        for i in range(n):
            for e in range(nb):
                L = -gamma[i] * 2.0 * (quad[i, 0] + sig_ref[e] * quad[i, 1])
                L_det = -gamma[i] * 2.0 * (quad[i, 0] + sig[e] * quad[i, 1])
                x, em1, E, phi1, var = _ou_factors(L, h)
                N = f[i, e] - L_det * u[i, e]
                if heun:
                    u0[i, e] = u[i, e]
                    Lk[i, e] = L
                    phi2[i, e] = _phi2(x, em1)
                u[i, e] = E * u[i, e] + phi1 * h * N + amp[i] * math.sqrt(var) * XI[e0 + e, k, i]
        if heun:            # as in _exp_euler_step: the exponential Heun corrector of the deterministic drift
            _gradients_b(u, quad, gp3, gi3, gc3, gp4, gi4, gc4, ge, ga, nb, acc1, acc2)
            _flow_rates_b(u, s * strain_c, w, ri, rc, si, sv, hv, nb)
            _tension_b(hv, gamma, ge, ga, constrained, acc1, nb)
            for i in range(n):
                for e in range(nb):
                    d2 = hv[i, e] - gamma[i] * (ge[i, e] + acc1[e] * ga[i, e])
                    u[i, e] += h * phi2[i, e] * (d2 - fdet[i, e] - Lk[i, e] * (u[i, e] - u0[i, e]))
        okc = True
        if constrained:
            for i in range(n):
                for e in range(nb):
                    pre[i, e] = u[i, e]
            _area_along_b(u, v, quad, ci, cc, qi, qc, area_constant, coef, nb)
            for e in range(nb):
                if not active[e]:
                    continue
                mu, res = _newton_on_polynomial(coef, e, area0, AREA_TOL)
                if abs(res) <= 1e-12 * area0:
                    for i in range(n):
                        u[i, e] = u[i, e] + mu * v[i, e]
                else:              # the line misses the surface: the single-realisation fallbacks
                    for i in range(n):
                        col[i] = pre[i, e]
                        vcol[i] = v[i, e]
                    okc = _project_robust(col, vcol, quad, ci, cc, qi, qc, geo, area_constant, area0, w1, w2, w3)
                    for i in range(n):
                        u[i, e] = col[i]
                    if not okc:
                        sig_ref[e] = math.nan
        record = (k + 1) % record_every == 0
        if record:
            _shape_deviation_b(u, ygrid, nb, acc1, acc2)
        for e in range(nb):
            if not active[e]:
                continue
            finite = True
            for i in range(n):
                if not math.isfinite(u[i, e]):
                    finite = False
            st = STATUS[e0 + e]
            code = OK
            value = math.nan
            if not math.isfinite(sig_ref[e]) and finite:
                code = CONSTRAINT_FAILED
            elif not finite:
                code = NON_FINITE
            elif record:
                dev = acc2[e]
                if dev > max_def:
                    code = LEFT_SMALL_DEFORMATION
                    value = dev
            if code != OK:
                st[0] = code
                st[1] = k
                st[2] = value
                active[e] = False
                for i in range(n):
                    U[e0 + e, i] = u[i, e]
                continue
            if record:
                for i in range(n):
                    REC_U[e0 + e, r, i] = u[i, e]
                REC_SIG[e0 + e, r] = sig_ref[e]
        if record:
            r += 1
        any_active = False
        for e in range(nb):
            any_active = any_active or active[e]
        if not any_active:
            return
    for e in range(nb):
        if active[e]:
            STATUS[e0 + e, 0] = OK
            STATUS[e0 + e, 1] = n_steps
            STATUS[e0 + e, 2] = 0.0
            for i in range(n):
                U[e0 + e, i] = u[i, e]


@njit(parallel=True, cache=True)
def _exp_euler_ensemble_batched(U, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal,
                                correction, ito_full, heun, constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv,
                                area_constant, area0, XI, ygrid, max_def, REC_U, REC_SIG, STATUS, block, gp3, gi3, gc3, gp4, gi4, gc4,
                                hp3, hi3, hc3, hp4, hi4, hc4):
    n_real = U.shape[0]
    n_blocks = (n_real + block - 1) // block
    for b in prange(n_blocks):
        e0 = b * block
        nb = min(block, n_real - e0)
        _exp_euler_block(U, e0, nb, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal,
                         correction, ito_full, heun, constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant,
                         area0, XI, ygrid, max_def, REC_U, REC_SIG, STATUS, gp3, gi3, gc3, gp4, gi4, gc4, hp3, hi3, hc3, hp4,
                         hi4, hc4)


@njit(cache=True)
def _nonlinear(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, Ldiag, out):
    """N(u) = f(u) - L u for the frozen diagonal L."""
    model_drift(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, out)
    for i in range(u.shape[0]):
        out[i] -= Ldiag[i] * u[i]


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
            status[0] = STEP_SIZE_UNDERFLOW
            status[1] = steps
            status[2] = t
            return
        # the next stop: an output time or a change of the flow
        t_stop = t_out[j]
        for q in range(starts.shape[0]):
            if starts[q] > t * (1.0 + 1e-15) and starts[q] < t_stop:
                t_stop = starts[q]
        hh = min(h, t_stop - t)
        s, w = _flow_at(t, starts, ss, ws)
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
        enorm = math.sqrt(enorm / n)
        if not math.isfinite(enorm):
            h = hh * 0.2
            rejected += 1
            if h < 1e-14 * max(1.0, abs(t)):
                status[0] = NON_FINITE
                status[1] = steps
                status[2] = t
                return
            continue
        if enorm > 1.0:
            h = new_step(hh, enorm, 1.0)
            rejected += 1
            if h < 1e-14 * max(1.0, abs(t)):
                status[0] = STEP_SIZE_UNDERFLOW
                status[1] = steps
                status[2] = t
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
            status[0] = LEFT_SMALL_DEFORMATION if math.isfinite(dev) else NON_FINITE
            status[1] = steps
            status[2] = t
            counters[0] = steps
            counters[1] = rejected
            return
        h = new_step(hh, enorm, 5.0)
        while j < t_out.shape[0] and t_out[j] <= t:
            for i in range(n):
                rec_u[j, i] = u[i]
            s2, w2 = _flow_at(t, starts, ss, ws)
            rec_sigma[j] = model_drift(u, s2, w2, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, f)
            j += 1
    status[0] = OK
    status[1] = steps
    status[2] = t
    counters[0] = steps
    counters[1] = rejected


# ------------------------------------------------------------------ drivers
def direction_grid(n_points: int = 642) -> np.ndarray:
    """Nearly uniform directions on the sphere (Fibonacci lattice), as (theta, phi)."""
    k = np.arange(n_points) + 0.5
    theta = np.arccos(1 - 2 * k / n_points)
    phi = math.pi * (1 + 5 ** 0.5) * k
    return theta, np.mod(phi, 2 * math.pi)


@functools.lru_cache(maxsize=16)
def _monitor_harmonics(modes_key: tuple) -> np.ndarray:
    theta, phi = direction_grid()
    out = np.ascontiguousarray(real_harmonics(np.array(modes_key, dtype=np.int64).reshape(-1, 2), theta, phi))
    out.setflags(write=False)
    return out


def monitor_harmonics(modes: np.ndarray) -> np.ndarray:
    """The harmonics of the validity monitor's directions, (n_directions, n_modes); computed once per truncation."""
    return _monitor_harmonics(tuple(int(x) for x in np.asarray(modes).ravel()))


@dataclass
class SolverResult:
    """What every stepper returns: records of an ensemble and how each realisation's run went.

    ``u[realization, record, mode]`` and ``sigma[realization, record]`` (NaN where a realisation had
    stopped), ``status[realization] = (code, step, value)`` with code a :class:`Status`, one message
    per stopped realisation, the stepper's name, its (initial) step, and per realisation the steps
    taken and the drift evaluations made.
    """

    t: np.ndarray
    u: np.ndarray
    sigma: np.ndarray
    status: np.ndarray
    stepper: str
    step: float
    messages: list = field(default_factory=list)
    n_steps: np.ndarray | None = None
    n_evals: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return bool(np.all(self.status[:, 0] == OK))

    @property
    def codes(self) -> list[Status]:
        return [Status(int(c)) for c in self.status[:, 0]]

    @property
    def message(self) -> str:
        return "; ".join(self.messages) if self.messages else "all realisations ran to the end"

    def n_valid(self, realization: int) -> int:
        """Number of records before the realisation stopped (all of them if it did not)."""
        return int(np.sum(np.all(np.isfinite(self.u[realization]), axis=-1)))


EnsembleResult = SolverResult      # the name used before the result type was shared by every stepper


def realization_streams(seed: int, n: int) -> list[np.random.Generator]:
    """One independent generator per realisation (SeedSequence(seed).spawn(n))."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def _one_blas_thread_if_exact(fn):
    """Run ``fn(problem, ...)`` with single-threaded BLAS when the problem has exact geometry."""
    @functools.wraps(fn)
    def wrapper(problem, *args, **kw):
        if not problem.exact:
            return fn(problem, *args, **kw)
        with single_thread_blas():
            return fn(problem, *args, **kw)
    return wrapper


@_one_blas_thread_if_exact
def simulate_ensemble(problem: SpectralProblem, u0: np.ndarray, *, t_end: float, step: float,
                      record_every: int = 1, flow: FlowProtocol | None = None, seed: int = 0,
                      streams: list | None = None, correction: bool = True, ito_tension: str = "full",
                      max_deformation: float = DEFAULT_MAX_DEFORMATION, chunk_steps: int = 4096,
                      noise: np.ndarray | None = None, constrained: bool = True,
                      t0: float = 0.0, initial_status: np.ndarray | None = None,
                      batched: bool | None = None, block_size: int | None = None,
                      scheme: str = "exp_euler") -> SolverResult:
    """Fixed-step stochastic integration (``exp_euler``) of an ensemble.

    u0: (n_realizations, n_modes) initial states (projected onto the constraint first).
    Times in t_kappa, starting at t0 (the flow protocol's clock). ``initial_status`` (n_real, 3):
    realisations whose code is not OK are not advanced (continuing a run in chunks). ``noise`` (optional,
    (n_real, n_steps, n_modes)) replaces the
    generated standard normals, for convergence studies on common Brownian paths. ``ito_tension``:
    "full" applies the Ito part of the tension along Gamma grad A (the correct law); "quadratic" along
    the quadratic area's gradient only, as the scheme did before (kept to measure that bias).
    ``batched``: advance blocks of realisations together (structure of arrays, one pass over the
    tables per block; ``block_size`` realisations, default :func:`batch_block`); None chooses it for
    ensembles of at least BATCH_MIN_ENSEMBLE. Both paths give the same bits for the same streams.
    """
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"step = {step!r} must be a finite number > 0")
    if ito_tension not in ("full", "quadratic"):
        raise ValueError(f"ito_tension = {ito_tension!r}; allowed: full, quadratic (the scheme before the fix)")
    ito_full = ito_tension == "full"
    if scheme not in ("exp_euler", "exp_heun"):
        raise ValueError(f"scheme = {scheme!r}; allowed: exp_euler, exp_heun")
    if problem.second_order:
        raise ValueError("the stochastic schemes exp_euler/exp_heun take the leading-order (diagonal) mobility; "
                         "with second-order hydrodynamics use integrate_deterministic (lawson_dp5 or radau)")
    heun = scheme == "exp_heun"
    if record_every < 1:
        raise ValueError(f"record_every = {record_every!r} must be an integer >= 1")
    flow = flow or FlowProtocol.constant(0.0, 0.0)
    U = np.array(np.atleast_2d(u0), dtype=np.float64, copy=True)
    n_real, n = U.shape
    if n != problem.n_modes:
        raise ValueError(f"u0 has {n} modes; the truncation has {problem.n_modes}")
    tabs = problem.tables() + (problem.geometry,)
    for e in range(n_real if constrained else 0):
        g = np.empty(n)
        ge = np.empty(n)
        model_gradients(U[e], *tabs, ge, g)
        model_project(U[e], problem.gamma * g, *tabs, problem.area_constant, problem.area0, AREA_TOL)
    n_steps = int(round(t_end / step))
    if abs(n_steps * step - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"t_end = {t_end} is not a whole number of steps of {step}")
    n_rec = n_steps // record_every
    REC_U = np.full((n_real, n_rec, n), np.nan)     # records a stopped realisation never reached stay NaN
    REC_S = np.full((n_real, n_rec), np.nan)
    # realisations that stopped in an earlier call stay stopped (their records stay NaN)
    STATUS = np.zeros((n_real, 3)) if initial_status is None else np.array(initial_status, dtype=float, copy=True)
    amp = np.sqrt(2.0 * problem.thermal * problem.gamma)
    ygrid = monitor_harmonics(problem.modes)
    if streams is None:
        streams = realization_streams(seed, n_real)
    chunk = max(record_every, (chunk_steps // record_every) * record_every)
    use_batch = n_real >= BATCH_MIN_ENSEMBLE if batched is None else bool(batched)
    if problem.exact:
        use_batch = False      # the batched tables are the expansion's; exact geometry takes the single path
    ordered = output_ordered_tables(problem) if use_batch else None
    block = batch_block(n_real, numba.get_num_threads()) if block_size is None else int(block_size)
    done = 0
    while done < n_steps:
        k = min(chunk, n_steps - done)
        if noise is not None:
            XI = np.ascontiguousarray(noise[:, done:done + k, :])
        elif problem.thermal > 0:
            XI = np.stack([g.standard_normal((k, n)) for g in streams])
        else:
            XI = np.zeros((n_real, k, n))
        r0, r1 = done // record_every, (done + k) // record_every
        sub_u = np.full((n_real, r1 - r0, n), np.nan)
        sub_s = np.full((n_real, r1 - r0), np.nan)
        running = STATUS[:, 0] == OK
        args = (U, t0 + done * step, step, k, record_every, flow.starts, flow.strain_rate, flow.vorticity,
                problem.strain_coefficient, problem.gamma, amp, problem.thermal, correction, ito_full, constrained,
                *tabs, *problem.flow_tables(), problem.area_constant, problem.area0, XI, ygrid, max_deformation, sub_u,
                sub_s, STATUS)
        args = args[:14] + (heun,) + args[14:]
        if use_batch:
            _exp_euler_ensemble_batched(*args, block, *ordered[0], *ordered[1])
        else:
            _exp_euler_ensemble(*args)
        REC_U[:, r0:r1] = sub_u
        REC_S[:, r0:r1] = sub_s
        stopped_now = running & (STATUS[:, 0] != OK)
        STATUS[stopped_now, 1] += done         # global step index of the stop
        done += k
        STATUS[STATUS[:, 0] == OK, 1] = done   # steps taken so far by the running realisations
        if np.all(STATUS[:, 0] != OK):
            break
    t = t0 + step * record_every * (np.arange(n_rec) + 1)
    msgs = [status_message(STATUS[e], step, max_deformation, e, t0) for e in range(n_real)]
    taken = STATUS[:, 1].copy()
    return SolverResult(t, REC_U, REC_S, STATUS, scheme, step, [m for m in msgs if m], n_steps=taken,
                        n_evals=taken * (2 if heun else 1))


def status_message(st, step, max_deformation, realization=0, t0=0.0) -> str:
    code = int(st[0])
    if code == OK:
        return ""
    t = t0 + (st[1] + 1) * step
    if code == LEFT_SMALL_DEFORMATION:
        return (f"realization {realization} stopped at t = {t:.6g} t_kappa: the shape left the small-deformation "
                f"regime (max |r/r0 - 1| = {st[2]:.3g} > max_deformation = {max_deformation:g}; "
                f"budding or pinching is beyond this model)")
    if code == NON_FINITE:
        return f"realization {realization} stopped at t = {t:.6g} t_kappa: the state became non-finite"
    if code == ENERGY_EXPANSION_INVALID:     # st[1] is the time itself (the monitor works on samples, not steps)
        return (f"realization {realization} stopped at t = {st[1]:.6g} t_kappa: the expanded energy differs from "
                f"the exact one (at equal true area) by {st[2]:.3g} kT, beyond run.max_energy_error_kT (the expansion is not valid for "
                f"this shape; raise model.energy_order or use model.energy = 'exact')")
    if code == CONSTRAINT_FAILED:
        return (f"realization {realization} stopped at t = {t:.6g} t_kappa: no projection onto the area "
                f"constraint exists (the step {step:g} is too large for this excess area and temperature; "
                f"see max_stable_step)")
    return f"realization {realization} stopped at step {int(st[1])}: {STATUS_NAMES.get(code, code)}"


@njit(cache=True)
def drift_jacobian(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, J):
    """Jacobian of the deterministic drift (with the tension's own dependence on u), central differences."""
    n = u.shape[0]
    a = np.empty(n)
    b = np.empty(n)
    x = u.copy()
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(u[i]))
    eps = 1e-7 * max(1.0, scale)
    for j in range(n):
        x[j] = u[j] + eps
        model_drift(x, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, a)
        x[j] = u[j] - eps
        model_drift(x, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, b)
        x[j] = u[j]
        for i in range(n):
            J[i, j] = (a[i] - b[i]) / (2.0 * eps)


def _integrate_radau(problem, u, t_out, flow, rtol, atol, max_deformation, ygrid, t0=0.0):
    """scipy Radau IIA per flow segment with dense output; outputs and segment ends projected on the area."""
    from scipy.integrate import solve_ivp

    n = problem.n_modes
    tabs = problem.tables() + (problem.geometry,)
    ftabs = problem.flow_tables()
    rec_u = np.full((t_out.size, n), np.nan)
    rec_s = np.full(t_out.size, np.nan)
    status = np.zeros(3)
    nfev = 0
    steps = 0
    ge = np.empty(n)
    ga = np.empty(n)
    out = np.empty(n)

    def project(y):
        y = np.array(y, dtype=np.float64)
        model_gradients(y, *tabs, ge, ga)
        model_project(y, problem.gamma * ga, *tabs, problem.area_constant, problem.area0, AREA_TOL)
        return y

    starts = list(flow.starts) + [math.inf]
    t_end = float(t_out[-1])
    t = float(t0)
    for k in range(len(flow.starts)):
        if t > t_end:
            break
        if starts[k + 1] <= t:         # segments that ended before t0
            continue
        seg_end = min(starts[k + 1], t_end)
        args = (float(flow.strain_rate[k]), float(flow.vorticity[k]), problem.strain_coefficient,
                problem.gamma, *tabs, *ftabs, problem.hydro)
        last = seg_end == t_end
        sel = np.nonzero((t_out >= t) & ((t_out <= seg_end) if last else (t_out < seg_end)))[0]
        if seg_end > t:
            def f(_t, x):
                o = np.empty(n)
                model_drift(np.ascontiguousarray(x), *args, o)
                return o

            def jac(_t, x):
                J = np.empty((n, n))
                drift_jacobian(np.ascontiguousarray(x), *args, J)
                return J
            sol = solve_ivp(f, (t, seg_end), u, method="Radau", jac=jac, rtol=rtol, atol=atol, dense_output=True)
            nfev += int(sol.nfev)
            steps += int(sol.t.size - 1)
            if not sol.success:
                status[0] = NON_FINITE
                status[2] = t
                return rec_u, rec_s, status, (steps, nfev)
            states = [project(sol.sol(t_out[j])) for j in sel]
            u = project(sol.y[:, -1])
        else:
            states = [u.copy() for _ in sel]
        for j, y in zip(sel, states):
            rec_u[j] = y
            rec_s[j] = model_drift(y, *args, out)
            if _shape_deviation(y, ygrid) > max_deformation:
                status[0] = LEFT_SMALL_DEFORMATION
                status[2] = t_out[j]
                return rec_u, rec_s, status, (steps, nfev)
        t = seg_end
        if last:
            break
    status[0] = OK
    status[1] = steps
    status[2] = t
    return rec_u, rec_s, status, (steps, nfev)


@_one_blas_thread_if_exact
def integrate_deterministic(problem: SpectralProblem, u0: np.ndarray, t_out: np.ndarray, *,
                            flow: FlowProtocol | None = None, rtol: float = 1e-8, atol: float = 1e-12,
                            max_steps: int = 10_000_000, max_deformation: float = DEFAULT_MAX_DEFORMATION,
                            method: str = "lawson_dp5", t0: float = 0.0) -> SolverResult:
    """Adaptive integration of one noise-free trajectory; states at the times t_out.

    method: ``lawson_dp5`` (compiled; exact stiff diagonal) or ``radau`` (scipy's implicit Radau IIA
    with a compiled drift and Jacobian; for stiff off-diagonal couplings). The state u0 is taken at
    time t0 (the flow protocol's clock; t_out >= t0). Returns a :class:`SolverResult` with one
    realisation: ``u[0]`` (len(t_out), n), ``sigma[0]``, ``status[0]`` = (code, steps, t), the steps
    taken and the drift evaluations (for ``lawson_dp5`` 7 per attempted step; for ``radau`` scipy's
    count).
    """
    if method not in ("lawson_dp5", "radau"):
        raise ValueError(f"method = {method!r}; allowed: lawson_dp5, radau")
    flow = flow or FlowProtocol.constant(0.0, 0.0)
    u = np.array(u0, dtype=np.float64, copy=True)
    t_out = np.ascontiguousarray(t_out, dtype=np.float64)
    tabs = problem.tables() + (problem.geometry,)
    ge = np.empty(u.size)
    g = np.empty(u.size)
    model_gradients(u, *tabs, ge, g)
    model_project(u, problem.gamma * g, *tabs, problem.area_constant, problem.area0, AREA_TOL)
    ygrid = monitor_harmonics(problem.modes)
    if method == "radau":
        rec_u, rec_s, status, (steps, evals) = _integrate_radau(problem, u, t_out, flow, rtol, atol,
                                                                max_deformation, ygrid, t0)
    else:
        rec_u = np.full((t_out.size, u.size), np.nan)
        rec_s = np.full(t_out.size, np.nan)
        status = np.zeros(3)
        counters = np.zeros(2, dtype=np.int64)
        h0 = 1e-3 * (t_out[-1] - min(t_out[0], 0.0) if t_out.size else 1.0) or 1e-6
        _lawson_run(u, t0, t_out, flow.starts, flow.strain_rate, flow.vorticity, problem.strain_coefficient,
                    problem.gamma, *tabs, *problem.flow_tables(), problem.hydro, problem.area_constant, problem.area0,
                    rtol, atol, h0, max_steps, ygrid, max_deformation, rec_u, rec_s, status, counters)
        steps, evals = int(counters[0]), 7 * int(counters[0] + counters[1])
    msg = _deterministic_message(status, max_deformation)
    return SolverResult(t_out, rec_u[None], rec_s[None], status[None], method, math.nan, [msg] if msg else [],
                        n_steps=np.array([steps]), n_evals=np.array([evals]))


def _deterministic_message(st, max_deformation) -> str:
    code = int(st[0])
    if code == OK:
        return ""
    if code == LEFT_SMALL_DEFORMATION:
        return (f"stopped at t = {st[2]:.6g} t_kappa: the shape left the small-deformation regime "
                f"(max_deformation = {max_deformation:g}; budding or pinching is beyond this model)")
    return f"stopped at t = {st[2]:.6g} t_kappa: {STATUS_NAMES.get(code, code)}"


@njit(cache=True)
def explicit_rates(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, out):
    """The part of the deterministic drift that exp_euler treats explicitly: f(u) - L(sigma(u)) u."""
    sig = model_drift(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, out)
    for i in range(u.shape[0]):
        out[i] += gamma[i] * 2.0 * (quad[i, 0] + sig * quad[i, 1]) * u[i]


def explicit_spectral_radius(problem: SpectralProblem, strain_rate: float, vorticity: float,
                             u: np.ndarray) -> float:
    """Spectral radius of the Jacobian of :func:`explicit_rates` at u (central differences)."""
    n = problem.n_modes
    J = np.empty((n, n))
    a = np.empty(n)
    b = np.empty(n)
    args = (strain_rate, vorticity, problem.strain_coefficient, problem.gamma, *problem.tables(), problem.geometry,
            *problem.flow_tables(), problem.hydro)
    eps = 1e-7 * max(1.0, float(np.max(np.abs(u))))
    for j in range(n):
        up = u.copy()
        um = u.copy()
        up[j] += eps
        um[j] -= eps
        explicit_rates(up, *args, a)
        explicit_rates(um, *args, b)
        J[:, j] = (a - b) / (2 * eps)
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def max_stable_step(problem: SpectralProblem, strain_rate: float = 0.0, vorticity: float = 0.0,
                    u: np.ndarray | None = None, area_fraction: float = 0.5, safety: float = 0.5) -> float:
    """Largest step of ``exp_euler`` for this problem and flow (units t_kappa).

    Two limits: (i) the noise of one step must not carry the state far off the constraint
    surface: the mean area it adds, h (kT/kappa) sum_i Gamma_i (l-1)(l+2) min(1, 1/(|L_i| h))
    (a mode that relaxes within the step adds at most its equilibrium share), must stay below
    ``area_fraction`` times the excess area, so that the projection always exists; (ii) the
    explicitly treated part of the drift (flow, cubic and quartic forces, the tension's
    non-diagonal part) must be resolved: h <= safety / rho, rho the spectral radius of its
    Jacobian at the state u (default: the prolate on the constraint; in strong flows pass a
    state of the attractor, whose larger deformation makes the cubic couplings stiffer).
    """
    from harmonicvesicle.model import sphere_state

    l = problem.degrees.astype(float)
    rate = problem.gamma * (l - 1) * (l + 2) * (l * (l + 1) - 6.0)
    w = problem.gamma * (l - 1) * (l + 2)
    dA = problem.area0 - problem.area_constant

    def area_added(h):
        return problem.thermal * float(np.sum(w * np.minimum(h, 1.0 / np.maximum(rate, 1e-300))))

    h_noise = math.inf
    if problem.thermal > 0:
        lo, hi = 1e-12, 1e6
        if area_added(hi) > area_fraction * dA:
            for _ in range(200):
                mid = math.sqrt(lo * hi)
                if area_added(mid) > area_fraction * dA:
                    hi = mid
                else:
                    lo = mid
            h_noise = lo
    if u is None:
        u = sphere_state(problem)
    rho = explicit_spectral_radius(problem, strain_rate, vorticity, np.asarray(u, dtype=float))
    h_drift = safety / rho if rho > 0 else math.inf
    return min(h_noise, h_drift)


# ------------------------------------------------------------------ the registry
def _advance_stochastic(scheme):
    def advance(problem, U, *, t0, record_dt, n_records, flow, streams, status, max_deformation, step,
                rtol=None, atol=None) -> SolverResult:
        every = int(round(record_dt / step))
        r = simulate_ensemble(problem, U, t_end=n_records * every * step, step=step, record_every=every, flow=flow,
                              streams=streams, max_deformation=max_deformation, t0=t0, initial_status=status,
                              scheme=scheme)
        last = r.u[:, -1]
        U[:] = np.where(np.isfinite(last), last, U)
        return r
    return advance


def _advance_deterministic(method):
    def advance(problem, U, *, t0, record_dt, n_records, flow, streams, status, max_deformation, step=None,
                rtol=1e-8, atol=1e-12) -> SolverResult:
        n_real, n = U.shape
        t_out = t0 + record_dt * (np.arange(n_records) + 1)
        rec_u = np.full((n_real, n_records, n), np.nan)
        rec_s = np.full((n_real, n_records), np.nan)
        st = np.array(status, dtype=float, copy=True)
        steps = np.zeros(n_real, dtype=np.int64)
        evals = np.zeros(n_real, dtype=np.int64)
        msgs = []
        for e in range(n_real):
            if st[e, 0] != OK:
                continue
            r = integrate_deterministic(problem, U[e], np.concatenate([[t0], t_out]), flow=flow, rtol=rtol,
                                        atol=atol, max_deformation=max_deformation, method=method, t0=t0)
            rec_u[e], rec_s[e] = r.u[0, 1:], r.sigma[0, 1:]
            st[e], steps[e], evals[e] = r.status[0], r.n_steps[0], r.n_evals[0]
            msgs += [f"realization {e} {m}" for m in r.messages]
            if np.all(np.isfinite(r.u[0, -1])):
                U[e] = r.u[0, -1]
        return SolverResult(t_out, rec_u, rec_s, st, method, math.nan, msgs, n_steps=steps, n_evals=evals)
    return advance


register(Stepper("exp_euler", True, False, 0.5, 1.0, 1,
                 "exponential Euler, exact OU increments of the stiff diagonal, projection on the area, "
                 "correction drift for the fixed-area law; strong order 1 on unconstrained problems with "
                 "additive noise", advance=_advance_stochastic("exp_euler"), strong_order_additive=1.0))
register(Stepper("exp_heun", True, False, 0.5, 1.0, 2,
                 "exponential Heun (ETD2): exp_euler's predictor with its exact OU increment, then the "
                 "second-order corrector h phi2(hL) [D(a) - D(u) - L (a - u)] of the deterministic drift; "
                 "projection on the area, correction drift; deterministic order 2",
                 advance=_advance_stochastic("exp_heun"), strong_order_additive=1.0))
register(Stepper("lawson_dp5", False, True, None, None, 5,
                 "integrating-factor Dormand-Prince 5(4) with the stiff diagonal exact, projection on the area",
                 advance=_advance_deterministic("lawson_dp5")))
register(Stepper("radau", False, True, None, None, 5,
                 "implicit Radau IIA (scipy) on the compiled drift with a compiled Jacobian: L-stable, for "
                 "truncations whose off-diagonal couplings are stiff too (high q_max, strong flow)",
                 advance=_advance_deterministic("radau")))
