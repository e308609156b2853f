"""The stability limit of the fixed-step exponential steppers: :func:`max_stable_step`.

Stage: solvers. Owns ``explicit_rates`` (the part of the drift exp_euler treats explicitly), the spectral
radius of its Jacobian and the step limits of the noise and of the drift.
May import: harmonicvesicle.model (through the package) and numpy/numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harmonicvesicle.model import SpectralProblem, model_drift


@njit(cache=True)
def explicit_rates(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, out):
    """The part of the deterministic drift that exp_euler treats explicitly: f(u) - L(sigma(u)) u."""
    sig = model_drift(u, s, w, strain_c, gamma, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, hy, out)
    for i in range(u.shape[0]):
        out[i] += gamma[i] * 2.0 * (quad[i, 0] + sig * quad[i, 1]) * u[i]


def explicit_spectral_radius(problem: SpectralProblem, strain_rate: float, vorticity: float,
                             u: np.ndarray) -> float:
    """Spectral radius of the Jacobian of :func:`explicit_rates` at u (central differences)."""
    n = problem.n_modes
    J = np.empty((n, n))
    a = np.empty(n)
    b = np.empty(n)
    args = (strain_rate, vorticity, problem.strain_coefficient, problem.gamma, *problem.tables, problem.geometry,
            *problem.flow_tables, problem.hydro)
    eps = 1e-7 * max(1.0, float(np.max(np.abs(u))))
    for j in range(n):
        up = u.copy()
        um = u.copy()
        up[j] += eps
        um[j] -= eps
        explicit_rates(up, *args, a)
        explicit_rates(um, *args, b)
        J[:, j] = (a - b) / (2 * eps)
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def max_stable_step(problem: SpectralProblem, strain_rate: float = 0.0, vorticity: float = 0.0,
                    u: np.ndarray | None = None, area_fraction: float = 0.5, safety: float = 0.5) -> float:
    """Largest step of ``exp_euler`` for this problem and flow (units t_kappa).

    Two limits: (i) the noise of one step must not carry the state far off the constraint
    surface: the mean area it adds, h (kT/kappa) sum_i Gamma_i (l-1)(l+2) min(1, 1/(|L_i| h))
    (a mode that relaxes within the step adds at most its equilibrium share), must stay below
    ``area_fraction`` times the excess area, so that the projection always exists; (ii) the
    explicitly treated part of the drift (flow, cubic and quartic forces, the tension's
    non-diagonal part) must be resolved: h <= safety / rho, rho the spectral radius of its
    Jacobian at the state u (default: the prolate on the constraint; in strong flows pass a
    state of the attractor, whose larger deformation makes the cubic couplings stiffer).
    """
    from harmonicvesicle.model import sphere_state

    l = problem.degrees.astype(float)
    rate = problem.gamma * (l - 1) * (l + 2) * (l * (l + 1) - 6.0)
    w = problem.gamma * (l - 1) * (l + 2)
    dA = problem.area0 - problem.area_constant

    def area_added(h):
        return problem.thermal * float(np.sum(w * np.minimum(h, 1.0 / np.maximum(rate, 1e-300))))

    h_noise = math.inf
    if problem.thermal > 0:
        lo, hi = 1e-12, 1e6
        if area_added(hi) > area_fraction * dA:
            for _ in range(200):
                mid = math.sqrt(lo * hi)
                if area_added(mid) > area_fraction * dA:
                    hi = mid
                else:
                    lo = mid
            h_noise = lo
    if u is None:
        u = sphere_state(problem)
    rho = explicit_spectral_radius(problem, strain_rate, vorticity, np.asarray(u, dtype=float))
    h_drift = safety / rho if rho > 0 else math.inf
    return min(h_noise, h_drift)
