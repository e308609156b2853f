"""The boundary-integral stepper of model.hydrodynamics = "exact": the modes read back from a surface, the
grid degree chosen by accuracy, and its rates against the spectral model's at small deformation."""

import math

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model import model_drift
from harmonicvesicle.model.spectral import onto_area, problem_from_kernel
from harmonicvesicle.stokes import Surface, rotate_about_z
from harmonicvesicle.stokes import stepper as bi
from harmonicvesicle.stokes.harmonics import SphereGrid


def _problem(q_max, delta, hydrodynamics="leading", lam=1.0, cache=None):
    k = kernel_for(TruncationKey(q_max, odd=False, symmetric_only=True, hydrodynamics=hydrodynamics), cache)
    return problem_from_kernel(k, viscosity_contrast=lam, thermal=0.0, excess_area=delta, energy="exact")


def _shape(P, seed=3):
    u0 = np.random.default_rng(seed).normal(size=P.n_modes) / P.degrees.astype(float) ** 2
    return onto_area(P, u0)


def test_modes_read_back_from_the_surface_of_the_modes(cache):
    """modes -> star surface of degree q_max + 1 (exact) -> radius along the rays -> modes: the identity, to the
    Newton tolerance of the rays (1e-13) and the area projection (1e-15), at Delta 0.3 and q_max 4."""
    P = _problem(4, 0.3, cache=cache)
    u = _shape(P)
    B = bi.bind(P, p=5, viscosity_contrast=1.0)
    back = bi.modes_of(B, bi.surface_of(B, SphereGrid(5), u), SphereGrid(10))
    assert np.max(np.abs(back - u)) < 1e-11


def test_modes_do_not_depend_on_the_parametrisation(cache):
    """The same surface with its parameter turned by phi -> phi + 0.3 (X(theta, phi + 0.3): a tangential
    reparametrisation, as the normal-only motion of the nodes makes) gives the same modes: the rays meet the
    shape, not the nodes."""
    P = _problem(4, 0.3, cache=cache)
    u = _shape(P, seed=5)
    B = bi.bind(P, p=6, viscosity_contrast=1.0)
    s = bi.surface_of(B, SphereGrid(6), u)
    turned = Surface(s.grid, rotate_about_z(s.coeffs, 6, np.array([0.3]))[0])
    assert np.max(np.abs(turned.X - s.X)) > 1e-2                 # the nodes did move
    back = bi.modes_of(B, turned, SphereGrid(12))
    assert np.max(np.abs(back - u)) < 1e-11


def test_a_bound_problem_refuses_what_the_surface_cannot_hold(cache):
    from harmonicvesicle.errors import ParameterError

    P = _problem(4, 0.3, cache=cache)
    with pytest.raises(ParameterError, match="model.stokes_degree"):
        bi.bind(P, p=4, viscosity_contrast=1.0)


def test_the_grid_degree_is_chosen_by_the_stated_accuracy(cache):
    """choose_degree returns the smallest p whose rates of the modes differ from p + 2's by at most the
    tolerance: at q_max 2, Delta 0.1 in shear chi 1 the difference falls with p (measured against p 12: 1.0e-2,
    1.4e-3, 7.0e-4, 4.9e-6 at p 4, 5, 6, 8), so 1e-2 and 1e-3 pick smaller degrees than 1e-5, and each stated difference
    is below its tolerance."""
    P = _problem(2, 0.1, cache=cache)
    u = _shape(P)
    picks = {tol: bi.choose_degree(P, u, 0.5, 0.5, 1.0, tol) for tol in (1e-2, 1e-5)}
    (p_lo, e_lo), (p_hi, e_hi) = picks[1e-2], picks[1e-5]
    assert e_lo <= 1e-2 and e_hi <= 1e-5 and p_lo < p_hi


def _rate_errors(cache, delta, p=8, q_max=4):
    rates, u, P = {}, None, None
    for h in ("leading", "second"):
        P = _problem(q_max, delta, h, cache=cache)
        u = _shape(P) if u is None else u
        r = np.empty(P.n_modes)
        model_drift(u, 0.5, 0.5, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro, r)
        rates[h] = r
    B = bi.BoundaryIntegralProblem(P, p, 1.0)
    ex = bi.mode_rates(P, bi.surface_of(B, SphereGrid(p), u), 0.5, 0.5, 1.0, SphereGrid(2 * p + 8), dt=1e-6)
    n = np.max(np.abs(ex))
    return np.max(np.abs(rates["leading"] - ex)) / n, np.max(np.abs(rates["second"] - ex)) / n


def test_rates_of_small_deformations_approach_the_leading_and_second_orders(cache):
    """The expansion is in |u| ~ sqrt(Delta): the spectral model's rates of the modes differ from the boundary
    integrals' by O(Delta^1/2) at leading order and O(Delta) at second order. At q_max 4 (random shape, shear
    chi 1, p 8) from Delta 0.0025 to 0.01 the measured slopes are 0.46 and 0.98 (studies/stokes_rates.py at
    p 10 gives the same); the test asks for the asymptotic 1/2 and 1 within 0.15 and 0.2 (the next order's share
    at these Delta), and the second order ten times closer at Delta 0.0025 (measured 130 times)."""
    (l1, s1), (l2, s2) = _rate_errors(cache, 0.0025), _rate_errors(cache, 0.01)
    lead_slope, second_slope = math.log(l2 / l1) / math.log(4.0), math.log(s2 / s1) / math.log(4.0)
    assert abs(lead_slope - 0.5) < 0.15, lead_slope
    assert abs(second_slope - 1.0) < 0.2, second_slope
    assert s1 < l1 / 10


def test_the_default_step_divides_the_record_and_respects_every_limit():
    h = bi.stable_step(0.64, 2.27, 12.0, 0.0102)
    assert abs(0.0102 / h - round(0.0102 / h)) < 1e-9
    assert h <= 0.05 / (2.27 + 12.0) + 1e-15 and h > 0.05 / (2.27 + 12.0) / 2
    assert bi.stable_step(0.02, 0.0, 0.0, 1.0) == pytest.approx(0.01)


def _record(P, flow, order, h, tol=0.0):
    from harmonicvesicle.model.spectral import sphere_state

    B = bi.bind(P, p=4, viscosity_contrast=1.0, time_order=order, time_tolerance=tol)
    U = sphere_state(P)[None].copy()
    return bi.advance(B, U, t0=0.0, record_dt=0.2, n_records=1, flow=flow, streams=None, status=np.zeros((1, 3)),
                      max_deformation=0.8, step=h)


def test_the_step_chosen_by_accuracy_meets_its_tolerance(cache):
    """model.stokes_time_tolerance on the interval of the Richardson test below (0.2 t_kappa of the transient
    from the prolate start, q_max 2, Delta 0.1, shear chi 1, p 4), from the step 0.1: at tolerance 3e-3 the
    levels 0.1 and 0.05 already agree (6 steps), at 1e-3 it halves down to 0.0125 (2 + 4 + 8 + 16 = 30 steps);
    the record's error is below the tolerance in
    both (measured 2.0e-3 and 8.2e-5 against the reference at 0.00625; here the reference is the one at
    0.0125, itself 2e-5 off by the fourfold fall of the Richardson error). With one halving allowed and a
    tolerance no level can meet, the realisation stops as step_size_underflow (its records NaN)."""
    from harmonicvesicle.solvers import OK, STEP_SIZE_UNDERFLOW, FlowProtocol

    P = _problem(2, 0.1, cache=cache)
    flow = FlowProtocol.constant(0.5, 0.5)
    ref = _record(P, flow, 2, 0.0125).u[0, 0]
    for tol, steps in ((3e-3, 6), (1e-3, 30)):
        r = _record(P, flow, 2, 0.1, tol)
        assert r.status[0, 0] == OK and int(r.n_steps[0]) == steps, (tol, r.n_steps)
        assert np.max(np.abs(r.u[0, 0] - ref)) < tol - 2e-5, tol
    saved = bi.MAX_HALVINGS
    try:
        bi.MAX_HALVINGS = 1
        r = _record(P, flow, 2, 0.1, 1e-12)
    finally:
        bi.MAX_HALVINGS = saved
    assert r.status[0, 0] == STEP_SIZE_UNDERFLOW and np.all(np.isnan(r.u))


@pytest.mark.slow
def test_the_richardson_record_is_second_order_in_the_step(cache):
    """(Slow: 124 steps, 62 s on a loaded 2-core machine.) One record interval (0.2 t_kappa of the transient from the prolate start, q_max 2, Delta 0.1, shear
    chi 1, p 4) at the steps h = 0.1, 0.05, 0.025 against the second-order record at h = 0.00625: the
    first-order step's error halves with h and the Richardson record's falls four times (the asymptotic ratios
    2 and 4, within 25 % and 35 %: the next order's share at these h), the Richardson record the smaller at
    every h. Measured: first order 4.6e-3, 3.3e-3, 1.9e-3 (ratios 1.4, 1.8); Richardson 2.0e-3, 4.0e-4, 8.2e-5
    (ratios 5.1, 4.9)."""
    from harmonicvesicle.model.spectral import sphere_state
    from harmonicvesicle.solvers import FlowProtocol

    P = _problem(2, 0.1, cache=cache)
    flow = FlowProtocol.constant(0.5, 0.5)

    def record(order, h):
        B = bi.bind(P, p=4, viscosity_contrast=1.0, time_order=order)
        U = sphere_state(P)[None].copy()
        r = bi.advance(B, U, t0=0.0, record_dt=0.2, n_records=1, flow=flow, streams=None, status=np.zeros((1, 3)),
                       max_deformation=0.8, step=h)
        return r.u[0, 0]

    ref = record(2, 0.00625)
    e1 = [np.max(np.abs(record(1, h) - ref)) for h in (0.1, 0.05, 0.025)]
    e2 = [np.max(np.abs(record(2, h) - ref)) for h in (0.1, 0.05, 0.025)]
    r1, r2 = e1[1] / e1[2], e2[1] / e2[2]
    assert abs(r1 - 2.0) < 0.5 and abs(r2 - 4.0) < 1.4, (e1, e2)
    assert all(b < a for a, b in zip(e1, e2))
