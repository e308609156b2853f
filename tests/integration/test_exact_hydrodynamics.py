"""model.hydrodynamics = "exact" behind the same scene: the run, its file and analysis, resume, refusals."""

import textwrap

import numpy as np
import pytest
import xarray as xr

from harmonicvesicle import ParameterError
from harmonicvesicle.config.scene import load_scene, with_output
from harmonicvesicle.runtime.run import run_scene

# simple shear at chi = 1 (strain rate = vorticity = 0.5/t_kappa, t_kappa = 98.2 s), Delta 0.1, q_max 2
EXACT = """
name = "exact"
[vesicle]
radius_um = 10.0
excess_area = 0.1
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 10.0
temperature_K = 295.0
[[flow]]
duration_s = {duration}
strain_rate_per_s = 0.0050911
vorticity_per_s = 0.0050911
[model]
q_max = 2
noise = false
hydrodynamics = "exact"
{degree}
[run]
sample_interval_s = 10.0
chunk_samples = 2
[output]
path = "exact.nc"
"""


def _scene(tmp_path, duration=60.0, degree="stokes_degree = 4", extra=""):
    p = tmp_path / "scene.toml"
    p.write_text(textwrap.dedent(EXACT.format(duration=duration, degree=degree)) + extra)
    return load_scene(p)


def test_an_exact_run_writes_the_same_file_and_resumes_exactly(tmp_path, cache):
    """The boundary-integral run writes the spectral runs' file (theta, A_q, tension, the analysis) with the
    integrator and the grid degree in its attributes; stopped after one chunk and resumed, it gives the records
    of the uninterrupted run exactly (a record interval is a function of the modes alone)."""
    sc = _scene(tmp_path)
    full = run_scene(with_output(sc, str(tmp_path / "full.nc")), cache_dir=cache)
    run_scene(with_output(sc, str(tmp_path / "cut.nc")), cache_dir=cache, stop_after_chunks=1)
    resumed = run_scene(with_output(sc, str(tmp_path / "cut.nc")), cache_dir=cache, resume=True)
    with xr.open_dataset(full) as a, xr.open_dataset(resumed) as b:
        assert int(a.attrs["complete"]) == 1 and a.attrs["integrator"] == "boundary_integral"
        assert "p = 4" in a.attrs["hydrodynamics"] and "model.stokes_degree" in a.attrs["hydrodynamics"]
        th = a["theta"].values.ravel()
        assert a.sizes["time"] == 6 and np.all(np.isfinite(th))
        # from the prolate start along x the shape turns towards the extensional axis (pi/4) and stays below it
        assert np.all(np.diff(th) > 0) and 0.0 < th[-1] < np.pi / 4
        # the start's l = 2 shape at rest has the tension -l(l+1) = -6; the flow stretches it towards the
        # tank-treading tension (4.63 at p 8 when settled)
        sig = a["tension"].values.ravel()
        assert -6.0 < sig[0] and np.all(np.diff(sig) > 0) and sig[-1] < 4.7
        for v in a.data_vars:
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


def test_a_run_with_the_step_chosen_by_accuracy_resumes_exactly(tmp_path, cache):
    """model.stokes_time_tolerance: the step of each record interval is chosen from the modes alone (halved
    from the stability step), so a run stopped after one chunk and resumed gives the uninterrupted records
    exactly, and the file says the tolerance. (Its accuracy: tests/unit/stokes/test_stokes_stepper.py.)"""
    _scene(tmp_path, duration=40.0)
    text = (tmp_path / "scene.toml").read_text().replace("stokes_degree = 4\n",
                                                         "stokes_degree = 4\nstokes_time_tolerance = 1e-3\n")
    (tmp_path / "tol.toml").write_text(text)
    tol = load_scene(tmp_path / "tol.toml")
    full = run_scene(with_output(tol, str(tmp_path / "full.nc")), cache_dir=cache)
    run_scene(with_output(tol, str(tmp_path / "cut.nc")), cache_dir=cache, stop_after_chunks=1)
    resumed = run_scene(with_output(tol, str(tmp_path / "cut.nc")), cache_dir=cache, resume=True)
    with xr.open_dataset(full) as a, xr.open_dataset(resumed) as b:
        assert int(a.attrs["complete"]) == 1 and "model.stokes_time_tolerance = 0.001" in a.attrs["hydrodynamics"]
        assert np.all(np.isfinite(a["theta"].values))
        for v in a.data_vars:
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


@pytest.mark.slow
def test_the_exact_runs_tank_treading_angle_is_the_free_solvers(tmp_path, cache):
    """At q_max 4 the run (its shapes read back as modes at every record) settles (600 s = 6.1 t_kappa) to the
    tank-treading angle of the free boundary-integral vesicle (docs/stokes.md: 0.675449 at Delta 0.1, chi 1,
    p 10, no read-back), within 3e-4: the grid error at p 8 (3.3e-5 from p 8 to 10), the shape's truncation at
    q_max 4 (6e-5: the read-back run at p 8 settles at 0.675422, the free one at 0.675482) and the record
    interval's share (1.3e-5 from 0.1 to 0.5 t_kappa), three times over. (At q_max 2 the truncation alone
    costs 1e-3 and depends on the record interval: docs/stokes.md.)"""
    text = textwrap.dedent(EXACT.format(duration=600.0, degree="stokes_degree = 8")).replace("q_max = 2", "q_max = 4")
    p = tmp_path / "tt.toml"
    p.write_text(text)
    sc = load_scene(p)
    path = run_scene(with_output(sc, str(tmp_path / "tt.nc")), cache_dir=cache)
    with xr.open_dataset(path) as ds:
        th = ds["theta"].values.ravel()
        assert abs(th[-1] - th[-6]) < 1e-4                       # settled
        assert abs(th[-1] - 0.675449) < 3e-4, th[-1]


@pytest.mark.parametrize("extra, field", [
    ("noise = true\n", "model.noise"),
    ("energy = \"expanded\"\n", "model.energy"),
    ("stokes_degree = 2\n", "model.stokes_degree"),
    ("stokes_time_order = 1\nstokes_time_tolerance = 1e-3\n", "model.stokes_time_tolerance"),
    ("stokes_time_tolerance = 0.5\n", "model.stokes_time_tolerance"),
])
def test_exact_hydrodynamics_refuses_what_it_cannot_do(tmp_path, extra, field):
    """Noise, the expanded energy, a grid below q_max + 1 and a time tolerance without time order 2 (or above
    0.1) are refused, in one line naming the field."""
    text = textwrap.dedent(EXACT.format(duration=60.0, degree="")).replace("noise = false\n", "") \
        .replace("[model]\n", "[model]\n" + extra + ("" if "noise" in extra else "noise = false\n"))
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ParameterError, match=field) as e:
        load_scene(p)
    assert "\n" not in str(e.value)


def test_exact_hydrodynamics_refuses_membrane_viscosity(tmp_path):
    text = textwrap.dedent(EXACT.format(duration=60.0, degree="")).replace(
        "bending_rigidity_kT = 25.0\n", "bending_rigidity_kT = 25.0\nmembrane_viscosity_Pa_s_m = 1e-8\n")
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ParameterError, match="membrane_viscosity"):
        load_scene(p)
