"""The exact energy as a model option (``model.energy = "exact"``) and the energy monitor of expanded runs.

References: the numpy quadrature of harmonicvesicle.model.exact_geometry (independent of the compiled one the
integrators use), a direct minimisation of the exact energy on the exact area (BFGS on the area-scaled
parametrisation, no dynamics, no mobility), central finite differences, and the run stage's own records.
"""

import math
import textwrap

import numpy as np
import pytest
import xarray as xr
from scipy.optimize import brentq, minimize

from codegen.keys import TruncationKey
from harmonicvesicle.model.exact_geometry import ExactGeometry
from harmonicvesicle.solvers import ENERGY_EXPANSION_INVALID, integrate_deterministic
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.runtime.run import RunFailedError, run_scene
from harmonicvesicle.config.scene import load_scene, with_output
from harmonicvesicle.model.spectral import (model_area_hessian_times, model_gradients, model_project, model_values,
                                      problem_from_kernel, sphere_state)

DELTA = 0.64


def _problem(q, cache, *, energy="exact", symmetric=True, thermal=0.0, delta=DELTA):
    key = TruncationKey(q, odd=not symmetric, symmetric_only=symmetric)
    return problem_from_kernel(kernel_for(key, cache), viscosity_contrast=1.0, thermal=thermal, excess_area=delta,
                               energy=energy)


def test_model_functions_are_the_exact_geometry(cache):
    """With exact geometry the integrators' functions are the exact ones: gradients equal the numpy
    quadrature's (1e-12 of their size), the projection lands on the exact area (1e-13 relative), the
    area-Hessian product equals central differences of the numpy gradient (h = 1e-5: error ~1e-9)."""
    P = _problem(4, cache, symmetric=False)
    g = ExactGeometry(P.modes, P.geometry[0].shape[1], P.geometry[1].shape[2])
    rng = np.random.default_rng(2)
    l = P.modes[:, 0]
    u = sphere_state(P) + rng.normal(size=P.n_modes) * 0.03 / (l * l)
    ge, ga = np.empty(P.n_modes), np.empty(P.n_modes)
    model_gradients(u, *P.tables, P.geometry, ge, ga)
    r = g.evaluate(u)
    assert np.max(np.abs(ge - r.grad_energy)) < 1e-12 * np.max(np.abs(r.grad_energy))
    assert np.max(np.abs(ga - r.grad_area)) < 1e-12 * np.max(np.abs(r.grad_area))
    A, F = model_values(u, *P.tables, P.geometry, P.area_constant, P.energy_constant)
    assert abs(A - r.area) < 1e-13 * r.area and abs(F - r.energy) < 1e-13 * r.energy
    v = rng.normal(size=P.n_modes)
    hv = np.empty(P.n_modes)
    model_area_hessian_times(u, v, *P.tables, P.geometry, hv)
    h = 1e-5
    fd = (g.evaluate(u + h * v).grad_area - g.evaluate(u - h * v).grad_area) / (2 * h)
    assert np.max(np.abs(hv - fd)) < 1e-7 * np.max(np.abs(fd))
    x = u.copy()
    res = model_project(x, P.gamma * ga, *P.tables, P.geometry, P.area_constant, P.area0, 1e-15)
    assert abs(res) < 1e-13 * P.area0 and abs(g.evaluate(x).area - P.area0) < 1e-13 * P.area0


def _direct_minimum(P):
    """Minimise the exact F on the exact area A0 without dynamics: u = s(w) D w with s(w) the scale that puts
    D w on A0 (Brent), BFGS over w with the analytic gradient D s [grad F - (grad F . v)/(grad A . v) grad A]
    (v = D w; D = 6/(l(l+1)) preconditions the l^4 stiffness). Returns the state and the tension
    -(grad F . Gamma grad A)/(grad A . Gamma grad A)."""
    g = ExactGeometry(P.modes)
    l = P.modes[:, 0].astype(float)
    D = 6.0 / (l * (l + 1))

    def area(x):
        try:
            return g.values(x)[0]
        except ValueError:                  # not a radial graph: beyond the surface
            return math.inf

    def scale(w):
        v = D * w
        hi = 0.5
        while area(hi * v) < P.area0:
            hi *= 1.25
        return brentq(lambda s: area(s * v) - P.area0, 0.0, hi, xtol=1e-15, rtol=1e-15)

    def fg(w):
        v = D * w
        s = scale(w)
        r = g.evaluate(s * v)
        return r.energy, D * s * (r.grad_energy - np.dot(r.grad_energy, v) / np.dot(r.grad_area, v) * r.grad_area)

    res = minimize(fg, sphere_state(P) / D, jac=True, method="BFGS", options={"gtol": 1e-10, "maxiter": 3000})
    u = scale(res.x) * D * res.x
    r = g.evaluate(u)
    sig = -np.dot(r.grad_energy, P.gamma * r.grad_area) / np.dot(r.grad_area, P.gamma * r.grad_area)
    return u, sig, r.energy


def _u4(P, u):
    return math.sqrt(float(np.sum(u[P.modes[:, 0] == 4] ** 2)))


def _relaxed(q, cache, prev=None):
    """Relaxation at zero flow with the exact energy (lawson_dp5) at q_max q (the noise-free truncation), from
    the previous truncation's ground state ``prev`` = (P, u) where given (a shorter transient)."""
    P = _problem(q, cache)
    u0 = sphere_state(P)
    if prev is not None:
        for i, lm in enumerate(map(tuple, P.modes)):
            j = [k for k, lm2 in enumerate(map(tuple, prev[0].modes)) if lm2 == lm]
            u0[i] = prev[1][j[0]] if j else 0.0
    r = integrate_deterministic(P, u0, np.array([0.0, 40.0, 80.0]))
    assert r.ok, r.message
    u = r.u[0, -1]
    A, F = model_values(u, *P.tables, P.geometry, P.area_constant, P.energy_constant)
    return dict(P=P, u=u, sigma=r.sigma[0, -1], F=F, A=A, u4=_u4(P, u),
                change=max(abs(r.sigma[0, -1] - r.sigma[0, -2]), float(np.max(np.abs(r.u[0, -1] - r.u[0, -2])))))


@pytest.fixture(scope="module")
def ground_states(cache):
    """The relaxed states at q_max 2 and 4 (the q_max 6 one is computed by the slow convergence test)."""
    out = {2: _relaxed(2, cache)}
    out[4] = _relaxed(4, cache, (out[2]["P"], out[2]["u"]))
    return out


@pytest.mark.slow
def test_exact_ground_state_converges_in_q_max(ground_states, cache):
    """Delta = 0.64: the relaxed state is stationary (the last doubling of time changes it by < 1e-9), its
    exact area is A0 to 1e-13, and tension, energy and |u_4| converge in q_max: q 4 -> 6 moves them by
    2.7e-4, 6e-6 kappa and 1.4e-4 (measured); tolerances 1e-3, 1e-4 and 1e-3. The values are those of the
    independent check quoted in docs/numerics.md (tension -5.0, F 28.57 kappa, |u_4| 0.066); q_max 2 has no
    l = 4 and a tension -6.46. Slow (the q_max 6 relaxation, about 20 s); the default run checks q_max 2 and 4
    against the direct minimisation (below) and their stationarity and area."""
    gs = {**ground_states, 6: _relaxed(6, cache, (ground_states[4]["P"], ground_states[4]["u"]))}
    for q in (2, 4, 6):
        assert gs[q]["change"] < 1e-9
        assert abs(gs[q]["A"] - gs[q]["P"].area0) < 1e-13 * gs[q]["P"].area0
    assert abs(gs[6]["sigma"] - gs[4]["sigma"]) < 1e-3
    assert abs(gs[6]["F"] - gs[4]["F"]) < 1e-4
    assert abs(gs[6]["u4"] - gs[4]["u4"]) < 1e-3
    assert abs(gs[6]["sigma"] + 5.006) < 5e-3 and abs(gs[6]["F"] - 28.5695) < 1e-3 and abs(gs[6]["u4"] - 0.0662) < 1e-3
    assert abs(gs[2]["sigma"] - gs[4]["sigma"]) > 1.0          # l = 4 matters at this excess area


@pytest.mark.parametrize("q", [2, 4])
def test_exact_ground_state_agrees_with_direct_minimisation(ground_states, q):
    """The integrator's relaxed state against the direct minimisation: tension to 1e-6, |u_4| and every mode
    to 1e-6, energy to 1e-9 kappa (measured: 1e-9, 6e-10; the minimiser stops at a gradient ~1e-7); the relaxed
    state stationary (the last doubling of time changes it by < 1e-9) and on the exact area to 1e-13."""
    gs = ground_states[q]
    assert gs["change"] < 1e-9
    assert abs(gs["A"] - gs["P"].area0) < 1e-13 * gs["P"].area0
    u, sig, F = _direct_minimum(gs["P"])
    assert abs(sig - gs["sigma"]) < 1e-6
    assert np.max(np.abs(u - gs["u"])) < 1e-6
    assert abs(F - gs["F"]) < 1e-9


SCENE = """
name = "energy monitor"
[vesicle]
radius_um = 10.0
excess_area = 0.64
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 10.0
temperature_K = 295.0
[[flow]]
duration_s = 100.0
S = 30.0
Lambda = 0.57
[model]
q_max = 3
noise = true
{model}
[run]
ensemble = 2
seed = 1
sample_interval_s = 1.0
chunk_samples = 40
{run}
[output]
path = "out.nc"
q_obs = 6
"""


def _scene(tmp_path, model="", run=""):
    p = tmp_path / "scene.toml"
    p.write_text(textwrap.dedent(SCENE.format(model=model, run=run)))
    return with_output(load_scene(p), str(tmp_path / "out.nc"))


def test_monitor_stops_an_expanded_run_outside_its_validity(tmp_path, cache, capsys):
    """Cubic energy at Delta = 0.64: the expansion is off by more than 1 kT at once (its ground-state error
    is 0.4-0.7 kappa); with a 1 kT bound every realisation stops at its first sample with status
    energy_expansion_invalid, the run fails (exit 1 in the CLI) naming the time, the value and the advice,
    and the records up to then are in the file, with the error recorded."""
    sc = _scene(tmp_path, model='energy = "expanded"', run="max_energy_error_kT = 1.0")
    with pytest.raises(RunFailedError) as ei:
        run_scene(sc, cache_dir=cache)
    msg = str(ei.value)
    assert ei.value.path == tmp_path / "out.nc"
    assert "expanded energy differs from the exact one (at equal true area) by" in msg and "kT" in msg and "model.energy = 'exact'" in msg
    with xr.open_dataset(tmp_path / "out.nc") as ds:
        assert np.all(ds["realization_status"].values == ENERGY_EXPANSION_INVALID)
        assert "energy_expansion_error" in ds and ds["energy_expansion_error"].attrs["units"] == "1"
        assert "in units of kT" in ds["energy_expansion_error"].attrs["long_name"]
    assert "stopped at t =" in capsys.readouterr().err


def test_monitor_warns_and_records(tmp_path, cache, capsys):
    """Action "warn": the run goes on to the end, says once per realisation that the bound was exceeded,
    and records the error at every sample; its largest value is in the summary and above the bound."""
    sc = _scene(tmp_path, model='energy = "expanded"', run='max_energy_error_kT = 1.0\nenergy_error_action = "warn"')
    path = run_scene(sc, cache_dir=cache)
    err = capsys.readouterr().err
    assert err.count("exceeded the energy bound") == 2
    with xr.open_dataset(path) as ds:
        de = ds["energy_expansion_error"].values
        assert np.all(np.isfinite(de)) and np.all(ds["realization_status"].values == 0)
        assert np.all(ds["energy_expansion_error_max"].values > 1.0)
        assert np.allclose(ds["energy_expansion_error_max"].values, np.max(np.abs(de), axis=1))


def test_exact_scene_runs_on_the_exact_area(tmp_path, cache):
    """model.energy = "exact": the run holds the exact area (the expanded area of its shapes differs, and is
    recorded), the monitor does not stop it, and the file says which energy it used."""
    sc = _scene(tmp_path, model='energy = "exact"', run="max_energy_error_kT = 1.0")
    path = run_scene(sc, cache_dir=cache)
    with xr.open_dataset(path) as ds:
        assert "exact geometry" in ds.attrs["energy_model"]
        assert np.all(ds["realization_status"].values == 0)
        da = ds["area_expansion_error"].values
        assert np.all(np.isfinite(da)) and np.max(np.abs(da)) > 1e-4     # the cubic area is not the exact one
