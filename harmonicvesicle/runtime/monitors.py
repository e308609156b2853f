"""The monitors of a running simulation: the energy monitor of expanded runs and its records.

Stage: runtime. Reads the plan's :class:`EnergyMonitor` and a chunk's states; never the scene.
May import model and solvers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harmonicvesicle.model import exact_evaluate, functional, single_thread_blas
from harmonicvesicle.solvers import ENERGY_EXPANSION_INVALID, OK, status_message

EXTRA_RECORDS = (
    ("energy_expansion_error", "1", "error of the expanded Helfrich energy at equal true area, in units of kT",
     "(F_expanded - F_exact) + sigma (A_expanded - A_exact) of the recorded shape in units of kT, sigma the "
     "recorded tension: the expansion's energy error plus the energy its area error is worth (to first order, "
     "dF/dA = -sigma on the constraint); the energy monitor's quantity"),
    ("area_expansion_error", "1", "expanded minus exact membrane area of the recorded shape, over r0^2",
     "the constrained area is the model's own (exact geometry: the exact one; expanded: the polynomial's)"),
    ("step_halvings", "1", "how often the realisation's step was halved after a failed integration",
     "a realisation whose integration failed in a chunk was started again from the chunk's start at half its "
     "step (the segment's step / 2^n at this record); 0: the segment's step"),
)


@dataclass(frozen=True)
class EnergyMonitor:
    """The energy monitor of a run: exact-geometry tables (the problem's own when its energy is exact), the
    bending rigidity in kT, the bound on |energy_expansion_error| and the action ("stop", "warn"; "none" for
    exact-geometry runs, whose energy is exact)."""

    geometry: tuple
    kappa_kT: float
    bound_kT: float
    action: str
    energy_order: int = 3
    t_kappa_s: float | None = None      # for the messages, in seconds


def expansion_errors(problem, monitor: EnergyMonitor, u: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The energy monitor's quantities of recorded states u (n_real, k, n_modes) with tensions sigma (n_real, k):
    E = (F_expanded - F_exact) + sigma (A_expanded - A_exact) in kT and A_expanded - A_exact over r0^2;
    NaN where a state is not finite. The exact side on the monitor's grid.

    Why the area term: an expanded run holds its polynomial area at A0, so its shapes have the true area
    A_exact = A0 - (A_expanded - A_exact); on the constraint dF/dA = -sigma, so the exact energy at the true
    area A0 differs from F_exact(u) by sigma (A_expanded - A_exact) to first order. E is therefore the error
    of the expanded energy against the exact energy on the same true area, the quantity the ground states
    of the validity map compare (at Delta = 0.05 the area term is almost all of it)."""
    with single_thread_blas():
        return _expansion_errors(problem, monitor, u, sigma)


def _expansion_errors(P, monitor, u, sigma):
    tabs = P.tables
    geo = monitor.geometry
    de = np.full(u.shape[:2], np.nan)
    da = np.full(u.shape[:2], np.nan)
    dummy = np.empty(0)
    for e in range(u.shape[0]):
        for j in range(u.shape[1]):
            x = u[e, j]
            if not np.all(np.isfinite(x)):
                continue
            a, f, _ = exact_evaluate(np.ascontiguousarray(x), geo, 0, dummy, dummy)
            da[e, j] = functional(x, *tabs, 1, P.area_constant) - a
            de[e, j] = (functional(x, *tabs, 0, P.energy_constant) - f + sigma[e, j] * da[e, j]) * monitor.kappa_kT
    return de, da


def apply_energy_monitor(monitor: EnergyMonitor, u: np.ndarray, sigma: np.ndarray, t0: float, sample_dt: float,
                         max_deformation: float,
                         status: np.ndarray, de: np.ndarray, warned: set | None = None) -> list[str]:
    """The energy monitor on a chunk: with the expanded energy, a realisation whose |energy_expansion_error|
    (:func:`expansion_errors`) exceeds the bound at a sample stops there (action "stop": that record and the
    later ones become NaN, status ENERGY_EXPANSION_INVALID with the time and the value) or is reported (action
    "warn", once per realisation). Returns the messages. Exact-geometry runs are not monitored (their
    energy is exact; the expansion's error is recorded as a diagnostic)."""
    if monitor.action == "none":
        return []
    msgs = []
    for e in range(de.shape[0]):
        bad = np.nonzero(np.abs(de[e]) > monitor.bound_kT)[0]
        if bad.size == 0 or status[e, 0] != OK or (warned is not None and e in warned):
            continue
        j = int(bad[0])
        t_j = t0 + sample_dt * (j + 1)
        row = np.array([ENERGY_EXPANSION_INVALID, t_j, abs(de[e, j])])
        msg = status_message(row, sample_dt, max_deformation, e, t_unit_s=monitor.t_kappa_s,
                             energy_order=monitor.energy_order)
        if monitor.action == "warn":
            msg = msg.replace("stopped at", "exceeded the energy bound at") + "; it goes on (energy_error_action = 'warn')"
            if warned is not None:
                warned.add(e)
        msgs.append(msg)
        if monitor.action == "stop":
            status[e] = row
            u[e, j:] = np.nan
            sigma[e, j:] = np.nan
            de[e, j:] = np.nan
    return msgs
