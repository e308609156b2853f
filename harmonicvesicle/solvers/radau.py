"""The ``radau`` stepper: scipy's implicit Radau IIA on the compiled drift with a compiled Jacobian.

Stage: solvers. Owns ``drift_jacobian`` (compiled central differences of the drift) and
``_integrate_radau`` (one trajectory, per flow segment, with dense output; outputs and segment ends
projected on the area). The driver is :func:`harmonicvesicle.solvers.deterministic.integrate_deterministic`.
May import: harmonicvesicle.model (through the package), scipy, the registry and core modules.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harmonicvesicle.model import model_drift, model_gradients, model_project
from harmonicvesicle.solvers.core import AREA_TOL, _shape_deviation
from harmonicvesicle.solvers.registry import LEFT_SMALL_DEFORMATION, NON_FINITE, OK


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
    tabs = problem.tables + (problem.geometry,)
    ftabs = problem.flow_tables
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
