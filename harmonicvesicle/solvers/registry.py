"""The stepper registry, the status codes and the one result type (the model of scipy.integrate._ivp's
METHODS and OdeResult, and of Dedalus' registered timesteppers with their properties).

Stage: solvers. Owns the :class:`Stepper` record (a stepper's declared properties and its ``advance``),
the ``STEPPERS`` registry (its entries are registered by :mod:`harmonicvesicle.solvers.steppers`, which
the package imports), :func:`choose_stepper`, the :class:`Status` codes with their messages, and
:class:`SolverResult`, what every stepper returns. Input of a stepper: a
:class:`~harmonicvesicle.model.spectral.SpectralProblem` (tables and numbers; no spherical harmonics), a
piecewise-constant flow protocol, initial states and random streams. Output: recorded states, tensions
and a status per realisation.

May import: the standard library and numpy only (no other module of harmonicvesicle).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


class Status(enum.IntEnum):
    """How a realisation's integration ended (the first field of its status row)."""

    OK = 0
    LEFT_SMALL_DEFORMATION = 1
    NON_FINITE = 2
    STEP_SIZE_UNDERFLOW = 3
    CONSTRAINT_FAILED = 4
    ENERGY_EXPANSION_INVALID = 5    # set by the run stage's energy monitor (harmonicvesicle.runtime.run), not by a stepper
    MOBILITY_NOT_POSITIVE = 6       # second-order noise: M(u) = Gamma + M1(u) not positive definite (the mobility monitor)


OK, LEFT_SMALL_DEFORMATION, NON_FINITE, STEP_SIZE_UNDERFLOW, CONSTRAINT_FAILED, ENERGY_EXPANSION_INVALID, \
    MOBILITY_NOT_POSITIVE = (int(s) for s in Status)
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


def choose_stepper(noise: bool, q_max: int, hydrodynamics: str = "leading") -> str:
    """The stepper a scene runs with: the one place where it is chosen.

    With noise ``exp_heun`` (at equal accuracy far cheaper than ``exp_euler``: its deterministic
    error is second order; README, "default step"); noise free ``lawson_dp5`` up to q_max 7 and
    ``radau`` from q_max 8 on,
    where the off-diagonal couplings (l^4 growth of the cubic forces' Jacobian) make the explicit
    pair's stability limit, not its accuracy, set the step. Exact hydrodynamics (noise free):
    ``boundary_integral`` (registered by harmonicvesicle.stokes.stepper).
    """
    if hydrodynamics == "exact":
        return "boundary_integral"
    if noise:
        return "exp_heun"
    return "radau" if q_max >= 8 else "lawson_dp5"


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


def status_message(st, step, max_deformation, realization=0, t0=0.0, *, absolute: bool = False,
                   t_unit_s: float | None = None, energy_order: int | None = None) -> str:
    """A realisation's status row in words. The row's time is a step index counted from ``t0`` as the steppers
    write it, or (``absolute``, and always for the energy monitor's rows) the time itself, in t_kappa; with
    ``t_unit_s`` (t_kappa in s) it is given in seconds. ``energy_order``: the run's (no advice to raise it
    beyond 4)."""
    code = int(st[0])
    if code == OK:
        return ""
    t = st[1] if (absolute or code == ENERGY_EXPANSION_INVALID) else t0 + (st[1] + 1) * step
    when = f"t = {t * t_unit_s:.6g} s" if t_unit_s else f"t = {t:.6g} t_kappa"
    step_text = f"{step * t_unit_s:.4g} s" if t_unit_s else f"{step:g} t_kappa"
    if code == LEFT_SMALL_DEFORMATION:
        return (f"realization {realization} stopped at {when}: the shape left the small-deformation "
                f"regime (max |r/r0 - 1| = {st[2]:.3g} > max_deformation = {max_deformation:g}; "
                f"budding or pinching is beyond this model)")
    if code == NON_FINITE:
        return f"realization {realization} stopped at {when}: the state became non-finite"
    if code == ENERGY_EXPANSION_INVALID:
        advice = ("use model.energy = 'exact'" if energy_order is not None and energy_order >= 4 else
                  "raise model.energy_order or use model.energy = 'exact'")
        return (f"realization {realization} stopped at {when}: the expanded energy differs from "
                f"the exact one (at equal true area) by {st[2]:.3g} kT, beyond run.max_energy_error_kT (the "
                f"expansion is not valid for this shape; {advice})")
    if code == MOBILITY_NOT_POSITIVE:
        return (f"realization {realization} stopped at {when}: the second-order mobility Gamma + M1(u) is not "
                f"positive definite for this shape (smallest eigenvalue of Gamma^-1/2 M Gamma^-1/2 = {st[2]:.3g}; "
                f"the O(f) hydrodynamics is not valid here: lower the excess area or the temperature, or use "
                f"model.hydrodynamics = 'leading')")
    if code == CONSTRAINT_FAILED:
        return (f"realization {realization} stopped at {when}: no projection onto the area "
                f"constraint exists (the step {step_text} is too large for this excess area and temperature; "
                f"see max_stable_step)")
    return f"realization {realization} stopped at {when}: {STATUS_NAMES.get(code, code)}"


def _deterministic_message(st, max_deformation) -> str:
    code = int(st[0])
    if code == OK:
        return ""
    if code == LEFT_SMALL_DEFORMATION:
        return (f"stopped at t = {st[2]:.6g} t_kappa: the shape left the small-deformation regime "
                f"(max_deformation = {max_deformation:g}; budding or pinching is beyond this model)")
    return f"stopped at t = {st[2]:.6g} t_kappa: {STATUS_NAMES.get(code, code)}"
