"""The shared core of the steppers: the validity monitor, the robust projection onto the area, the
single-threaded-BLAS guard for exact geometry.

Stage: solvers. May import: harmonicvesicle.model (through the package) and numpy/numba.

Validity monitor: after every step the shape's largest relative radius
deviation max |r/r0 - 1 - u_00| over a set of directions is compared with
``max_deformation`` (default 0.8: a local radius below 0.2 r0 or above 1.8 r0);
beyond it the small-deformation expansion is meaningless (budding, pinching) and the realisation stops with status
``left_small_deformation``, the time and the value. Non-finite states stop
with status ``non_finite``.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from harmonicvesicle.model import model_gradients, model_project, real_harmonics, single_thread_blas

DEFAULT_MAX_DEFORMATION = 0.8   # |r/r0 - 1| beyond which the shape is budding or pinching
AREA_TOL = 1e-14


@njit(cache=True)
def _shape_deviation(u, ygrid):
    """max over the directions of |sum u_i Y_i(x)|."""
    best = 0.0
    for p in range(ygrid.shape[0]):
        s = 0.0
        for i in range(u.shape[0]):
            s += u[i] * ygrid[p, i]
        if abs(s) > best:
            best = abs(s)
    return best


@njit(cache=True)
def _project_robust(u, v, quad, ci, cc, qi, qc, geo, area_constant, area0, ge, ga, dirv):
    """Project onto A = A0 along v; if that line misses the surface (a step too large for the
    shape), along Gamma grad A at the new point, then radially. False if all fail."""
    save = u.copy()
    res = model_project(u, v, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
    if abs(res) <= 1e-12 * area0:
        return True
    for i in range(u.shape[0]):
        u[i] = save[i]
    model_gradients(u, quad, ci, cc, qi, qc, geo, ge, ga)
    for i in range(u.shape[0]):
        dirv[i] = ga[i]
    res = model_project(u, dirv, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
    if abs(res) <= 1e-12 * area0:
        return True
    for i in range(u.shape[0]):
        u[i] = save[i]
    res = model_project(u, save, quad, ci, cc, qi, qc, geo, area_constant, area0, AREA_TOL)
    return abs(res) <= 1e-12 * area0


def direction_grid(n_points: int = 642) -> np.ndarray:
    """Nearly uniform directions on the sphere (Fibonacci lattice), as (theta, phi)."""
    k = np.arange(n_points) + 0.5
    theta = np.arccos(1 - 2 * k / n_points)
    phi = math.pi * (1 + 5 ** 0.5) * k
    return theta, np.mod(phi, 2 * math.pi)


@functools.lru_cache(maxsize=16)
def _monitor_harmonics(modes_key: tuple) -> np.ndarray:
    theta, phi = direction_grid()
    out = np.ascontiguousarray(real_harmonics(np.array(modes_key, dtype=np.int64).reshape(-1, 2), theta, phi))
    out.setflags(write=False)
    return out


def monitor_harmonics(modes: np.ndarray) -> np.ndarray:
    """The harmonics of the validity monitor's directions, (n_directions, n_modes); computed once per truncation."""
    return _monitor_harmonics(tuple(int(x) for x in np.asarray(modes).ravel()))


def _one_blas_thread_if_exact(fn):
    """Run ``fn(problem, ...)`` with single-threaded BLAS when the problem has exact geometry."""
    @functools.wraps(fn)
    def wrapper(problem, *args, **kw):
        if not problem.exact:
            return fn(problem, *args, **kw)
        with single_thread_blas():
            return fn(problem, *args, **kw)
    return wrapper
