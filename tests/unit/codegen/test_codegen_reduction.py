"""The reduction test: the generated spectral model at q_max = 2 is LTV at leading order.

Truncation: q_max = 2, flow-plane symmetric subspace (u_2,+-1 = 0), leading-order
hydrodynamics (derived from Lamb's solution), cubic energy with the area
constraint expanded to the same (cubic) order. Mapping (physics.md section 2)
in complex modes, and in the real modes of codegen.basis::

    u_2,+-2 = (sqrt(Delta)/2) cos Theta e^{-+2i psi}  ->  a_22 = sqrt(Delta/2) cos Theta cos 2psi,
                                                         a_2,-2 = sqrt(Delta/2) cos Theta sin 2psi
    u_20 = -sqrt(Delta/2) sin Theta                    ->  a_20 = -sqrt(Delta/2) sin Theta

Flow: u = s (y, x, 0) + omega (y, -x, 0) (simple shear gammadot y e_x: s = omega = gammadot/2),
psi measured from x towards the extensional axis. Parameters through
S = 14 pi eta r0^3 s/(3 sqrt3 kappa Delta) and
Lambda = (23 lambda + 32)/(8 sqrt(30 pi)) (omega/s) sqrt(Delta); Delta = eps^2.

The time unit is not assumed: it is read off the bending term (S = 0, Theta = 0),
then every term of both equations is compared exactly (sympy) at eps -> 0.
"""

import pytest
import sympy as sp

from codegen.hydro import viscosity_contrast as lam
from codegen.model import TruncationKey, build_model, symbolic_drift

Th, psi, S, Lam = sp.symbols("Theta psi S Lambda", real=True)
eps = sp.Symbol("epsilon", positive=True)  # sqrt(Delta)


@pytest.fixture(scope="module")
def reduced():
    model = build_model(TruncationKey(2, symmetric_only=True))
    assert [(m.l, m.m) for m in model.modes] == [(2, -2), (2, 0), (2, 2)]
    r = sp.sqrt(2) / 2
    a = [eps * r * sp.cos(Th) * sp.sin(2 * psi), -eps * r * sp.sin(Th), eps * r * sp.cos(Th) * sp.cos(2 * psi)]
    s = 3 * sp.sqrt(3) * eps ** 2 * S / (14 * sp.pi)                      # kappa = eta = r0 = 1
    omega = s * Lam * 8 * sp.sqrt(30 * sp.pi) / ((23 * lam + 32) * eps)
    drift, sigma = symbolic_drift(model, a, s, omega)
    dTh = [sp.diff(x, Th) for x in a]
    dPs = [sp.diff(x, psi) for x in a]
    Thdot = sp.simplify(sum(d * t for d, t in zip(drift, dTh)) / sp.simplify(sum(t * t for t in dTh)))
    Psdot = sp.simplify(sum(d * t for d, t in zip(drift, dPs)) / sp.simplify(sum(t * t for t in dPs)))
    return dict(a=a, s=s, omega=omega, drift=drift, sigma=sigma, Thdot=Thdot, Psdot=Psdot)


def leading(expr, power):
    """Coefficient of eps^power of expr, checking that lower powers vanish."""
    ser = sp.series(expr, eps, 0, power + 1).removeO()
    for p in range(-3, power):
        assert sp.simplify(ser.coeff(eps, p)) == 0
    return sp.simplify(ser.coeff(eps, power))


def test_time_unit_is_S_Lambda_over_2_omega(reduced):
    """tau from the bending term (dTheta/dt = cos 3Theta / tau at S = 0): tau = S Lambda/(2 omega),
    i.e. 7 sqrt(pi)(23 lambda+32) eta r0^3 / (72 sqrt(10) kappa sqrt(Delta)); not S Lambda sqrt(Delta)/(2 omega)."""
    rate = leading(reduced["Thdot"].subs({S: 0, Th: 0}), 1)   # O(sqrt Delta)
    tau = 1 / (rate * eps)
    assert sp.simplify(tau - S * Lam / (2 * reduced["omega"])) == 0
    assert sp.simplify(tau - 7 * sp.sqrt(sp.pi) * (23 * lam + 32) / (72 * sp.sqrt(10) * eps)) == 0
    assert sp.simplify(tau - S * Lam * eps / (2 * reduced["omega"])) != 0


def test_generated_model_is_LTV(reduced):
    """tau dpsi/dt = (S/2)(cos 2psi/cos Theta - Lambda), tau dTheta/dt = -S sin Theta sin 2psi + cos 3Theta,
    exactly, at leading order in sqrt(Delta)."""
    tau = S * Lam / (2 * reduced["omega"])
    lp = leading(tau * reduced["Psdot"], 0)
    lt = leading(tau * reduced["Thdot"], 0)
    assert sp.simplify(lp - S / 2 * (sp.cos(2 * psi) / sp.cos(Th) - Lam)) == 0
    assert sp.simplify(sp.expand_trig(lt - (-S * sp.sin(Th) * sp.sin(2 * psi) + sp.cos(3 * Th)))) == 0


def test_rotation_sign_convention(reduced):
    """Pure vorticity (s -> 0 at fixed omega) turns the shape with dpsi/dt = -omega (clockwise for shear)."""
    om = sp.Symbol("omega_z", positive=True)
    model = build_model(TruncationKey(2, symmetric_only=True))
    drift, _ = symbolic_drift(model, reduced["a"], 0, om)
    dPs = [sp.diff(x, psi) for x in reduced["a"]]
    Psdot = sp.simplify(sum(d * t for d, t in zip(drift, dPs)) / sp.simplify(sum(t * t for t in dPs)))
    assert sp.simplify(Psdot + om) == 0


def test_l2_tension_formula(reduced):
    """With only l = 2 and the quadratic area, sigma_bar = -6 + (5/2)(eta r0^3/kappa) a.e/|a|^2: the generated
    tension agrees at leading order (the cubic area adds O(sqrt Delta) relative corrections)."""
    a = reduced["a"]
    e_vec = [4 * sp.sqrt(sp.pi / 15) * reduced["s"], 0, 0]
    expected = -6 + sp.Rational(5, 2) * sum(x * y for x, y in zip(a, e_vec)) / sum(x * x for x in a)
    diff = sp.simplify(reduced["sigma"] - expected)
    # sigma ~ S/sqrt(Delta); the difference is O(1), i.e. relative O(sqrt Delta)
    leading(diff * eps, 1)  # asserts the eps^-1 and eps^0 terms of diff*eps (i.e. O(1/eps) in diff) vanish


def _trajectory_errors(Delta, S_val, Lam_val, lam_val, t_end, outdir):
    import numpy as np
    from scipy.integrate import solve_ivp
    from codegen.emit import emit
    from harmonicvesicle.kernels.loader import load_kernel
    from harmonicvesicle.reduced.models import ltv_polar
    k = load_kernel(emit(TruncationKey(2, symmetric_only=True), outdir))
    e = np.sqrt(Delta)
    s = 3 * np.sqrt(3) * Delta * S_val / (14 * np.pi)                         # kappa = eta = r0 = 1
    om = s * Lam_val * 8 * np.sqrt(30 * np.pi) / ((23 * lam_val + 32) * e)
    tau = S_val * Lam_val / (2 * om)
    Th0, ps0 = 0.3, 0.2
    u0 = e / np.sqrt(2) * np.array([np.cos(Th0) * np.sin(2 * ps0), -np.sin(Th0), np.cos(Th0) * np.cos(2 * ps0)])
    ts = np.linspace(0, t_end, 41)
    sol = solve_ivp(lambda t, u: k.drift(u, s, om, lam_val, 1.0, 1.0, 1.0), (0, t_end * tau), u0,
                    t_eval=ts * tau, rtol=1e-11, atol=1e-14 * e, method="DOP853")
    ref = solve_ivp(lambda t, y: ltv_polar(y[0], y[1], S_val, Lam_val), (0, t_end), [Th0, ps0], t_eval=ts,
                    rtol=1e-11, atol=1e-13, method="DOP853")
    u = sol.y
    Th = np.arcsin(-u[1] / np.linalg.norm(u, axis=0))
    ps = np.unwrap(np.arctan2(u[0], u[2])) / 2
    return max(np.max(np.abs(Th - ref.y[0])), np.max(np.abs(ps - ref.y[1])))


def test_kernel_trajectory_follows_LTV(tmp_path):
    """A trajectory of the emitted kernel (time in units of tau = S Lambda/(2 omega)) follows the LTV model of
    harmonicvesicle.reduced over 4 tau; the difference is the O(sqrt Delta) correction of the full model
    (cubic area times flow tension), so it halves when Delta is divided by 4 (ratio 2 +- 30%, the
    O(Delta) remainder at sqrt(Delta) <= 0.02) and is below 5 sqrt(Delta) rad."""
    pytest.importorskip("harmonicvesicle.reduced.models")
    errs = [_trajectory_errors(D, 1.5, 0.8, 1.0, 4.0, str(tmp_path)) for D in (4e-4, 1e-4)]
    assert errs[0] < 5 * 2e-2 and errs[1] < 5 * 1e-2
    assert abs(errs[0] / errs[1] / 2 - 1) < 0.3, errs
