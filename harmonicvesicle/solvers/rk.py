"""The Runge-Kutta core shared by the reduced-model and the spectral integrators.

Stage: numerics, below both integrators. Dormand and Prince's 5(4) pair (J. Comp.
Appl. Math. 6, 19, 1980) with Hairer's dense-output coefficients and the
standard step-size controller. The reduced models use the tableau directly
(explicit stages, projection onto the unit sphere); the spectral model's Lawson
scheme uses the same tableau with the stiff diagonal integrated exactly
(``e^{(c_a - c_b) h L}`` factors between the stages).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# nodes, stage matrix (row a: coefficients of K_0 .. K_{a-1}), 5th-order weights (row 7 of A: FSAL)
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
A71, A73, A74, A75, A76 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# error weights b - b_hat (b_hat the embedded 4th-order weights, DP_BHAT below)
E1, E3, E4, E5, E6, E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                          22.0 / 525.0, -1.0 / 40.0)
# Hairer's continuous extension (4th order)
D1, D3, D4, D5, D6, D7 = (-12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0,
                          -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                          -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0)

# the same tableau as arrays (stage loops of the Lawson scheme)
DP_C = np.array([0.0, C2, C3, C4, C5, 1.0, 1.0])
DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [A21, 0.0, 0.0, 0.0, 0.0, 0.0],
    [A31, A32, 0.0, 0.0, 0.0, 0.0],
    [A41, A42, A43, 0.0, 0.0, 0.0],
    [A51, A52, A53, A54, 0.0, 0.0],
    [A61, A62, A63, A64, A65, 0.0],
    [A71, 0.0, A73, A74, A75, A76],
])
DP_B = np.array([A71, 0.0, A73, A74, A75, A76, 0.0])
DP_BHAT = np.array([5179.0 / 57600.0, 0.0, 7571.0 / 16695.0, 393.0 / 640.0, -92097.0 / 339200.0, 187.0 / 2100.0,
                    1.0 / 40.0])     # = DP_B - E to round-off


@njit(cache=True)
def new_step(h, err, max_growth):
    """The standard controller for a 5(4) pair: h (0.9 err^(-1/5)), clipped to [h/5, max_growth h]."""
    if err == 0.0:
        return h * max_growth
    return h * min(max_growth, max(0.2, 0.9 * err ** -0.2))
