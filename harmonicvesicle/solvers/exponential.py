"""The exponential steppers ``exp_euler`` and ``exp_heun``, one realisation at a time.

Stage: solvers. Owns the exact factors of the stiff diagonal (``_ou_factors``, ``_phi2``), the compiled
step (``_exp_euler_step``), its loop over the steps (``_exp_euler_run``) and the parallel loop over an
ensemble (``_exp_euler_ensemble``). The driver is :func:`harmonicvesicle.solvers.ensemble.simulate_ensemble`;
the batched path (blocks of realisations) is :mod:`harmonicvesicle.solvers.batched`.
May import: harmonicvesicle.model (through the package), the registry, flow and core modules.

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

``exp_heun`` (stochastic, fixed step; deterministic order 2)
    exp_euler's predictor with its exact OU increment, then the exponential Heun (ETD2) corrector of the
    deterministic drift (see ``_exp_euler_step``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from harmonicvesicle.model import (flow_rates, model_area_hessian_times, model_gradients, model_gradients_hessian,
                                  tension)
from harmonicvesicle.solvers.core import _project_robust, _shape_deviation
from harmonicvesicle.solvers.flow import _flow_at
from harmonicvesicle.solvers.registry import CONSTRAINT_FAILED, LEFT_SMALL_DEFORMATION, NON_FINITE, OK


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
    fused = constrained and thermal > 0.0 and geo[0].shape[1] > 0
    if fused:           # exact geometry: the gradients and H (Gamma grad A) in one evaluation (the jet shared)
        model_gradients_hessian(u, gamma, geo, ge, ga, hv)
    else:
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
        if not fused:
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
