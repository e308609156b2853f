"""The flow protocol: piecewise-constant strain rate and vorticity, and its compiled look-up.

Stage: solvers. Owns :class:`FlowProtocol` and ``_flow_at`` (the segment acting at a time, used in the
compiled loops of every stepper). May import: numpy and numba only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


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


@njit(cache=True)
def _flow_at(t, starts, ss, ws):
    k = 0
    for j in range(starts.shape[0]):
        if t >= starts[j] - 1e-12 * max(1.0, abs(t)):
            k = j
    return ss[k], ws[k]
