"""The driver of the noise-free steppers: :func:`integrate_deterministic` (``lawson_dp5`` or ``radau``).

Stage: solvers. May import: harmonicvesicle.model (through the package), the registry, flow, core,
lawson and radau modules.
"""

from __future__ import annotations

import math

import numpy as np

from harmonicvesicle.model import SpectralProblem, model_gradients, model_project
from harmonicvesicle.solvers.core import AREA_TOL, DEFAULT_MAX_DEFORMATION, _one_blas_thread_if_exact, monitor_harmonics
from harmonicvesicle.solvers.flow import FlowProtocol
from harmonicvesicle.solvers.lawson import _lawson_run
from harmonicvesicle.solvers.radau import _integrate_radau
from harmonicvesicle.solvers.registry import SolverResult, _deterministic_message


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
    tabs = problem.tables + (problem.geometry,)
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
                    problem.gamma, *tabs, *problem.flow_tables, problem.hydro, problem.area_constant, problem.area0,
                    rtol, atol, h0, max_steps, ygrid, max_deformation, rec_u, rec_s, status, counters)
        steps, evals = int(counters[0]), 7 * int(counters[0] + counters[1])
    msg = _deterministic_message(status, max_deformation)
    return SolverResult(t_out, rec_u[None], rec_s[None], status[None], method, math.nan, [msg] if msg else [],
                        n_steps=np.array([steps]), n_evals=np.array([evals]))
