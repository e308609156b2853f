"""The registered steppers: each one's declared properties (stochastic, adaptive, orders) and the adapter
from :attr:`Stepper.advance` to its driver. Importing this module fills ``STEPPERS`` (the package does).

Stage: solvers. Integrators for the spectral model, registered by name with their declared orders:
``exp_euler`` and ``exp_heun`` (stochastic, fixed step; :mod:`~harmonicvesicle.solvers.exponential`,
driver :func:`~harmonicvesicle.solvers.ensemble.simulate_ensemble`), ``lawson_dp5`` and ``radau``
(deterministic, adaptive; :mod:`~harmonicvesicle.solvers.lawson`, :mod:`~harmonicvesicle.solvers.radau`,
driver :func:`~harmonicvesicle.solvers.deterministic.integrate_deterministic`).
May import: the registry, ensemble and deterministic modules, numpy.
"""

from __future__ import annotations

import math

import numpy as np

from harmonicvesicle.solvers.deterministic import integrate_deterministic
from harmonicvesicle.solvers.ensemble import simulate_ensemble
from harmonicvesicle.solvers.registry import OK, SolverResult, Stepper, register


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
