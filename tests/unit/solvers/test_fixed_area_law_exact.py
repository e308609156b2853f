"""The integrators sample the fixed-area law with exact geometry (``model.energy = "exact"``).

The law p(u) ~ delta(A(u) - A0) exp(-F(u)/kT), A and F the exact area and Helfrich energy, is sampled
without dynamics by tests/fixed_area_law_exact.py (the ray chain of studies/fixed_area_reference.py with the
exact area's root along each ray). Its density is checked first against an independent numpy
computation (root by Brent on the numpy quadrature, dA/dt by central differences). Then ``simulate_ensemble``
with exact geometry (exp_euler and exp_heun, zero flow, Delta = 0.64, kappa = 25 kT, q_max = 4 with odd
modes: 21 modes) must agree with it per degree within the tolerance of tests/unit/solvers/test_fixed_area_law.py
(4 combined standard errors plus the scheme's measured O(h) bias).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from fixed_area_reference import _initial_w, default_scales
from fixed_area_law_exact import _log_density_exact, ray_mcmc_exact
from harmonicvesicle.model.exact_geometry import ExactGeometry
from harmonicvesicle.solvers import max_stable_step
from harmonicvesicle.model.spectral import problem_from_kernel
from test_fixed_area_law import _law_check, _report

DELTA, KT = 0.64, 0.04


@pytest.fixture(scope="module")
def problem(cache):
    k = kernel_for(TruncationKey(4), notify=None)
    return problem_from_kernel(k, viscosity_contrast=1.0, thermal=KT, excess_area=DELTA, energy="exact")


def test_exact_ray_density_against_numpy(problem):
    """log p(w) of the chain against Brent's root of the numpy quadrature's area along the ray, dA/dt by
    central differences (h = 1e-6 t: error ~1e-10 relative) and the numpy energy: to 1e-7 absolute."""
    P = problem
    g = ExactGeometry(P.modes, P.geometry[0].shape[1], P.geometry[1].shape[2])
    n = P.n_modes
    scales = default_scales(P)
    W = _initial_w(P, np.random.default_rng(4), 6)
    x, y, ga, info = np.empty(n), np.empty(n), np.empty(n), np.empty(2)
    for w in W:
        lp = _log_density_exact(w, scales, P.quad, P.geometry, P.area0, 1 / KT, 8 * math.pi, x, y, ga, info)
        v = scales * w
        t = brentq(lambda s: g.values(s * v)[0] - P.area0, 0.2 * info[0], 2.0 * info[0], xtol=1e-15, rtol=1e-15)
        h = 1e-6 * t
        dadt = (g.values((t + h) * v)[0] - g.values((t - h) * v)[0]) / (2 * h)
        F = g.values(t * v)[1]
        ref = (n - 1) * math.log(t) - math.log(dadt) - (F - 8 * math.pi) / KT
        assert abs(info[0] - t) < 1e-12 * t
        assert abs(lp - ref) < 1e-7, (lp, ref)
        assert 0.3 < info[1] < 3.0        # on the small-deformation sheet


def _reference(P, n_chains, n_steps, n_burn, seed):
    ref = ray_mcmc_exact(P, n_chains=n_chains, n_steps=n_steps, n_burn=n_burn, seed=seed)
    assert np.all(np.abs(ref.drift_z) < 5), ref.drift_z               # stationary production
    assert ref.slope_min > 0.3, ref.slope_min                         # no state near a fold of the area
    return ref


@pytest.mark.slow
def test_exact_fixed_area_law_q4(problem):
    """exp_euler and exp_heun at h = max_stable_step/4 (the run's zero-flow step) within tolerance at
    l = 2, 3, 4 (a shorter version of the slow test below: 16 chains, 8 realisations over 100 t_kappa;
    the tolerance, from the measured standard errors, is wider accordingly). Slow too: about 100 s of CPU
    even shortened (the exact energy's chain and integrator); the default run keeps the exact ray density
    against numpy (above) and the law of the same schemes with the expanded energy (test_fixed_area_law.py)."""
    P = problem
    ref = _reference(P, 16, 8000, 4000, 51)
    res = _law_check(P, ref, h=max_stable_step(P) / 4, settings=("full", "heun"), n_real=8, t_run=100.0,
                     t_burn=10.0, seed=52)
    for s, r in res.items():
        assert np.all(np.abs(r["dev"]) < r["tol"]), (s, _report(r))
        assert np.all(r["rel_tol"] < 0.15), (s, _report(r))           # the check has power


@pytest.mark.slow
def test_exact_fixed_area_law_q4_long(problem):
    """The same at the statistics of the expanded-energy tests (32 chains x 40000 steps, 16 realisations
    over 400 t_kappa)."""
    P = problem
    ref = _reference(P, 32, 40_000, 10_000, 61)
    res = _law_check(P, ref, h=max_stable_step(P) / 4, settings=("full", "heun"), n_real=16, t_run=400.0,
                     seed=62)
    for s, r in res.items():
        assert np.all(np.abs(r["dev"]) < r["tol"]), (s, _report(r))
