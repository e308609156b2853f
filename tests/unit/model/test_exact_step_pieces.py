"""The exact-geometry pieces a noisy step calls besides the gradients: the area-Hessian product and the projection
onto the exact area (harmonicvesicle.model.exact_step: exact_area_hessian_times, exact_gradients_hessian,
exact_line_project).

References: central differences of the compiled exact area gradient (exact_evaluate want 1) with Richardson
extrapolation, and Newton's iteration on the exact area along the line with exact_evaluate at every iterate
(the projection as it was before the jets were synthesised once).
"""

import math

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.exact_compiled import exact_evaluate
from harmonicvesicle.model.exact_step import exact_area_hessian_times, exact_gradients_hessian, exact_line_project
from harmonicvesicle.model.spectral import problem_from_kernel, sphere_state

DELTA = 0.64


@pytest.fixture(scope="module", params=[4, 6])
def problem(request, cache):
    k = kernel_for(TruncationKey(request.param), cache)
    return problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.04, excess_area=DELTA, energy="exact")


def _area_gradient(P, x):
    ga = np.empty(P.n_modes)
    exact_evaluate(np.ascontiguousarray(x), P.geometry, 1, np.empty(0), ga)
    return ga


def test_area_hessian_product_is_the_derivative_of_the_exact_area_gradient(problem):
    """H v against the Richardson extrapolation of central differences of the gradient, (4 D(h/2) - D(h))/3 with
    h = 2e-4 (truncation error ~ h^4 |A^(5)|: 5e-10 of the size at h = 1e-3 and q_max 6, measured, so ~1e-12 here;
    round-off ~ 1e-16 max|g| / h ~ 1e-12 of the size): to 1e-10 of max|H v|;
    the plain central difference's error falls like h^2 (a factor 100 +- 10 % from h = 1e-3 to 1e-4), so the
    product is the derivative itself, not a difference of another step."""
    P = problem
    rng = np.random.default_rng(7)
    for _ in range(3):
        u = sphere_state(P, rng)
        v = rng.normal(size=P.n_modes)
        hv = np.empty(P.n_modes)
        assert exact_area_hessian_times(u, v, P.geometry, hv)

        def central(h):
            return (_area_gradient(P, u + h * v) - _area_gradient(P, u - h * v)) / (2 * h)

        scale = np.max(np.abs(hv))
        rich = (4 * central(1e-4) - central(2e-4)) / 3
        assert np.max(np.abs(hv - rich)) < 1e-10 * scale
        e3 = np.max(np.abs(central(1e-3) - hv))
        e4 = np.max(np.abs(central(1e-4) - hv))
        assert 90 < e3 / e4 < 110, (e3, e4)


def test_area_hessian_product_is_nan_off_the_radial_graphs(problem):
    """A state with r <= 0 somewhere (u scaled by 20) has no area Hessian: the product is NaN and reported."""
    P = problem
    u = 20.0 * sphere_state(P)
    hv = np.zeros(P.n_modes)
    assert not exact_area_hessian_times(u, np.ones(P.n_modes), P.geometry, hv)
    assert np.all(np.isnan(hv))


def _newton(P, x, d, tol):
    """Newton on mu -> A(x + mu d) - A0 with the exact slope, from 0, until |residual| <= tol A0; (point, count)."""
    mu = 0.0
    for k in range(30):
        y = x + mu * d
        ga = np.empty(P.n_modes)
        a = exact_evaluate(y, P.geometry, 1, np.empty(0), ga)[0]
        if abs(a - P.area0) <= tol * P.area0:
            return y, k + 1
        mu -= (a - P.area0) / (ga @ d)
    raise AssertionError("Newton did not converge")


def test_projection_is_newton_on_the_exact_area(problem):
    """States moved off the area as a noisy step moves them (relative area residuals 1e-5 to 3e-3) are projected
    along Gamma grad A: the residual is within the tolerance 1e-14 A0 (and so is the area of the stored state,
    synthesised afresh), the point is Newton's on exact_evaluate to 1e-12 of max|u| (two roots of the same
    function, each within 1e-14 A0 / slope of it) and the iteration takes as many evaluations (the same iterates
    to round-off)."""
    P = problem
    rng = np.random.default_rng(3)
    l = P.modes[:, 0].astype(float)
    for size in (1e-3, 1e-2, 3e-2):
        u = sphere_state(P, rng)
        ga = _area_gradient(P, u)
        d = P.gamma * ga
        x = u + size * rng.normal(size=P.n_modes) / l
        ref, n_ref = _newton(P, x, d, 1e-14)
        y = x.copy()
        res, evals = exact_line_project(y, d, P.geometry, P.area0, 1e-14)
        assert abs(res) <= 1e-14 * P.area0, (size, res)
        a = exact_evaluate(y, P.geometry, 3, np.empty(0), np.empty(0))[0]
        assert abs(a - P.area0) <= 1e-14 * P.area0
        assert np.max(np.abs(y - ref)) < 1e-12 * np.max(np.abs(ref)), size
        assert evals == n_ref, (evals, n_ref)


def test_projection_of_a_state_already_on_the_area_does_not_move_it(problem):
    """A state on the area to 1e-15 returns after one evaluation, unchanged to the bit; a shape that is not a
    radial graph returns NaN and is left as it was."""
    P = problem
    u = sphere_state(P, np.random.default_rng(11))
    y = u.copy()
    res, evals = exact_line_project(y, P.gamma * _area_gradient(P, u), P.geometry, P.area0, 1e-14)
    assert evals == 1 and abs(res) <= 1e-14 * P.area0
    assert np.array_equal(y, u)
    bad = 20.0 * u
    y = bad.copy()
    res, _ = exact_line_project(y, u, P.geometry, P.area0, 1e-14)
    assert math.isnan(res) and np.array_equal(y, bad)


def test_fused_gradients_and_hessian_equal_the_separate_calls(problem):
    """exact_gradients_hessian (the jet of u shared) against exact_evaluate(want 2) and exact_area_hessian_times
    along Gamma grad A: the values and gradients to the bit (the same code path), the product to 1e-13 of its
    size (the jet of u comes from the second-derivative synthesis there: the same sums, round-off only)."""
    P = problem
    rng = np.random.default_rng(5)
    for _ in range(3):
        u = sphere_state(P, rng)
        ge, ga, hv = np.empty(P.n_modes), np.empty(P.n_modes), np.empty(P.n_modes)
        vals = exact_gradients_hessian(u, P.geometry, P.gamma, ge, ga, hv)
        ge1, ga1, hv1 = np.empty(P.n_modes), np.empty(P.n_modes), np.empty(P.n_modes)
        vals1 = exact_evaluate(u, P.geometry, 2, ge1, ga1)
        exact_area_hessian_times(u, P.gamma * ga1, P.geometry, hv1)
        assert vals == vals1 and np.array_equal(ge, ge1) and np.array_equal(ga, ga1)
        assert np.max(np.abs(hv - hv1)) < 1e-13 * np.max(np.abs(hv1))
    bad = np.empty(P.n_modes)
    exact_gradients_hessian(20.0 * sphere_state(P), P.geometry, P.gamma, ge, ga, bad)
    assert np.all(np.isnan(bad)) and np.all(np.isnan(ge)) and np.all(np.isnan(ga))
