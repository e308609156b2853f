"""exp_euler samples the fixed-area law of the model it integrates (physics.md section 3).

At zero flow the noisy model must sample p(u) ~ delta(A(u) - A0) exp(-F(u)/kT) with the cubic
(quartic) energy and the cubic (quartic) area, odd modes included. The reference is the
dynamics-free Markov chain of studies/fixed_area_reference.py; it is validated first against the closed
forms of physics.md (the l = 2 shell law; the quadratic law of the l >= 3 modes) and, for the
Jacobian of the cubic area, against a windowed delta function that uses neither its roots nor its
Jacobian. Then the integrator is compared with it: per degree, sum_m <u_lm^2> from
simulate_ensemble (ensembles of realisations, burn-in discarded, time averages) at a step h must
agree with the reference within

    tol = 4 sqrt(se_sim^2 + se_ref^2) + |m(2h) - m(h)| + 2 se(m(2h) - m(h)),

the last two terms the scheme's own O(h) bias at h (weak order 1: bias(h) = m(2h) - m(h) + O(h^2)),
measured on common Brownian paths. ``ito_tension="full"`` passes; the scheme before the fix,
``ito_tension="quadratic"``, fails at q_max = 6 (l = 4 about 3 % low; see
studies/results/fixed_area_law.md for the step dependence).
"""

import math

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from fixed_area_reference import (area_polynomial_roots, cos3T, functional_batch, l2_shell_law, paired_ensemble_means,
                            pilot_scales, quadratic_shell_law, ray_mcmc, thin_shell_law)
from harmonicvesicle.solvers import max_stable_step
from harmonicvesicle.model.spectral import functional, problem_from_kernel

DELTA, KT, LAM = 0.64, 0.04, 1.0           # excess area, kT/kappa (kappa = 25 kT), viscosity contrast


@pytest.fixture(scope="module")
def kernels(cache):
    cache = {}

    def get(q, energy_order=3):
        if (q, energy_order) not in cache:
            cache[(q, energy_order)] = kernel_for(TruncationKey(q, energy_order=energy_order), notify=None)
        return cache[(q, energy_order)]
    return get


def _problem(kernels, q, thermal=KT, excess_area=DELTA, lam=LAM, energy_order=3):
    return problem_from_kernel(kernels(q, energy_order), viscosity_contrast=lam, thermal=thermal,
                               excess_area=excess_area)


# ------------------------------------------------------------------ the reference's pieces
def test_area_polynomial_roots_against_numpy():
    """Every positive root of a2 t^2 + a3 t^3 + a4 t^4 = Delta, in order (cubic and quartic cases)."""
    rng = np.random.default_rng(0)
    for _ in range(3000):
        a2, a3, d = rng.uniform(0.1, 2.0), 2.0 * rng.normal(), rng.uniform(0.1, 2.0)
        a4 = rng.normal() if rng.random() < 0.5 else 0.0
        got = area_polynomial_roots(a2, a3, a4, d)
        c = [a4, a3, a2, 0.0, -d] if a4 else [a3, a2, 0.0, -d]
        r = np.roots(c)
        want = np.sort(r[(np.abs(r.imag) < 1e-9) & (r.real > 0)].real)
        assert got.size == want.size and np.allclose(got, want, rtol=1e-7), (a2, a3, a4, d, got, want)


def _check_functional_batch(P):
    U = np.random.default_rng(1).normal(size=(6, P.n_modes)) * 0.2
    for col, const in ((0, P.energy_constant), (1, P.area_constant)):
        want = [functional(u, *P.tables, col, const) for u in U]
        assert np.allclose(functional_batch(P, U, col), want, rtol=1e-13, atol=1e-13)


def test_functional_batch_matches_spectral(kernels):
    """The vectorised functionals of the checks equal spectral.functional (the quartic case: in the
    energy-order-4 test)."""
    _check_functional_batch(_problem(kernels, 3))


# ------------------------------------------------------------------ validation against closed forms
@pytest.mark.parametrize("thermal,delta", [(KT, DELTA), (0.2, 1.0)])
def test_chain_samples_the_l2_shell_law(kernels, thermal, delta):
    """(a) l = 2 only, quadratic area, effective cubic energy (the exact 4-sphere of physics.md's oracle):
    c = cos 3T has density ~ exp(b c) on [-1, 1]. The chain's <c>, <c^2> and the distribution function
    of c at five points agree with it within 4 standard errors (independent chains); b = 6.5 and 2.5."""
    P = _problem(kernels, 2, thermal=thermal, excess_area=delta).with_energy(cubic_area=False, effective_cubic=True)
    est = ray_mcmc(P, n_chains=32, n_steps=40_000, n_burn=5000, seed=3, thin=10)
    b, mean_c, m2, cdf = l2_shell_law(thermal, delta)
    c = cos3T(P, est.samples.reshape(-1, P.n_modes)).reshape(est.n_chains, -1)
    points = np.array([-0.5, 0.0, 0.5, 0.8, 0.95])
    stats = [c, c ** 2] + [(c <= p).astype(float) for p in points]
    want = [mean_c, m2] + list(cdf(points))
    for s, w in zip(stats, want):
        per_chain = s.mean(1)
        se = per_chain.std(ddof=1) / math.sqrt(est.n_chains)
        assert abs(per_chain.mean() - w) < 4 * se + 1e-12, (b, per_chain.mean(), w, se)
    assert est.max_roots == 1                         # a sphere: one root on every ray
    # the law is really tilted (a uniform c would have mean 0)
    assert mean_c > 0.5


def test_chain_samples_the_quadratic_law_of_higher_modes(kernels):
    """(b) Quadratic energy and area, q_max = 6: integrating the l = 2 shell out leaves
    p(u_{l>=3}) ~ (Delta - a)^(3/2) exp(-[F_{l>=3} - 6 kappa a]/kT). At kT/kappa = 0.1, Delta = 0.3 the l >= 3
    modes carry about 40 % of the excess area, so the factor (Delta - a)^(3/2) matters (it lowers the l >= 3
    variances by 2 to 14 % from the Gaussian's). Per degree sum_m <u_lm^2> and <a> of the chain agree with
    importance sampling of the closed form within 4 combined standard errors."""
    delta, thermal = 0.3, 0.1
    P = _problem(kernels, 6, thermal=thermal, excess_area=delta).with_energy(cubic_energy=False, cubic_area=False)
    est = ray_mcmc(P, n_chains=32, n_steps=30_000, n_burn=10_000, seed=5)
    degs, want, want_se, a_mean, a_se = quadratic_shell_law(P, n=1_000_000, seed=6, batch=100_000)
    assert np.array_equal(degs, est.degrees)
    for k, L in enumerate(degs):
        tol = 4 * math.hypot(est.se[k], want_se[k])
        assert abs(est.mean[k] - want[k]) < tol, (L, est.mean[k], want[k], est.se[k], want_se[k])
    # <a> from the chain: the l >= 3 area sum (l-1)(l+2)/2 u^2 is the l >= 3 degree sums weighted
    weights = (degs - 1) * (degs + 2) / 2.0
    hi = degs >= 3
    a_per_chain = est.chain_means[:, hi] @ weights[hi]
    a_chain, a_chain_se = a_per_chain.mean(), a_per_chain.std(ddof=1) / math.sqrt(est.n_chains)
    assert abs(a_chain - a_mean) < 4 * math.hypot(a_chain_se, a_se), (a_chain, a_chain_se, a_mean, a_se)
    # and the closed form is not the Gaussian: the weight (Delta - a)^(3/2) lowers the variances measurably
    gauss = np.array([thermal * (2 * L + 1) / ((L - 1) * (L + 2) * (L * (L + 1) - 6.0)) for L in degs[hi]])
    assert np.all(want[hi] < gauss - 10 * want_se[hi])


def test_chain_jacobian_of_the_cubic_area_against_a_windowed_delta(kernels):
    """(c) The cubic area (q_max = 2, cubic energy and area, kT = kappa, Delta = 0.64): the chain's first-root
    density t^{n-1}/|dA/dt| exp(-F/kT) against a windowed delta function sampled without roots or Jacobian
    (thin_shell_law). <cos 3T> and sum_m <u_2m^2> agree within 4 standard errors; the quadratic Jacobian
    2 a2 t (the cubic area's part of dA/dt left out), applied to the same chain by reweighting, would be off
    <cos 3T> by more than 4 standard errors of the check: the check resolves that factor."""
    P = _problem(kernels, 2, thermal=1.0, excess_area=DELTA)
    est = ray_mcmc(P, n_chains=32, n_steps=40_000, n_burn=5000, seed=7, thin=10)
    U = est.samples.reshape(-1, P.n_modes)
    c = cos3T(P, U).reshape(est.n_chains, -1)
    c_chain = c.mean()
    c_se = c.mean(1).std(ddof=1) / math.sqrt(est.n_chains)
    degs, m, se, extra = thin_shell_law(P, n=6_000_000, window=0.004, bracket=(0.95, 1.12), seed=8, cos3t=True)
    c_thin, c_thin_se = extra["cos3T"]
    assert extra["edge"] < 0.9                          # the window lies inside the bracket of l = 2 radii
    assert abs(c_chain - c_thin) < 4 * math.hypot(c_se, c_thin_se), (c_chain, c_se, c_thin, c_thin_se)
    assert abs(est.mean[0] - m[0]) < 4 * math.hypot(est.se[0], se[0]), (est.mean[0], est.se[0], m[0], se[0])
    quad, ci, cc, _, _ = P.tables
    a2 = (U ** 2) @ quad[:, 1]
    a3 = (U[:, ci[:, 0]] * U[:, ci[:, 1]] * U[:, ci[:, 2]]) @ cc[:, 1]
    w = (2 * a2 + 3 * a3) / (2 * a2)                    # p_quadratic-Jacobian / p (at t = 1 in u units)
    c_wrong = float((w * c.ravel()).sum() / w.sum())
    assert abs(c_wrong - c_thin) > 4 * math.hypot(c_se, c_thin_se), (c_wrong, c_thin, c_thin_se)


# ------------------------------------------------------------------ the integrator against the reference
def _law_check(P, ref, *, h, settings, n_real, t_run, t_burn=20.0, seed=0):
    """Per setting: the deviation m(h) - m_ref per degree and its tolerance (module docstring)."""
    degs, means, _ = paired_ensemble_means(P, h_fine=h, multiples=(1, 2), settings=settings, n_real=n_real,
                                           t_burn=t_burn, t_run=t_run, seed=seed)
    assert np.array_equal(degs, ref.degrees)
    out = {}
    for s in settings:
        x, x2 = means[(s, 1)], means[(s, 2)]
        m = x.mean(0)
        se = x.std(0, ddof=1) / math.sqrt(n_real)
        d = x2 - x
        bias, bias_se = d.mean(0), d.std(0, ddof=1) / math.sqrt(n_real)
        tol = 4 * np.hypot(se, ref.se) + np.abs(bias) + 2 * bias_se
        out[s] = dict(dev=m - ref.mean, tol=tol, rel=m / ref.mean - 1, rel_tol=tol / ref.mean, se=se, bias=bias)
    return out


def _report(r):
    return {k: np.round(100 * v, 3).tolist() for k, v in (("rel %", r["rel"]), ("tol %", r["rel_tol"]))}


def _reference(P, n_chains, n_steps, seed):
    pilot = ray_mcmc(P, n_chains=16, n_steps=8000, n_burn=20_000, seed=seed)
    ref = ray_mcmc(P, n_chains=n_chains, n_steps=n_steps, n_burn=20_000, seed=seed + 1,
                   scales=pilot_scales(P, pilot))
    assert np.all(np.abs(ref.drift_z) < 5), ref.drift_z                 # stationary production
    assert ref.root_ratio_min > 1.5 and ref.slope_min > 0.3             # no state near a fold of the area
    return ref


def test_exp_euler_and_exp_heun_sample_fixed_area_law_q3(kernels):
    """q_max = 3 (12 modes), full model, zero flow, h = max_stable_step/8: every degree within tolerance, for
    exp_euler and for the run's default stepper exp_heun (on common Brownian paths). The q_max 6 checks below
    (45 modes, the step at half the stability limit, the defect of the quadratic Ito tension) are slow."""
    P = _problem(kernels, 3)
    ref = ray_mcmc(P, n_chains=32, n_steps=40_000, n_burn=10_000, seed=21)
    assert np.all(np.abs(ref.drift_z) < 5)
    res = _law_check(P, ref, h=max_stable_step(P) / 8, settings=("full", "heun"), n_real=16, t_run=400.0, seed=22)
    for r in res.values():
        assert np.all(np.abs(r["dev"]) < r["tol"]), _report(r)


@pytest.fixture(scope="module")
def law_q6(kernels):
    """q_max = 6 (45 modes), kappa = 25 kT, Delta = 0.64, lambda = 1, zero flow, h = max_stable_step/2 (its
    O(h) bias measured against h_max): both settings on common Brownian paths."""
    P = _problem(kernels, 6)
    ref = _reference(P, 32, 80_000, 11)
    return _law_check(P, ref, h=max_stable_step(P) / 2, settings=("full", "quadratic", "heun"), n_real=16,
                      t_run=200.0, seed=13)


@pytest.mark.slow
def test_exp_euler_samples_fixed_area_law_q6(law_q6):
    """ito_tension="full" is within tolerance at every degree l = 2..6."""
    r = law_q6["full"]
    assert np.all(np.abs(r["dev"]) < r["tol"]), _report(r)


@pytest.mark.slow
def test_exp_heun_samples_fixed_area_law_q6(law_q6):
    """The run's default stepper (exp_heun: exp_euler's predictor, exact OU increments, the exponential
    Heun corrector of the deterministic drift) within tolerance at every degree l = 2..6."""
    r = law_q6["heun"]
    assert np.all(np.abs(r["dev"]) < r["tol"]), _report(r)


@pytest.mark.slow
def test_quadratic_ito_tension_misses_the_fixed_area_law_q6(law_q6):
    """The same check detects the defect of the scheme before the fix: ito_tension="quadratic" (the Ito
    tension applied along the quadratic area's gradient only) is out of tolerance, l = 4 low by ~3 %."""
    r = law_q6["quadratic"]
    assert np.abs(r["dev"][2]) > r["tol"][2] and r["rel"][2] < -0.015, _report(r)


@pytest.mark.slow
def test_fixed_area_law_q6_at_quarter_step(kernels):
    """The q_max = 6 check at h = max_stable_step/4 with a longer reference and longer runs: "full" within
    tolerance at every degree, "quadratic" out of it (l = 4)."""
    P = _problem(kernels, 6)
    ref = _reference(P, 64, 150_000, 41)
    res = _law_check(P, ref, h=max_stable_step(P) / 4, settings=("full", "quadratic"), n_real=16, t_run=600.0,
                     seed=43)
    r, q = res["full"], res["quadratic"]
    assert np.all(np.abs(r["dev"]) < r["tol"]), (_report(r), _report(q))
    assert np.abs(q["dev"][2]) > q["tol"][2] and q["rel"][2] < -0.015, _report(q)


@pytest.mark.slow
def test_exp_euler_samples_fixed_area_law_energy_order4(kernels):
    """Energy order 4 (quartic energy and area), q_max = 4, h = max_stable_step/4: "full" within tolerance;
    "quadratic" (reported in the assertion message) for comparison."""
    P = _problem(kernels, 4, energy_order=4)
    assert P.quartic_index.shape[0] > 0 and np.any(P.quartic_coef[:, 1] != 0)
    _check_functional_batch(P)
    ref = _reference(P, 32, 100_000, 31)
    res = _law_check(P, ref, h=max_stable_step(P) / 4, settings=("full", "quadratic"), n_real=16, t_run=400.0,
                     seed=33)
    r = res["full"]
    assert np.all(np.abs(r["dev"]) < r["tol"]), (_report(r), _report(res["quadratic"]))
