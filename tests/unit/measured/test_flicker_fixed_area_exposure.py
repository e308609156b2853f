"""The camera's integration time in the fixed-area law (flicker_fixed_area.fixed_area_moments with a camera;
docs/flicker.md).

The law's exposed variance is the tension integral of each Gaussian law's exposed variance, int w v_l(s)
E(tau_e/tau_l(s)) / int w. Oracles:

* tau_e -> 0: the instantaneous law (fixed_area_moments without a camera).
* the first order in tau_e, exactly: a stationary diffusion's time average over tau_e has the variance
  C(0) - (tau_e/3) D + O(tau_e^2), D the diffusion coefficient of the coordinate (<(x(t) - x(0))^2> = 2 D t at
  short t). Along the tension line v_l(s)/tau_l(s) = mu_l = Gamma_l kT/(eta R^3) for every s, so the law's slope is
  -mu_l/3 exactly; the constrained dynamics diffuses on the surface A = Delta, with the mobility projected
  (W = Gamma grad A, docs/flicker.md): D_i = mu_i - mu_i^2 g_i^2/sum_j mu_j g_j^2, g = grad A, whose mean is taken
  with the exact samples of the law (ray_samples). The difference is the model's error at first order.
"""

from __future__ import annotations

import math

import numpy as np

from harmonicvesicle.measured.flicker import Camera, mobility
from harmonicvesicle.measured.flicker_fixed_area import fixed_area_moments, ray_samples

KT_J = 1.380649e-23 * 295.0
CAM = dict(viscosity_mPa_s=1.0, viscosity_contrast=1.0, temperature_K=295.0)
R_UM = 10.0


def _mu(l):
    """mu_l = Gamma_l kT/(eta R^3) [1/s] (the leading-order mobility of a mode, lambda 1, eta 1 mPa s)."""
    return mobility(l, 1.0) * KT_J / (1e-3 * (R_UM * 1e-6) ** 3)


def test_the_exposed_law_tends_to_the_instantaneous_law_and_its_slope_is_the_mixtures_mu_over_3():
    """At tau_e = 1e-9 s the exposed variance equals the law's to 1e-8 relative; at 1e-4 s (l = 6 relaxes in
    0.13 s) (V(0) - V(tau_e)) 3/tau_e equals mu_l within 1e-3 relative (the tension integral's first order)."""
    for delta in (0.01, 0.03, 0.1):
        base = fixed_area_moments(25.0, delta, 6)
        tiny = fixed_area_moments(25.0, delta, 6, camera=Camera(1e-9, **CAM), radius_um=R_UM)
        assert np.allclose(tiny.variance, base.variance, rtol=1e-8, atol=0)
        te = 1e-4
        short = fixed_area_moments(25.0, delta, 6, camera=Camera(te, **CAM), radius_um=R_UM)
        slope = (base.variance - short.variance) * 3.0 / te
        assert np.allclose(slope, _mu(base.degrees), rtol=1e-3, atol=0), (delta, slope / _mu(base.degrees))


def test_the_exposed_laws_first_order_against_the_exact_projected_diffusion():
    """The exact first order (module docstring) from 4 x 10^5 exact samples of the law (kappa 25 kT, q_max 6, 45
    modes) at Delta 0.01, 0.03, 0.1: per degree the projected diffusion D_l/mu_l = 1 - E[mu_i g_i^2/sum mu g^2] is
    printed (the law's slope has 1: its relative error at first order is E[...]); required: D_l/mu_l in (0, 1) and
    the shares mu_i g_i^2/sum mu g^2 summing to 1 over the 45 modes in every sample (the projection removes one
    direction)."""
    for delta in (0.01, 0.03, 0.1):
        u2, p, deg = ray_samples(25.0, delta, 6, n=400_000, seed=7)
        l = deg.astype(float)
        mu = _mu(l)
        alpha = (l - 1.0) * (l + 2.0) / 2.0
        g2 = 4.0 * alpha ** 2 * u2                                   # (dA/du_i)^2
        share = mu * g2 / np.sum(mu * g2, axis=1, keepdims=True)     # mu_i g_i^2 / sum_j mu_j g_j^2
        assert np.allclose(share.sum(axis=1), 1.0, rtol=1e-12)
        mean = p @ share / p.sum()
        rows = []
        for d in range(2, 7):
            sel = deg == d
            e = float(np.mean(mean[sel]))
            rows.append(f"l {d}: D/mu {1 - e:.4f}")
            assert 0 < e < 1
        print(f"Delta {delta}: " + ", ".join(rows))
