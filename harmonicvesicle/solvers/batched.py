"""The batched path of ``exp_euler`` / ``exp_heun``: blocks of realisations advanced together
(structure of arrays).

Stage: solvers. Owns the block size rule (:func:`batch_block`), the coupling tables ordered by output
mode (:func:`output_ordered_tables`), the block versions of the model's compiled pieces (gradients, area
Hessian, area along a line, flow rates, tension, shape deviation, the Newton solve of the projection) and
the block stepper (``_exp_euler_block``, ``_exp_euler_ensemble_batched``). Each realisation sees the same
operations in the same order as in :mod:`harmonicvesicle.solvers.exponential` (the same bits).
The three table passes are either these table-driven loops or, per truncation, the generated straight-line
passes of :mod:`harmonicvesicle.solvers.block_kernels` (first-class cfuncs handed to the stepper; same bits).
May import: harmonicvesicle.model (through the package), the registry, flow, core, exponential and
block_kernels modules.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from harmonicvesicle.model import SpectralProblem
from harmonicvesicle.solvers.block_kernels import data_pointer
from harmonicvesicle.solvers.core import AREA_TOL, _project_robust
from harmonicvesicle.solvers.exponential import _ou_factors, _phi2
from harmonicvesicle.solvers.flow import _flow_at
from harmonicvesicle.solvers.registry import CONSTRAINT_FAILED, LEFT_SMALL_DEFORMATION, NON_FINITE, OK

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
def _gradients_any(u, quad, p3, i3, c3, p4, i4, c4, ge, ga, nb, acc_e, acc_a, passes, generated):
    """The block's gradients by the generated pass (solvers.block_kernels) or the table-driven one: same bits."""
    if generated:
        passes[0](data_pointer(u), data_pointer(ge), data_pointer(ga), nb)
    else:
        _gradients_b(u, quad, p3, i3, c3, p4, i4, c4, ge, ga, nb, acc_e, acc_a)


# The block stepper, phase by phase (each helper holds the loops of one phase of _exp_euler_block, unchanged:
# the same operations in the same order, so the same bits as when they were one function).
@njit(cache=True)
def _block_drift(u, s, w, strain_c, gamma, quad, ri, rc, si, sv, constrained, gp3, gi3, gc3, gp4, gi4, gc4, ge, ga,
                 f, v, fdet, sig, sig_ref, g, nb, acc1, acc2, passes, generated):
    """The step's start: gradients, rates, tension sig, drift f (kept in fdet), v = Gamma grad A, g = grad A . v."""
    n = u.shape[0]
    _gradients_any(u, quad, gp3, gi3, gc3, gp4, gi4, gc4, ge, ga, nb, acc1, acc2, passes, generated)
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


@njit(cache=True)
def _block_ito(u, v, ga, f, hv, gamma, quad, hp3, hi3, hc3, hp4, hi4, hc4, sig, sig_ref, g, tr, thermal, ito_full,
               correction, nb, acc1, passes, generated):
    """The Ito part of the tension (sig_ref) and, in f, its force along Gamma grad A and the correction drift."""
    n = u.shape[0]
    if generated:
        passes[1](data_pointer(u), data_pointer(v), data_pointer(hv), nb)
    else:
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


@njit(cache=True)
def _block_exponential(u, f, gamma, quad, amp, sig, sig_ref, h, XI, e0, k, heun, u0, Lk, phi2, nb):
    """The exact diagonal with its OU increment (exp_euler, and exp_heun's predictor)."""
    n = u.shape[0]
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


@njit(cache=True)
def _block_heun_corrector(u, s, w, strain_c, gamma, quad, ri, rc, si, sv, constrained, gp3, gi3, gc3, gp4, gi4, gc4,
                          ge, ga, hv, fdet, u0, Lk, phi2, h, nb, acc1, acc2, passes, generated):
    """As in _exp_euler_step: the exponential Heun corrector of the deterministic drift."""
    n = u.shape[0]
    _gradients_any(u, quad, gp3, gi3, gc3, gp4, gi4, gc4, ge, ga, nb, acc1, acc2, passes, generated)
    _flow_rates_b(u, s * strain_c, w, ri, rc, si, sv, hv, nb)
    _tension_b(hv, gamma, ge, ga, constrained, acc1, nb)
    for i in range(n):
        for e in range(nb):
            d2 = hv[i, e] - gamma[i] * (ge[i, e] + acc1[e] * ga[i, e])
            u[i, e] += h * phi2[i, e] * (d2 - fdet[i, e] - Lk[i, e] * (u[i, e] - u0[i, e]))


@njit(cache=True)
def _block_project(u, v, pre, coef, quad, ci, cc, qi, qc, geo, area_constant, area0, active, sig_ref, col, vcol, w1,
                   w2, w3, nb, passes, generated):
    """Projection onto A = A0 along v per running realisation; sig_ref NaN where no projection exists."""
    n = u.shape[0]
    for i in range(n):
        for e in range(nb):
            pre[i, e] = u[i, e]
    if generated:
        passes[2](data_pointer(u), data_pointer(v), data_pointer(coef), nb, area_constant)
    else:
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


@njit(cache=True)
def _block_check_and_record(U, u, e0, k, r, record, max_def, dev, sig_ref, active, STATUS, REC_U, REC_SIG, nb):
    """Per running realisation: stop it (failed constraint, non-finite state, validity monitor at a record;
    its state written back) or record it. Returns whether any realisation of the block still runs."""
    n = u.shape[0]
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
            if dev[e] > max_def:
                code = LEFT_SMALL_DEFORMATION
                value = dev[e]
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
    any_active = False
    for e in range(nb):
        any_active = any_active or active[e]
    return any_active


@njit(cache=True)
def _exp_euler_block(U, e0, nb, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal,
                     correction, ito_full, heun, constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant,
                     area0, XI, ygrid, max_def, REC_U, REC_SIG, STATUS, gp3, gi3, gc3, gp4, gi4, gc4, hp3, hi3, hc3, hp4, hi4,
                     hc4, passes, generated):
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
        _block_drift(u, s, w, strain_c, gamma, quad, ri, rc, si, sv, constrained, gp3, gi3, gc3, gp4, gi4, gc4, ge, ga,
                     f, v, fdet, sig, sig_ref, g, nb, acc1, acc2, passes, generated)
        if constrained and thermal > 0.0:
            _block_ito(u, v, ga, f, hv, gamma, quad, hp3, hi3, hc3, hp4, hi4, hc4, sig, sig_ref, g, tr, thermal,
                       ito_full, correction, nb, acc1, passes, generated)
        _block_exponential(u, f, gamma, quad, amp, sig, sig_ref, h, XI, e0, k, heun, u0, Lk, phi2, nb)
        if heun:            # as in _exp_euler_step: the exponential Heun corrector of the deterministic drift
            _block_heun_corrector(u, s, w, strain_c, gamma, quad, ri, rc, si, sv, constrained, gp3, gi3, gc3, gp4, gi4,
                                  gc4, ge, ga, hv, fdet, u0, Lk, phi2, h, nb, acc1, acc2, passes, generated)
        if constrained:
            _block_project(u, v, pre, coef, quad, ci, cc, qi, qc, geo, area_constant, area0, active, sig_ref, col,
                           vcol, w1, w2, w3, nb, passes, generated)
        record = (k + 1) % record_every == 0
        if record:
            _shape_deviation_b(u, ygrid, nb, acc1, acc2)
        any_active = _block_check_and_record(U, u, e0, k, r, record, max_def, acc2, sig_ref, active, STATUS, REC_U,
                                             REC_SIG, nb)
        if record:
            r += 1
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
                                hp3, hi3, hc3, hp4, hi4, hc4, passes, generated):
    """The ensemble in blocks over the threads. ``passes``: the three generated table passes
    (solvers.block_kernels, first-class cfuncs) used where ``generated``, else the table-driven ones."""
    n_real = U.shape[0]
    n_blocks = (n_real + block - 1) // block
    for b in prange(n_blocks):
        e0 = b * block
        nb = min(block, n_real - e0)
        _exp_euler_block(U, e0, nb, t0, h, n_steps, record_every, starts, ss, ws, strain_c, gamma, amp, thermal,
                         correction, ito_full, heun, constrained, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, area_constant,
                         area0, XI, ygrid, max_def, REC_U, REC_SIG, STATUS, gp3, gi3, gc3, gp4, gi4, gc4, hp3, hi3, hc3, hp4,
                         hi4, hc4, passes, generated)
