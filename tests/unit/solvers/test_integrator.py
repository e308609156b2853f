"""The compiled integrator of the reduced models: accuracy against exact and reference solutions,
dense output, and parallel batches that reproduce single runs bit for bit."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from harmonicvesicle.reduced.integrate import solve, solve_many
from harmonicvesicle.reduced.models import polar_to_sphere


def _ltv_polar_py(t, y, S, L):
    T, p = y
    return [-S * math.sin(T) * math.sin(2 * p) + math.cos(3 * T), 0.5 * S * (math.cos(2 * p) / math.cos(T) - L)]


def test_exact_solution_without_flow():
    """With S = 0, dTheta/dt = cos 3Theta has the exact solution sin 3Theta = tanh(3t + atanh(sin 3Theta0))
    and psi is constant. The dense output at 301 times (mostly between steps) matches it within the
    tolerance: |error| <= 10 rtol (the solution relaxes, so local errors are damped, not amplified)."""
    t = np.linspace(0.0, 3.0, 301)
    T0, p0 = -0.4, 0.3
    rtol = 1e-8
    r = solve(np.array([0.0, 1.0, 0.0, 0.0]), polar_to_sphere(T0, p0), t, rtol=rtol, atol=1e-2 * rtol)
    exact = np.arcsin(np.tanh(3 * t + np.arctanh(np.sin(3 * T0)))) / 3
    assert r.success
    assert np.max(np.abs(r.Theta - exact)) < 10 * rtol
    assert np.max(np.abs(r.psi - p0)) < 1e-14


def test_global_error_against_reference_within_tolerance():
    """A tumbling LTV trajectory (S = 10, Lambda = 2, 14 periods) against scipy's DOP853 at rtol 1e-13
    on the independently coded polar equations. The global error of a step-size-controlled method is
    the sum of the local errors (<= rtol each, relative) times their amplification; measured about
    2-20 rtol here, so the bound is 100 rtol, and it must shrink in proportion to rtol."""
    S, L = 10.0, 2.0
    t = np.linspace(0, 5, 1001)
    ref = solve_ivp(_ltv_polar_py, (0, 5), [0.1, math.pi / 4], method="DOP853", rtol=1e-13, atol=1e-14,
                    t_eval=t, args=(S, L))
    nref = np.array([polar_to_sphere(a, b) for a, b in ref.y.T])
    errs = {}
    for rtol in (1e-6, 1e-9):
        r = solve(np.array([S, L, 0.0, 0.0]), polar_to_sphere(0.1, math.pi / 4), t, rtol=rtol, atol=1e-2 * rtol)
        errs[rtol] = np.max(np.abs(r.n - nref))
        assert errs[rtol] < 100 * rtol
    assert errs[1e-6] / errs[1e-9] > 100


def test_states_stay_on_the_sphere():
    r = solve(np.array([1000.0, 1.3, 0.05, -0.02]), polar_to_sphere(0.1, 0.7), np.linspace(0, 2, 50))
    assert np.allclose(np.linalg.norm(r.n, axis=1), 1.0, atol=1e-14)


def test_solve_many_reproduces_solve_bitwise():
    """Each trajectory of a parallel batch is bit-identical to the same trajectory run alone."""
    P = np.array([[1.0, 0.5, 0.0, 0.0], [10.0, 2.0, 0.1, 0.0], [100.0, 1.5, 0.1, -0.02], [0.3, 1.8, 0.0, 0.0]])
    N0 = np.array([polar_to_sphere(0.1, 0.7)] * 4)
    t = np.linspace(0, 3, 31)
    out, stats = solve_many(P, N0, t)
    for k in range(4):
        r = solve(P[k], N0[k], t)
        assert np.array_equal(out[k], r.n)
        assert stats[k, 0] == 0


def test_bad_output_times_are_rejected():
    with pytest.raises(ValueError, match="t_eval"):
        solve(np.array([1.0, 1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.5]))
