"""Checks shared by the tests of emitted kernels (energy orders 3 and 4)."""

import numpy as np
from scipy.integrate import solve_ivp

KAPPA, ETA, R0 = 25 * 4.1e-21, 1.1e-3, 10e-6     # J, Pa s, m


def assert_drift_conserves_area(kernel):
    """With the generated tension dA/dt = grad A . du/dt = 0 to round-off (1e-12 of |grad A| |du/dt|) for
    random states and flows, and along an integrated trajectory A changes only at the integrator's
    tolerance (rtol 1e-11 per step, ~1e3 steps: 1e-8 of the excess area). A is the kernel's own area."""
    rng = np.random.default_rng(4)
    n = len(kernel.modes)
    for _ in range(20):
        u = 0.2 * rng.normal(size=n)
        s, om, lam = rng.uniform(0, 5, 3)
        d = kernel.drift(u, s, om, lam, KAPPA, ETA, R0)
        g = kernel.area_gradient(u)
        assert abs(g @ d) < 1e-12 * np.linalg.norm(g) * np.linalg.norm(d)
    u0 = 0.15 * rng.normal(size=n)
    rate = KAPPA / (ETA * R0 ** 3)
    sol = solve_ivp(lambda t, u: kernel.drift(u, 2 * rate, 2 * rate, 1.0, KAPPA, ETA, R0), (0, 2 / rate), u0,
                    rtol=1e-11, atol=1e-13, method="DOP853")
    areas = [kernel.area(sol.y[:, i]) for i in range(sol.y.shape[1])]
    assert np.ptp(areas) < 1e-8 * (kernel.area(u0) - 4 * np.pi)
