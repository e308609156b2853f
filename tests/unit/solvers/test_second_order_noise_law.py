"""The fixed-area law with the second-order mobility M(u) (solvers.second_order_noise), against the exact law.

The target delta(A - A0) exp(-F/kT) does not depend on the mobility, so the reference is the leading-order
tests' own Markov chain (studies/fixed_area_reference.ray_mcmc; tests/fixed_area_law_exact.ray_mcmc_exact for
the exact energy) and the tolerance theirs (tests/unit/solvers/test_fixed_area_law.py: per degree 4 combined
standard errors plus the scheme's O(h) bias measured on common Brownian paths at h and 2h). Zero flow,
Delta 0.64, kappa = 25 kT, lambda 1, h = max_stable_step / 2. The same comparison gives the zero-flow variances
per degree of second order against those of leading order (both against one law).

Measured: each degree's deviation from the chain as a signed fraction of its tolerance, l = 2, 3, ... (the tests
print it with -s; ``python -m pytest -q -n 0 --runslow -s tests/unit/solvers/test_second_order_noise_law.py -k
<case>``), 16 realisations over 200 t_kappa, and the case's run time (two threads on two cores shared with
other jobs, load average 2 to 4):

    case                 exp_euler                          exp_heun                           run time
    q_max 2, expanded    -0.30                              0.09                               9 s
    q_max 4, expanded    0.25, -0.12, -0.33                 -0.31, 0.33, 0.01                  39 s
    q_max 6, expanded    0.26, -0.25, -0.05, -0.27, 0.39    -0.27, 0.05, -0.05, 0.34, 0.75     195 s
    q_max 2, exact       -0.33                              0.37                               63 s
    q_max 4, exact       -0.03, -0.04, -0.02                -0.27, 0.14, 0.07                  330 s
    q_max 6, exact       0.22, -0.16, -0.25, 0.22, -0.23     -0.08, -0.02, -0.22, 0.44, 0.32    859 s (load 2)

Zero-flow variances, second order minus leading order over their tolerance: -0.03, -0.02, -0.06 (25 s). Every
case is within tolerance; the largest fraction is 0.75 (exp_heun, q_max 6, l = 6).

The frozen-mobility scheme (``ito_tension="frozen_mobility"``: M(u) without div(P M)'s shape derivatives) is
biased, but not resolvably at the setting above: against the full scheme on common paths its bias at q_max 4,
Delta 0.64 is +0.14 % at l = 4 (0.6 of one scheme's standard error at 16 x 200 t_kappa; ``python
studies/frozen_mobility_bias.py``): 3 standard errors beyond the tolerance need a bias of about 10, some 300 times
the statistics there. The study's best-resolved point inside the mobility validity map is q_max 4, Delta 1.5,
kT/kappa 0.1 (+0.38 % at l = 4, 4.1 standard errors at 16 x 200 t_kappa); there
``test_frozen_mobility_scheme_fails_the_fixed_area_law`` measured (with -s): the full scheme within 0.28, 0.15,
0.24 of its tolerance, the frozen one at l = 4 +0.45 % against a tolerance of 0.28 % (1.62 tolerances, 3.3
combined standard errors beyond it; at l = 2 -0.08 %, 0.92 of its tolerance). Run time 357 s on one thread
(NUMBA_NUM_THREADS=1; 272 s of CPU), load average 3.6 to 6.9 on two cores.
"""

import sys
import os

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model import problem_from_kernel
from harmonicvesicle.solvers import max_stable_step
from fixed_area_reference import ray_mcmc
from test_fixed_area_law import _law_check, _reference as _scaled_reference, _report

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
DELTA, KT = 0.64, 0.04


def _problem(q, energy="expanded", hydrodynamics="second", thermal=KT, delta=DELTA):
    k = kernel_for(TruncationKey(q, hydrodynamics=hydrodynamics), notify=None)
    return problem_from_kernel(k, viscosity_contrast=1.0, thermal=thermal, excess_area=delta, energy=energy)


def _reference(P):
    if P.exact:
        from fixed_area_law_exact import ray_mcmc_exact

        return ray_mcmc_exact(P, n_chains=16, n_steps=8000, n_burn=4000, seed=51)
    return ray_mcmc(P, n_chains=32, n_steps=40_000, n_burn=10_000, seed=21)


def _print_fractions(label, r):
    """The measured deviation per degree as a fraction of its tolerance (signed) and in % (shown with -s)."""
    print(f"{label}: dev/tol {np.round(r['dev'] / r['tol'], 2).tolist()}, {_report(r)}")


@pytest.mark.slow
@pytest.mark.parametrize("q,energy", [(q, e) for e in ("expanded", "exact") for q in (2, 4, 6)])
def test_second_order_noise_samples_the_fixed_area_law(q, energy):
    """exp_euler and exp_heun with M(u): every degree within the leading-order tests' tolerance of the chain."""
    P = _problem(q, energy)
    assert P.second_order
    ref = _reference(P)
    assert np.all(np.abs(ref.drift_z) < 5), ref.drift_z
    res = _law_check(P, ref, h=max_stable_step(P) / 2, settings=("full", "heun"), n_real=16, t_run=200.0, seed=22)
    for s, r in res.items():
        _print_fractions(f"q_max {q} {energy} {s}", r)
        assert np.all(np.abs(r["dev"]) < r["tol"]), (s, _report(r))


@pytest.mark.slow
def test_zero_flow_variances_per_degree_equal_leading_order():
    """q_max 4: the per-degree sum_m <u_lm^2> of second order and of leading order (exp_heun, independent noise)
    agree within 4 combined standard errors plus both measured O(h) biases (same law, other mobility)."""
    out = {}
    for hyd in ("leading", "second"):
        P = _problem(4, hydrodynamics=hyd)
        ref = _reference(P)
        out[hyd] = _law_check(P, ref, h=max_stable_step(P) / 2, settings=("heun",), n_real=16, t_run=200.0,
                              seed=31 if hyd == "leading" else 32)["heun"]
    a, b = out["leading"], out["second"]
    diff = a["dev"] - b["dev"]
    tol = 4 * np.hypot(a["se"], b["se"]) + np.abs(a["bias"]) + np.abs(b["bias"])
    print(f"second - leading order: diff/tol {np.round(-diff / tol, 2).tolist()}")
    assert np.all(np.abs(diff) < tol), (diff, tol)


@pytest.mark.slow
def test_frozen_mobility_scheme_fails_the_fixed_area_law():
    """The leading-order scheme with M(u) substituted (ito_tension="frozen_mobility": div(P M) without the shape
    derivatives of M) misses the law where the full scheme samples it: q_max 4, Delta 1.5, kT/kappa 0.1 (inside
    the mobility validity map; where studies/frozen_mobility_bias.py finds its bias best resolved), exp_euler on
    common Brownian paths, 32 realisations over 1600 t_kappa, the pilot-scaled chain (32 x 600 000 states). The
    full scheme is within tolerance at every degree; the frozen one is above it at l = 4 (module docstring)."""
    P = _problem(4, thermal=0.1, delta=1.5)
    ref = _scaled_reference(P, 32, 600_000, 61)
    res = _law_check(P, ref, h=max_stable_step(P) / 2, settings=("full", "frozen_mobility"), n_real=32,
                     t_run=1600.0, seed=62)
    full, frozen = res["full"], res["frozen_mobility"]
    for s, r in res.items():
        margin = (np.abs(r["dev"]) - r["tol"]) / np.hypot(r["se"], ref.se)
        _print_fractions(s, r)
        print(f"{s}: (|dev| - tol) / combined se {np.round(margin, 2).tolist()}")
    assert np.all(np.abs(full["dev"]) < full["tol"]), _report(full)
    assert frozen["dev"][2] > frozen["tol"][2], _report(frozen)
