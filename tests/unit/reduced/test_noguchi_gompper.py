"""The Noguchi-Gompper form (harmonicvesicle/reduced/noguchi_gompper.py, docs/reduced.md): the
Keller-Skalak-type inclination equation, the leading-order theory in Noguchi and Gompper's variables,
and the seed's Table I rows for the model, which the leading order does not reproduce."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from harmonicvesicle.config import resolve
from harmonicvesicle.reduced.models import ltv_polar
from harmonicvesicle.reduced.noguchi_gompper import (FIXED_SHAPE_TT, FIXED_SHAPE_TUMBLING, TABLE_I_ROWS, alpha_max,
                                                     fixed_shape_motion, inclination_rate, quasi_spherical_A0,
                                                     quasi_spherical_fixed_points, quasi_spherical_rhs,
                                                     quasi_spherical_window)

rng = np.random.default_rng(20261224)

# the seed's Table I rows for the Noguchi-Gompper model: (chi, Delta, S, lambda range, Lambda_TR range)
TABLE_I = TABLE_I_ROWS


def _shear(**kw):
    return resolve({"omega_over_s": 1.0, **kw})


def test_tank_treading_angle_and_tumbling_period_of_the_fixed_shape_equation():
    """At fixed shape dtheta/d(gammadot t) = (-1 + B cos 2theta)/2 tank-treads at arccos(1/B)/2 for B >= 1
    and tumbles with period 2 pi/sqrt(1 - B^2) for B < 1 (oracle: the closed form of the docstring,
    checked here against an independent integration, scipy's DOP853 at rtol 1e-12, atol 1e-13).

    Tolerances: the TT run lasts 60/(B sin 2theta*) relaxation times, so the distance left is below
    e^-60 and the error is the integrator's, 1e-12 x a few periods of rounding: 1e-9. The period is the
    time of theta falling through pi, found by an event to the event solver's 1e-12, against 2 pi/sqrt(1 - B^2)
    of order 10: relative 1e-9."""
    for B in (1.02, 1.3, 3.0):
        kind, th, per = fixed_shape_motion(B)
        assert kind == FIXED_SHAPE_TT and math.isnan(per)
        assert inclination_rate(th, B) == pytest.approx(0.0, abs=1e-15)
        rate = B * math.sin(2 * th)                     # -d(rate)/dtheta at the fixed point
        sol = solve_ivp(lambda t, y: [inclination_rate(y[0], B)], (0, 60 / rate), [0.0], method="DOP853",
                        rtol=1e-12, atol=1e-13)
        assert sol.y[0, -1] == pytest.approx(th, abs=1e-9)
    for B in (0.0, 0.4, 0.9):
        kind, th, per = fixed_shape_motion(B)
        assert kind == FIXED_SHAPE_TUMBLING and math.isnan(th)
        ev = lambda t, y: y[0] + math.pi                # theta from 0 down to -pi
        ev.terminal = True
        sol = solve_ivp(lambda t, y: [inclination_rate(y[0], B)], (0, 10 * per), [0.0], method="DOP853",
                        rtol=1e-12, atol=1e-13, events=ev)
        assert sol.t_events[0][0] == pytest.approx(per, rel=1e-9)
    with pytest.raises(ValueError, match="B = "):
        fixed_shape_motion(-0.1)


def test_the_leading_order_theory_in_the_noguchi_gompper_variables_is_ltv():
    """With alpha_D = alpha_max cos Theta, theta = psi and sigma = sign Theta, quasi_spherical_rhs is LTV's
    polar form (models.ltv_polar, coded independently) by the chain rule: dtheta = dpsi/(S Lambda),
    dalpha_D = -alpha_max sin Theta dTheta/(S Lambda) (time per unit shear strain, gammadot tau = S Lambda).

    Both sides are a few floating-point operations on terms of order S/cos Theta; they agree to 1e-13 of
    that scale (a few hundred ulp after the division by S Lambda)."""
    for _ in range(300):
        Th = rng.uniform(-1.5, 1.5)
        if abs(Th) < 1e-3:
            continue
        psi = rng.uniform(-math.pi / 2, math.pi / 2)
        S = 10 ** rng.uniform(-1, 3)
        Lam = rng.uniform(0.2, 3.0)
        Delta = rng.uniform(0.05, 2.0)
        am = alpha_max(Delta)
        dTh, dpsi = ltv_polar(Th, psi, S, Lam)
        dth, dal = quasi_spherical_rhs(psi, am * math.cos(Th), math.copysign(1.0, Th), S, Lam, Delta)
        scale = 1e-13 * (1 + S / math.cos(Th)) / (S * Lam)
        assert dth == pytest.approx(dpsi / (S * Lam), abs=scale)
        assert dal == pytest.approx(-am * math.sin(Th) * dTh / (S * Lam), abs=am * scale)


@pytest.mark.parametrize("lam, Delta", [(1.0, 0.64), (5.0, 0.2), (8.2, 0.44), (0.1, 1.44)])
def test_the_leading_order_keller_skalak_coefficient_is_30_over_23_lambda_plus_32(lam, Delta):
    """In simple shear A0 = alpha_max/Lambda = sqrt(15 Delta/(32 pi)) 8 sqrt(30 pi)/((23 lambda + 32) sqrt(Delta))
    = 30/(23 lambda + 32) for every Delta, and B alpha_D = A0 (oracle: that algebra, 8 sqrt(450/32) = 30;
    Lambda from the package's groups). Floating point only: relative 1e-13."""
    g = _shear(viscosity_contrast=lam, excess_area=Delta, chi=1.0)
    A0 = quasi_spherical_A0(g["S"], g["Lambda"], Delta)
    assert A0 == pytest.approx(30.0 / (23.0 * lam + 32.0), rel=1e-13)
    alpha = 0.7 * alpha_max(Delta)
    B = 2 * quasi_spherical_rhs(0.0, alpha, 1.0, g["S"], g["Lambda"], Delta)[0] + 1   # theta = 0: (B - 1)/2
    assert B * alpha == pytest.approx(A0, rel=1e-13)


def test_fixed_points_of_the_limit_are_zeros_of_its_right_hand_side():
    """Every fixed point mapped from LTV's solved table makes both rates vanish (LTV's table is solved to
    ~1e-12 of S; mapped rates are that divided by S Lambda: 1e-10 absolute), and the stable ones are
    found where LTV has them: TT (psi > 0, Theta > 0) at S = 10, Lambda = 1.1."""
    for S, Lam, Delta in ((10.0, 1.1, 0.44), (30.0, 1.3, 0.91), (3.0, 0.6, 1.44)):
        table = quasi_spherical_fixed_points(S, Lam, Delta)
        assert table.shape[0] > 0
        for th, al, sg, _ in table:
            d = quasi_spherical_rhs(th, al, sg, S, Lam, Delta)
            assert d[0] == pytest.approx(0.0, abs=1e-10) and d[1] == pytest.approx(0.0, abs=1e-10)
    stable = [r for r in quasi_spherical_fixed_points(10.0, 1.1, 0.44) if r[3] == 1.0]
    assert len(stable) >= 1 and any(r[0] > 0 and r[2] > 0 for r in stable)


def test_the_seeds_table_i_rows_follow_from_its_chi_delta_and_lambda():
    """The seed's Lambda_TR ranges are its lambda ranges through the package's groups (shear, Lambda =
    (23 lambda + 32) sqrt(Delta)/(8 sqrt(30 pi))): each end within the rounding of the printed numbers,
    0.005 (Lambda to two decimals) + |dLambda/dlambda| x half a unit of lambda's last digit + |dLambda/dDelta|
    x 0.005 (Delta to two decimals). The seed's S = 12 and 23.5 are S = 7 pi chi/(3 sqrt 3 Delta) within the
    rounding of Delta and S; its 36.9 at Delta 0.91 is 37.2 here (36.9 is Delta = 0.918), recorded, not tested."""
    for chi, Delta, S_seed, lams, Ls in TABLE_I:
        for lam, L_seed in zip(lams, Ls):
            g = _shear(chi=chi, excess_area=Delta, viscosity_contrast=lam)
            digit = 0.05 if lam == round(lam, 1) else 0.005
            dL_dlam = 23 * math.sqrt(Delta) / (8 * math.sqrt(30 * math.pi))
            tol = 0.005 + dL_dlam * digit + g["Lambda"] / (2 * Delta) * 0.005
            assert g["Lambda"] == pytest.approx(L_seed, abs=tol)
        S = _shear(chi=chi, excess_area=Delta, viscosity_contrast=lams[0])["S"]
        if S_seed != 36.9:
            assert S == pytest.approx(S_seed, abs=0.5 if S_seed == round(S_seed) else 0.05 + S * 0.005 / Delta)


def test_the_leading_order_does_not_reproduce_the_seeds_noguchi_gompper_windows():
    """The rule of the other reduced models' Table I rows (lower edge: the Hopf point of the psi < 0 fixed
    point, exact; upper edge: the first tumbling Lambda on a grid of step 0.005) applied to the leading-order
    theory in the Noguchi-Gompper variables at each row's S (from its chi and Delta). Measured
    (python -m pytest -q -n 0 tests/unit/reduced/test_noguchi_gompper.py): Hopf 1.409, 1.414, 1.413; first
    tumbling 1.520, 1.525, 1.525, i.e. lambda about 5.8-6.4, 3.6-4.1, 2.6-3.0 against the seed's
    7.86-8.5, 5.86-6.36, 4.96-5.37.

    Not reproduced, and why: at leading order B = 30/((23 lambda + 32) alpha_D) and the window depends on S and
    Lambda only, so at given S it does not move with Delta (Hopf within 0.005 of sqrt 2 for all three rows,
    its large-S limit), whereas the seed's windows rise with Delta from 1.82 to 2.25. That rise is what the
    published coefficient functions beyond leading order (Keller and Skalak's ellipsoidal B(alpha_D), the
    fitted F(alpha_D)) carry; they could not be read (docs/reduced.md), so the rows stay open.

    Assertions: the Hopf edge is sqrt 2 within the finite-S correction (measured 0.005 at S = 12, falling
    like 1/S^2: bound 1/S^2); the tumbling edge lies in (Hopf, Hopf + 0.15]; and the window ends below the
    seed's lower edge by more than the seed's reading (0.005 in Lambda) and the grid step together."""
    grid = np.arange(1.40, 1.80, 0.005)
    for chi, Delta, _, _, (L_lo, _) in TABLE_I:
        S = _shear(chi=chi, excess_area=Delta, viscosity_contrast=1.0)["S"]
        hopf, first_tu, first_tr = quasi_spherical_window(S, grid)
        assert hopf == pytest.approx(math.sqrt(2), abs=1.0 / S ** 2)
        assert hopf < first_tr < first_tu <= hopf + 0.15
        assert first_tu < L_lo - 0.005 - 0.005


@pytest.mark.parametrize("name", ["ng", "noguchi_gompper"])
def test_a_sweep_of_the_noguchi_gompper_model_is_refused_in_one_line_naming_the_field(name):
    """Without its published coefficients the model is not offered: a sweep file with model = "ng" (or
    "noguchi_gompper") fails before anything is computed, with one line naming the field, the value, why, and
    the models allowed."""
    from harmonicvesicle.errors import ParameterError
    from harmonicvesicle.sweeps.reduced import sweep_from_dict
    with pytest.raises(ParameterError) as e:
        sweep_from_dict({"model": name, "flow": "shear", "fixed": {"chi": 8.0, "excess_area": 0.91},
                         "axes": {"Lambda": {"start": 1.4, "stop": 2.4, "num": 11}}})
    msg = str(e.value)
    assert e.value.field == "model" and "\n" not in msg
    assert f"model = {name!r}" in msg and "not available" in msg and "ltv | kfm | dbpvm | spectral" in msg
