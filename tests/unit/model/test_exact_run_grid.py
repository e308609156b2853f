"""The run-time grid of a noisy exact-geometry run (tolerance noisy_grid_tolerance, 1e-4 at the default step
rule) samples what the noise-free grid (1e-10) samples: on common random numbers the second moments per degree
of a noisy run differ by less than the grid's own tolerance, at rest and in the default scene's shear."""

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model import exact_grid, noisy_grid_tolerance, problem_from_kernel, sphere_state
from harmonicvesicle.model.spectral import EXACT_GRID_TOL, EXACT_GRID_TOL_NOISY, with_exact_geometry
from harmonicvesicle.solvers import FlowProtocol, max_stable_step, simulate_ensemble


def test_noisy_tolerance_follows_the_step_rule():
    assert noisy_grid_tolerance(0.02) == pytest.approx(1e-4) == EXACT_GRID_TOL_NOISY
    assert noisy_grid_tolerance(0.002) == pytest.approx(1e-5)


@pytest.mark.parametrize("rate", [0.0, 2.268])
def test_run_grid_samples_the_fine_grid_law(cache, rate):
    k = kernel_for(TruncationKey(4), notify=None)
    base = problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.04, excess_area=0.64)
    run = problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.04, excess_area=0.64, energy="exact")
    fine = with_exact_geometry(base, exact_grid(base, EXACT_GRID_TOL))
    n_run, n_fine = [(P.geometry[0].shape[1], P.geometry[1].shape[2]) for P in (run, fine)]     # (n_theta, n_phi)
    assert n_run[0] < n_fine[0] and n_run[1] < n_fine[1], (n_run, n_fine)     # the check compares two grids
    h = max_stable_step(base) / 2
    t_end = round(20.0 / h) * h
    u0 = np.repeat(sphere_state(run)[None], 4, axis=0)
    flow = FlowProtocol.constant(rate, rate)
    l = run.modes[:, 0]
    moments = []
    for P in (run, fine):
        r = simulate_ensemble(P, u0, t_end=t_end, step=h, flow=flow, seed=3, scheme="exp_heun", batched=False)
        assert np.all(r.status[:, 0] == 0)
        u = r.u[:, r.u.shape[1] // 4:]
        moments.append(np.array([np.mean(np.sum(u[..., l == d] ** 2, axis=-1)) for d in (2, 3, 4)]))
    rel = (moments[0] - moments[1]) / moments[1]
    # measured: <= 6e-7 (q_max 4 and 6, 8 realisations over 40 t_kappa)
    assert np.all(np.abs(rel) < EXACT_GRID_TOL_NOISY), rel
