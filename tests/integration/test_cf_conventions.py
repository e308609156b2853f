"""The files the package writes pass the CF checker (cfchecker's ``cfchecks``, units through UDUNITS-2).

Every netCDF file the package writes claims ``Conventions = "CF-1.10"``: a run's partial and final files, a
measured-frames file, the reduced and the spectral sweeps. Each is written small here and checked with
``cfchecks``; the test fails on any ERROR it reports (and on a WARN outside the one accepted below).

The checker runs offline. It reads three tables that it would otherwise download: the standard names (the
entries of CF standard name table 93 for the names the files use, copied below: add an entry, with its
canonical units from the official table, when a file gains a standard_name), the area types and the region
names (the files use none). cfchecker 4.1.0, the newest release, implements the rules up to CF-1.8 and
knows no later version name; the shim below adds the names CF-1.9 to CF-1.11 to its list, so a file that
says CF-1.10 is checked against the newest rules the checker implements (it says "Checking against CF
Version CF-1.8") instead of being refused for its Conventions attribute.

Needs ``pip install cfchecker`` (the ``test`` extra) and libudunits2 (Debian: libudunits2-0; .ci/run
installs it). Without them the test is skipped, except under CI (``CI`` set), where it fails.
"""

import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from harmonicvesicle.io import RunWriter

STANDARD_NAMES = """<?xml version="1.0"?>
<standard_name_table>
   <version_number>93</version_number>
   <last_modified>2026-03-17T10:53:20Z</last_modified>
   <entry id="time">
      <canonical_units>s</canonical_units>
      <description></description>
   </entry>
</standard_name_table>
"""
AREA_TYPES = """<?xml version="1.0"?>
<area_type_table>
   <version_number>0</version_number>
   <date>none: the files use no area_type</date>
</area_type_table>
"""
REGION_NAMES = """<?xml version="1.0"?>
<standardized_region_list>
   <version_number>0</version_number>
   <date>none: the files use no region names</date>
</standardized_region_list>
"""

# the checker, taught the CF version names after its own newest (it checks against its newest rules)
SHIM = """
import sys
import cfchecker.cfchecks as c
known = set(map(str, c.cfVersions))
c.cfVersions.extend(c.CFVersion((1, minor)) for minor in (9, 10, 11) if f"CF-1.{minor}" not in known)
sys.argv[0] = "cfchecks"
sys.exit(c.main())
"""

# warnings that are not defects of the files: the one the shim causes (the file's version is newer than the
# rules checked)
ACCEPTED_WARNINGS = ("WARN: (2.6.1): Inconsistency - This netCDF file appears to contain CF-1.10 data, but you've "
                     "requested a validity check against CF-1.8",)


def _checker_available() -> bool:
    try:
        import cfchecker.cfchecks  # noqa: F401  (loads cfunits, which loads libudunits2)
    except Exception:
        return False
    return True


if not _checker_available():
    if os.environ.get("CI"):
        raise RuntimeError("the CF checker is missing: pip install cfchecker and apt-get install libudunits2-0")
    pytest.skip("the CF checker (pip install cfchecker; libudunits2) is not installed", allow_module_level=True)


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    d = tmp_path_factory.mktemp("cf_tables")
    paths = {}
    for opt, name, text in (("-s", "standard-names.xml", STANDARD_NAMES), ("-a", "area-types.xml", AREA_TYPES),
                            ("-r", "region-names.xml", REGION_NAMES)):
        (d / name).write_text(text)
        paths[opt] = str(d / name)
    return paths


# what cfchecker 4.1.0 (CF-1.8 rules) calls an error and CF-1.9 on allow: variables of the netCDF-4 string type
STRING_VARIABLE_ERROR = ("ERROR: (2.2): Invalid variable type: \"<class 'netCDF4.VLType'>\": string type (vlen types "
                         "not supported)")


def cf_check(path, tables, *, accept: tuple = ()) -> str:
    """Run cfchecks on ``path``; assert that it reports no ERROR nor a WARN, but the accepted ones (the
    module's ACCEPTED_WARNINGS and the lines in ``accept``); returns its report."""
    args = [a for opt, p in tables.items() for a in (opt, p)]
    r = subprocess.run([sys.executable, "-c", SHIM, *args, str(path)], capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    counts = re.search(r"ERRORS detected: (\d+)\s+WARNINGS given: (\d+)", out)
    assert counts, f"cfchecks did not finish on {path}:\n{out[-3000:]}"
    assert "Checking against CF Version CF-1.8" in out or "Checking against CF Version CF-1.1" in out, out[:2000]
    errors = [line for line in out.splitlines() if line.startswith(("ERROR:", "FATAL:"))]
    assert len(errors) == int(counts.group(1)), out
    assert not [line for line in errors if line not in accept], f"{path}:\n" + _context(out)
    warnings = [line for line in out.splitlines() if line.startswith("WARN:") and line not in ACCEPTED_WARNINGS
                and line not in accept]
    assert not warnings, f"{path}:\n" + _context(out)
    return out


def _context(report: str) -> str:
    """The report's ERROR/WARN lines with the variable each is about."""
    out, var = [], "(global)"
    for line in report.splitlines():
        if line.startswith("Checking variable:"):
            var = line.split(":", 1)[1].strip()
        elif line.startswith(("ERROR:", "WARN:", "FATAL:")):
            out.append(f"{var}: {line}")
    return "\n".join(out)


def _units(path) -> dict:
    import netCDF4

    with netCDF4.Dataset(path) as nc:
        return {name: v.getncattr("units") for name, v in nc.variables.items() if "units" in v.ncattrs()}


def _no_scale_units(path):
    """UDUNITS reads 'kT' as kilotesla and knows no tau or pixel: such scales go into the long_name instead."""
    bad = {n: u for n, u in _units(path).items() if u in ("kT", "tau", "px", "px-1", "pixel")}
    assert not bad, bad


# ----------------------------------------------------------------------------------------------------------------
# the run writer: partial and final file


SEGMENTS = [dict(start_s=0.0, end_s=1.0, strain_rate_per_s=0.2, vorticity_per_s=0.25, S=3.1, Lambda=1.4),
            dict(start_s=1.0, end_s=2.0, strain_rate_per_s=0.0, vorticity_per_s=0.5, S=float("nan"),
                 Lambda=float("nan"))]
MODE_LM = np.array([[2, -2], [2, 0], [2, 2]])


def _write_chunks(w, n_real, chunks):
    rng = np.random.default_rng(1)
    for c in chunks:
        t = 0.1 * np.arange(5 * c + 1, 5 * c + 6)
        w.append(t, rng.random((n_real, 5)), rng.random((n_real, 5, 4)), rng.random((n_real, 5)),
                 (t >= 1.0).astype(np.int64), rng.random((n_real, 5, len(MODE_LM))), step=5 * (c + 1),
                 u=rng.random((n_real, len(MODE_LM))), rng_states=[{"state": {"a": 1}}] * n_real,
                 status=np.zeros((n_real, 3)), extras={"energy_error": rng.random((n_real, 5))})


def test_writer_partial_and_final_files_pass(tmp_path, tables):
    """The partial (classic netCDF) file of an interrupted run and the final file with summary variables of
    every kind (float, int, bool flags, strings, summary-only dimensions) pass."""
    out = tmp_path / "run.nc"
    w = RunWriter.create(out, n_realizations=2, mode_lm=MODE_LM, q_obs=3, write_modes=True, segments=SEGMENTS,
                         attrs={"title": "CF check", "scene": "{}"}, r0_um=10.0, fsync=False,
                         extra_records=(("energy_error", "1", "an energy error, in units of kT", "a comment"),))
    _write_chunks(w, 2, range(2))
    w.close()
    part = tmp_path / "partial.nc"          # the checker wants a .nc name
    os.link(w.partial_path, part)
    cf_check(part, tables)
    w, _ = RunWriter.resume(out, fsync=False)
    summary = {
        "regime": (("realization", "segment"), np.array([[0, 1], [2, -1]]),
                   {"units": "1", "long_name": "regime", "flag_values": np.array([-1, 0, 1, 2], dtype=np.int32),
                    "flag_meanings": "undetermined TT TR TU"}),
        "steady": (("realization", "segment"), np.array([[True, False], [False, True]]),
                   {"units": "1", "long_name": "steady"}),
        "label": (("segment",), np.array(["a", "b"], dtype=object), {"units": "1", "long_name": "segment label"}),
        "mean_A": (("realization", "segment", "q"), np.ones((2, 2, 4)), {"units": "um", "long_name": "mean A_q"}),
        "contour_phi": (("phi",), np.linspace(0.0, 6.0, 8), {"units": "rad", "long_name": "azimuth"}),
    }
    cf_check(w.finish(summary), tables, accept=(STRING_VARIABLE_ERROR,))


# ----------------------------------------------------------------------------------------------------------------
# a run of a scene, a measured-frames file, the sweeps

SCENE = """
name = "cf"
[vesicle]
radius_um = 10.0
excess_area = 0.64
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 10.0
temperature_K = 295.0
[[flow]]
duration_s = 20.0
S = 30.0
Lambda = 0.57
[[flow]]
duration_s = 20.0
S = 30.0
Lambda = 3.0
[model]
q_max = 4
odd_modes = true
noise = true
[run]
ensemble = 2
seed = 3
sample_interval_s = 1.0
chunk_samples = 10
[output]
path = "cf.nc"
modes = true
q_obs = 8
"""


def test_run_file_passes(tmp_path, tables, cache):
    """The final file of a short scene (records, modes, the energy monitor's records, every summary) passes."""
    from harmonicvesicle.config.scene import load_scene, with_output
    from harmonicvesicle.runtime.run import run_scene

    (tmp_path / "scene.toml").write_text(textwrap.dedent(SCENE))
    sc = with_output(load_scene(tmp_path / "scene.toml"), str(tmp_path / "cf.nc"))
    path = run_scene(sc, cache_dir=cache)
    cf_check(path, tables)
    _no_scale_units(path)


def test_measured_frames_file_passes(tmp_path, tables):
    """The file of a short synthetic movie analysed as measured frames passes."""
    pytest.importorskip("skimage")
    pytest.importorskip("tifffile")
    from harmonicvesicle.measured import analyse_frames, open_frames, write_measured
    from harmonicvesicle.plots.render import RenderSettings, render_contours, write_stack

    st = RenderSettings(size_px=192, pixel_size_um=0.2, noise=0.02, seed=1)
    phi = 2 * np.pi * np.arange(256) / 256
    rng = np.random.default_rng(3)
    frames = np.array([render_contours(8.0 + 1.2 * np.cos(2 * (phi - 0.3 - 0.01 * k)) + 0.2 * np.cos(3 * phi), st,
                                       rng=rng) for k in range(6)])
    tif = write_stack(frames, tmp_path / "f.tif", pixel_size_um=st.pixel_size_um, frame_interval_s=0.1)
    path = write_measured(analyse_frames(open_frames(tif)), tmp_path / "measured.nc")
    cf_check(path, tables)
    _no_scale_units(path)


def test_reduced_sweep_file_passes(tmp_path, tables):
    """A reduced-model sweep (times in units of tau) passes."""
    from harmonicvesicle.sweeps import run_sweep, sweep_from_dict, write_atomic

    spec = sweep_from_dict({"model": "kfm", "flow": "shear", "fixed": {"chi": 10.0, "excess_area": 0.43},
                            "axes": {"Lambda": [1.35, 1.65], "bending_rigidity_kT": [25.0]}})
    path = write_atomic(run_sweep(spec, workers=1), tmp_path / "reduced.nc")
    cf_check(path, tables)
    _no_scale_units(path)


def test_spectral_sweep_file_passes(tmp_path, tables, cache):
    """A noise-free spectral sweep of two points passes (but for CF's recommendation that no two variable names
    differ only in case: theta_mean, the equatorial section's inclination, and Theta_mean, the l = 2 modes'
    angle, are both in it)."""
    from harmonicvesicle.cli import main

    (tmp_path / "sweep.toml").write_text(textwrap.dedent("""
        model = "spectral"
        [scene.vesicle]
        excess_area = 0.01
        [scene.model]
        q_max = 2
        noise = false
        [fixed]
        S = 3.0
        [axes]
        Lambda = [0.5, 2.0]
        """))
    out = tmp_path / "spectral.nc"
    assert main(["sweep", str(tmp_path / "sweep.toml"), "-o", str(out), "--workers", "1", "-q"]) == 0
    cf_check(out, tables, accept=("WARN: (2.3): variable clash",))
    _no_scale_units(out)
