"""Solvers stage: the stepper registry and the steppers (exponential, Lawson, Radau, RK). Imports model only.

Modules (each one's docstring says what it owns and what it may import):
registry (Stepper, STEPPERS, choose_stepper, Status codes and messages, SolverResult), flow (FlowProtocol),
core (validity monitor, robust projection), exponential (exp_euler / exp_heun, one realisation at a time),
second_order_noise (exp_euler / exp_heun with the shape-dependent mobility M(u) of second-order hydrodynamics),
batched (the same, blocks of realisations), ensemble (simulate_ensemble, realization_streams), lawson
(lawson_dp5), radau, deterministic (integrate_deterministic), stability (max_stable_step), steppers (the
registered entries of STEPPERS), rk (the Dormand-Prince tableau and step controller).
"""

from harmonicvesicle.solvers.core import DEFAULT_MAX_DEFORMATION, monitor_harmonics
from harmonicvesicle.solvers.batched import batch_block
from harmonicvesicle.solvers.deterministic import integrate_deterministic
from harmonicvesicle.solvers.ensemble import realization_streams, simulate_ensemble
from harmonicvesicle.solvers.flow import FlowProtocol
from harmonicvesicle.solvers.radau import drift_jacobian
from harmonicvesicle.solvers.registry import (CONSTRAINT_FAILED, ENERGY_EXPANSION_INVALID, LEFT_SMALL_DEFORMATION,
                                              MOBILITY_NOT_POSITIVE, NON_FINITE, OK, STATUS_NAMES, STEP_SIZE_UNDERFLOW, STEPPERS, SolverResult,
                                              Status, Stepper, choose_stepper, register, status_message)
from harmonicvesicle.solvers.rk import (A21, A31, A32, A41, A42, A43, A51, A52, A53, A54, A61, A62, A63, A64, A65,
                                        A71, A73, A74, A75, A76, C2, C3, C4, C5, D1, D3, D4, D5, D6, D7, E1, E3, E4,
                                        E5, E6, E7, new_step)
from harmonicvesicle.solvers.stability import max_stable_step
from harmonicvesicle.solvers import steppers  # noqa: F401  (importing it registers the entries of STEPPERS)

__all__ = ['A21', 'A31', 'A32', 'A41', 'A42', 'A43', 'A51', 'A52', 'A53', 'A54', 'A61', 'A62', 'A63', 'A64', 'A65',
           'A71', 'A73', 'A74', 'A75', 'A76', 'C2', 'C3', 'C4', 'C5', 'CONSTRAINT_FAILED', 'D1', 'D3', 'D4', 'D5',
           'D6', 'D7', 'DEFAULT_MAX_DEFORMATION', 'E1', 'E3', 'E4', 'E5', 'E6', 'E7', 'ENERGY_EXPANSION_INVALID',
           'FlowProtocol', 'monitor_harmonics', 'LEFT_SMALL_DEFORMATION', 'MOBILITY_NOT_POSITIVE', 'NON_FINITE', 'OK', 'STATUS_NAMES', 'STEPPERS', 'STEP_SIZE_UNDERFLOW',
           'SolverResult', 'Status', 'Stepper', 'batch_block', 'choose_stepper', 'drift_jacobian', 'register',
           'integrate_deterministic', 'max_stable_step', 'new_step', 'realization_streams', 'simulate_ensemble',
           'status_message']
