"""Parameters and dimensionless groups (docs/physics.md section 1): conversions, round trips, validation."""

import math

import numpy as np
import pytest

from harmonicvesicle import Medium, ParameterError, PlanarFlow, Vesicle, dimensionless_groups, flow_from_groups
from harmonicvesicle.config.parameters import (BOLTZMANN_J_PER_K, Lambda1, Lambda2, excess_area_from_reduced_volume,
                                        reduced_volume_from_excess_area, resolve)

RT = 1e-12  # round trips are a few floating-point operations: relative error ~ 1e-15 each


def test_reduced_volume_round_trip_and_sphere_limit():
    """V* = (1 + Delta/4pi)^(-3/2) and its inverse; Delta -> 0 is the sphere, V* -> 1."""
    for d in [1e-6, 0.015, 0.43, 1.16, 2.5, 10.0]:
        v = reduced_volume_from_excess_area(d)
        assert 0 < v < 1
        assert excess_area_from_reduced_volume(v) == pytest.approx(d, rel=1e-10)
    assert reduced_volume_from_excess_area(1e-9) == pytest.approx(1.0, abs=1e-9)


def test_groups_from_physical_values_match_the_defining_formulas():
    """S, Lambda, chi, tau from physical inputs equal the formulas of docs/physics.md, evaluated independently."""
    ves = Vesicle(radius_um=10.0, excess_area=0.71, viscosity_contrast=1.0, bending_rigidity_kT=25.0)
    med = Medium(viscosity_mPa_s=10.0, temperature_K=295.0)
    flow = PlanarFlow(strain_rate_per_s=0.2, vorticity_per_s=0.25)
    g = dimensionless_groups(ves, med, flow)
    eta, r0, kappa = 10e-3, 10e-6, 25.0 * BOLTZMANN_J_PER_K * 295.0
    s, w, D, lam = 0.2, 0.25, 0.71, 1.0
    S = 14 * math.pi * eta * r0**3 * s / (3 * math.sqrt(3) * kappa * D)
    Lam = (23 * lam + 32) / (8 * math.sqrt(30 * math.pi)) * (w / s) * math.sqrt(D)
    assert g.S == pytest.approx(S, rel=RT)
    assert g.Lambda == pytest.approx(Lam, rel=RT)
    assert g.chi == pytest.approx(2 * eta * r0**3 * s / kappa, rel=RT)
    assert g.tau_s == pytest.approx(S * Lam / (2 * w), rel=RT)
    assert g.tau_source_s == pytest.approx(S * Lam * math.sqrt(D) / (2 * w), rel=RT)
    assert g.Lambda1 == pytest.approx(math.sqrt(10) / (28 * math.sqrt(math.pi)) * 185 / 55, rel=RT)
    assert g.Lambda2 == pytest.approx(10 * math.sqrt(10) / (7 * math.sqrt(math.pi)) * (-1) / 55, rel=RT)


def test_shear_forms_of_physics_md():
    """In simple shear: S = 7 pi chi/(3 sqrt3 Delta), Lambda = (23 lambda+32) sqrt(Delta)/(8 sqrt(30 pi)),
    and the source paper's tau = 7 sqrt(pi) (23 lambda+32) chi / (72 sqrt(10) gammadot)."""
    ves = Vesicle(radius_um=12.0, excess_area=1.16, viscosity_contrast=3.0, bending_rigidity_kT=25.0)
    med = Medium(viscosity_mPa_s=1.1, temperature_K=295.0)
    gd = 3.0
    g = dimensionless_groups(ves, med, PlanarFlow.shear(gd))
    chi = 1.1e-3 * (12e-6) ** 3 * gd / (25.0 * BOLTZMANN_J_PER_K * 295.0)
    assert g.chi == pytest.approx(chi, rel=RT)
    assert g.S == pytest.approx(7 * math.pi * chi / (3 * math.sqrt(3) * 1.16), rel=RT)
    assert g.Lambda == pytest.approx((23 * 3 + 32) * math.sqrt(1.16) / (8 * math.sqrt(30 * math.pi)), rel=RT)
    tau_src = 7 * math.sqrt(math.pi) * (23 * 3 + 32) * chi / (72 * math.sqrt(10) * gd)
    assert g.tau_source_s == pytest.approx(tau_src, rel=1e-12)
    assert g.tau_s == pytest.approx(tau_src / math.sqrt(1.16), rel=1e-12)


@pytest.mark.parametrize("S,Lam", [(0.1, 0.5), (4.7, 1.59), (114.11, 0.9), (1000.0, 2.5)])
def test_flow_from_groups_round_trip(S, Lam):
    """groups -> (strain rate, vorticity) -> groups reproduces S and Lambda."""
    ves = Vesicle(radius_um=8.0, excess_area=0.64, viscosity_contrast=2.0)
    med = Medium(viscosity_mPa_s=10.0, temperature_K=300.0)
    flow = flow_from_groups(ves, med, S=S, Lambda=Lam)
    g = dimensionless_groups(ves, med, flow)
    assert g.S == pytest.approx(S, rel=RT)
    assert g.Lambda == pytest.approx(Lam, rel=RT)


def test_resolver_derives_every_direction():
    """Each relation can be solved for each of its members: the dimensionless set closes both ways."""
    base = resolve({"S": 5.0, "Lambda": 1.4, "excess_area": 0.43, "omega_over_s": 1.0})
    assert base["viscosity_contrast"] == pytest.approx(
        (1.4 * 8 * math.sqrt(30 * math.pi) / math.sqrt(0.43) - 32) / 23, rel=RT)
    assert base["chi"] == pytest.approx(5.0 * 3 * math.sqrt(3) * 0.43 / (7 * math.pi), rel=RT)
    back = resolve({"chi": base["chi"], "viscosity_contrast": base["viscosity_contrast"],
                    "reduced_volume": base["reduced_volume"], "omega_over_s": 1.0})
    for k in ("S", "Lambda", "excess_area"):
        assert back[k] == pytest.approx(base[k], rel=1e-10)
    d = resolve({"S": 5.0, "chi": base["chi"], "Lambda": 1.4, "viscosity_contrast": base["viscosity_contrast"]})
    assert d["excess_area"] == pytest.approx(0.43, rel=1e-10)
    assert d["omega_over_s"] == pytest.approx(1.0, rel=1e-10)


def test_Lambda1_Lambda2_closed_forms():
    """Lambda1, Lambda2 at lambda = 2: Lambda2 vanishes; Lambda1 = sqrt10/(28 sqrt pi) 234/78."""
    assert Lambda2(2.0) == 0.0
    assert Lambda1(2.0) == pytest.approx(math.sqrt(10) / (28 * math.sqrt(math.pi)) * 3.0, rel=RT)


@pytest.mark.parametrize("inputs,field", [
    ({"excess_area": -0.1}, "excess_area"),
    ({"viscosity_contrast": 0.0}, "viscosity_contrast"),
    ({"viscosity_contrast": -1.0}, "viscosity_contrast"),
    ({"S": float("nan")}, "S"),
    ({"Lambda": float("inf")}, "Lambda"),
    ({"reduced_volume": 1.2}, "reduced_volume"),
    ({"temperature_K": -3}, "temperature_K"),
    ({"bogus": 1.0}, "bogus"),
    ({"S": "big"}, "S"),
    ({"Lambda1": 0.3}, "Lambda1"),
])
def test_bad_values_are_rejected_naming_the_field(inputs, field):
    with pytest.raises(ParameterError) as e:
        resolve(inputs)
    assert field in str(e.value)
    assert e.value.field == field


def test_contradictory_parameters_are_rejected():
    """S, chi and excess_area are tied by S = 7 pi chi/(3 sqrt3 Delta): all three, inconsistent, is an error."""
    with pytest.raises(ParameterError, match="contradictory"):
        resolve({"S": 1.0, "chi": 1.0, "excess_area": 0.5})
    with pytest.raises(ParameterError, match="contradictory"):
        resolve({"shear_rate_per_s": 2.0, "strain_rate_per_s": 2.0})
    # consistent over-specification is fine
    r = resolve({"S": 7 * math.pi * 1.0 / (3 * math.sqrt(3) * 0.5), "chi": 1.0, "excess_area": 0.5})
    assert r["S"] > 0


def test_derived_out_of_range_is_rejected():
    """A viscosity contrast derived from a too small Lambda would be negative: the error says so."""
    with pytest.raises(ParameterError, match="viscosity_contrast"):
        resolve({"Lambda": 0.1, "omega_over_s": 1.0, "excess_area": 0.4})


def test_missing_requirement_names_what_to_add():
    with pytest.raises(ParameterError, match="Lambda"):
        resolve({"S": 1.0}, require=("S", "Lambda"))


def test_dataclasses_validate():
    with pytest.raises(ParameterError, match="radius_um"):
        Vesicle(radius_um=-1.0, excess_area=0.5)
    with pytest.raises(ParameterError, match="shear_rate_per_s"):
        PlanarFlow.shear(np.nan)


def test_scene_tau_is_the_flow_groups_tau_in_every_flow():
    """Scene.tau_s (the closed form 7 sqrt(pi) (23 lambda + 32) t_kappa / (72 sqrt(10) sqrt(Delta)), which the run
    stores and the sweeps use) equals S Lambda/(2 omega) of the dimensionless groups in each of the default
    scene's three flows: the one tau, obtained two ways."""
    from harmonicvesicle.config import default_scene, dimensionless_groups
    from harmonicvesicle.config.parameters import PlanarFlow

    sc = default_scene()
    for seg in sc.flow:
        g = dimensionless_groups(sc.vesicle, sc.medium, PlanarFlow(seg.strain_rate_per_s, seg.vorticity_per_s))
        assert sc.tau_s == pytest.approx(g.tau_s, rel=1e-12)
