"""The reduced two-ODE models (docs/physics.md section 2): the three published forms, the
singularity-free sphere form used for integration, and the Jacobian used for stability."""

import math

import numpy as np
import pytest
import sympy as sp

from harmonicvesicle.reduced.models import (dbpvm_jacobian_polar, dbpvm_polar, kfm_polar, ltv_polar,
                                            model_parameters, polar_to_sphere, sphere_rhs, sphere_to_polar)

rng = np.random.default_rng(20261212)


def _random_points(n=200):
    Th = rng.uniform(-1.5, 1.5, n)
    ps = rng.uniform(-math.pi / 2, math.pi / 2, n)
    S = 10 ** rng.uniform(-1, 3, n)
    L = rng.uniform(0, 3, n)
    a1 = rng.normal(0, 0.3, n)
    a2 = rng.normal(0, 0.3, n)
    return zip(Th, ps, S, L, a1, a2)


def test_dbpvm_with_zero_Lambda1_Lambda2_is_ltv():
    """DBPVM with Lambda1 = Lambda2 = 0 is LTV, and with Lambda2 = 0 it is KFM (independently coded forms).

    All three are evaluated in floating point from algebraically identical expressions,
    so they agree to a few ulp of the largest term, S."""
    for Th, ps, S, L, a1, _ in _random_points():
        d = dbpvm_polar(Th, ps, S, L, 0.0, 0.0)
        l_ = ltv_polar(Th, ps, S, L)
        assert d == pytest.approx(l_, abs=1e-13 * S / math.cos(Th) ** 2)
        assert dbpvm_polar(Th, ps, S, L, a1, 0.0) == pytest.approx(kfm_polar(Th, ps, S, L, a1),
                                                                    abs=1e-13 * S / math.cos(Th) ** 2)


def test_model_parameter_vectors():
    """The three models differ only in a1 = sqrt(Delta) Lambda1 and a2 = sqrt(Delta) Lambda2."""
    assert list(model_parameters("ltv", 2.0, 1.1)) == [2.0, 1.1, 0.0, 0.0]
    k = model_parameters("kfm", 2.0, 1.1, 0.25, 0.4, 0.2)
    assert k[2] == pytest.approx(0.5 * 0.4) and k[3] == 0.0
    d = model_parameters("dbpvm", 2.0, 1.1, 0.25, 0.4, 0.2)
    assert d[3] == pytest.approx(0.5 * 0.2)
    with pytest.raises(ValueError, match="model"):
        model_parameters("nope", 1.0, 1.0)


def test_sphere_form_is_the_chain_rule_of_the_polar_form():
    """n = (cos T cos 2psi, cos T sin 2psi, sin T): dn/dt from the polar equations equals sphere_rhs,
    and the field is tangent to the sphere (n . dn/dt = 0)."""
    out = np.empty(3)
    for Th, ps, S, L, a1, a2 in _random_points():
        dT, dp = dbpvm_polar(Th, ps, S, L, a1, a2)
        c, s = math.cos(2 * ps), math.sin(2 * ps)
        dn = np.array([-math.sin(Th) * c * dT - 2 * math.cos(Th) * s * dp,
                       -math.sin(Th) * s * dT + 2 * math.cos(Th) * c * dp,
                       math.cos(Th) * dT])
        n = polar_to_sphere(Th, ps)
        sphere_rhs(n, np.array([S, L, a1, a2]), out)
        scale = S * (1 + abs(a1) + abs(a2) + L) + 3
        assert np.max(np.abs(out - dn)) < 1e-13 * scale / math.cos(Th) ** 2
        assert abs(n @ out) < 1e-13 * scale


def test_sphere_form_symbolically():
    """The same statement exactly, with sympy: the polynomial sphere field minus the chain rule of
    the polar DBPVM equations simplifies to zero."""
    T, p, S, L, a1, a2 = sp.symbols("Theta psi S Lambda a1 a2", real=True)
    dpsi = S / 2 * (sp.cos(2 * p) / sp.cos(T) * (1 + a2 * sp.sin(T)) - L)
    B = sp.sin(T) - a1 * (sp.cos(4 * T) + sp.cos(2 * T)) - a2 * sp.cos(2 * T)
    dT = -S * B * sp.sin(2 * p) + sp.cos(3 * T)
    n = sp.Matrix([sp.cos(T) * sp.cos(2 * p), sp.cos(T) * sp.sin(2 * p), sp.sin(T)])
    chain = n.diff(T) * dT + n.diff(p) * dpsi
    x, y, z = n
    r2 = x**2 + y**2
    q = 4 * r2 - 3
    field = sp.Matrix([
        -S * x * y * (1 + 2 * a1 * z * q + 2 * a2 * z) - z * x * q + S * L * y,
        S * (1 - y**2 + a2 * z - 2 * a1 * z * q * y**2 - 2 * a2 * z * y**2) - z * y * q - S * L * x,
        -S * (z - 2 * a1 * r2 * q - a2 * (2 * r2 - 1)) * y + r2 * q,
    ])
    sT, cT, sP, cP = sp.symbols("sT cT sP cP", real=True)
    trig = {sp.sin(T): sT, sp.cos(T): cT, sp.sin(p): sP, sp.cos(p): cP}
    for i in range(3):
        poly = sp.expand(sp.expand_trig(field[i] - chain[i]).subs(trig))
        # zero modulo sin^2 + cos^2 = 1 for both angles
        _, rem = sp.reduced(poly, [sT**2 + cT**2 - 1, sP**2 + cP**2 - 1], sT, sP, cT, cP)
        assert rem == 0


def test_poles_are_regular_points():
    """At Theta = +-pi/2 (where the polar form is singular) the flow passes: dn/dt = (0, S(1 +- a2), 0)."""
    out = np.empty(3)
    S, L, a1, a2 = 3.0, 1.2, 0.2, 0.1
    for zs in (1.0, -1.0):
        sphere_rhs(np.array([0.0, 0.0, zs]), np.array([S, L, a1, a2]), out)
        assert out == pytest.approx([0.0, S * (1 + zs * a2), 0.0], abs=1e-15)


def test_jacobian_against_finite_differences():
    """The analytic polar Jacobian equals central differences (error O(h^2) ~ 1e-10 relative)."""
    h = 1e-6
    for Th, ps, S, L, a1, a2 in list(_random_points(50)):
        if abs(Th) > 1.3:
            continue
        J = dbpvm_jacobian_polar(Th, ps, S, L, a1, a2)
        fTp, fpp = dbpvm_polar(Th + h, ps, S, L, a1, a2)
        fTm, fpm = dbpvm_polar(Th - h, ps, S, L, a1, a2)
        fTq, fpq = dbpvm_polar(Th, ps + h, S, L, a1, a2)
        fTr, fpr = dbpvm_polar(Th, ps - h, S, L, a1, a2)
        num = ((fTp - fTm) / (2 * h), (fTq - fTr) / (2 * h), (fpp - fpm) / (2 * h), (fpq - fpr) / (2 * h))
        scale = S * (1 + abs(a1) + abs(a2)) / math.cos(Th) ** 3 + 10
        assert np.allclose(J, num, rtol=0, atol=1e-6 * scale)


def test_sphere_to_polar_inverts_polar_to_sphere():
    for Th, ps, *_ in _random_points(50):
        n = polar_to_sphere(Th, ps)
        T2, p2 = sphere_to_polar(n)
        assert T2 == pytest.approx(Th, abs=1e-12)
        assert p2 == pytest.approx(ps, abs=1e-12)


def test_nan_parameters_fail_instead_of_looping():
    """A NaN parameter makes the step NaN; the integrators must stop with a failure (a NaN compares false
    with every step bound, so a loop guarded by ``h < h_min`` alone never ended). Run in a child with a time
    limit, so that the old behaviour fails the test instead of hanging it."""
    import subprocess
    import sys

    code = ("import math, numpy as np\n"
            "from harmonicvesicle.reduced.integrate import solve\n"
            "from harmonicvesicle.reduced.models import model_parameters\n"
            "from harmonicvesicle.reduced.regimes import classify\n"
            "p = model_parameters('ltv', math.nan, 1.1)\n"
            "r = solve(p, np.array([1.0, 0.0, 0.0]), np.linspace(0.0, 10.0, 5))\n"
            "assert not r.success, r.message\n"
            "c = classify(p)\n"
            "assert c.regime == -1 and math.isnan(c.Theta_mean), c\n"
            "print('ok', r.message, '|', c.regime)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.startswith("ok"), (out.stdout, out.stderr)
