"""Solvers stage: the stepper registry and the steppers (exponential, Lawson, Radau, RK). Imports model only."""

from harmonicvesicle.solvers.integrators import (ENERGY_EXPANSION_INVALID, FlowProtocol, OK, STEPPERS, Status,
                                                 choose_stepper,
                                                 integrate_deterministic,
                                                 max_stable_step, realization_streams, status_message)
from harmonicvesicle.solvers.rk import (A21, A31, A32, A41, A42, A43, A51, A52, A53, A54, A61, A62, A63, A64, A65,
                                        A71, A73, A74, A75, A76, C2, C3, C4, C5, D1, D3, D4, D5, D6, D7, E1, E3, E4,
                                        E5, E6, E7, new_step)

__all__ = ['A21', 'A31', 'A32', 'A41', 'A42', 'A43', 'A51', 'A52', 'A53', 'A54', 'A61', 'A62', 'A63', 'A64', 'A65',
           'A71', 'A73', 'A74', 'A75', 'A76', 'C2', 'C3', 'C4', 'C5', 'D1', 'D3', 'D4', 'D5', 'D6', 'D7', 'E1', 'E3',
           'E4', 'E5', 'E6', 'E7', 'ENERGY_EXPANSION_INVALID', 'FlowProtocol', 'OK', 'STEPPERS', 'Status',
           'choose_stepper', 'integrate_deterministic', 'max_stable_step', 'new_step', 'realization_streams',
           'status_message']
