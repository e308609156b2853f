"""No silent losses (issue 22): what the program does not know or drops is said, in words, never as a wrong
label, None or nan; a slow cold start says what it is doing.

* a contour file with a few missing points per frame is analysed on the points it has (or the frame is
  marked missing_points), never mislabelled not_star_shaped;
* the report of a measured file says the flow is not given, the report of a run says why a value is not
  known, neither prints None or nan;
* a kernel missing from the cache is announced on stderr, once, with the time it takes and where it goes.
"""

import csv
import re
import textwrap

import netCDF4
import numpy as np
import pytest
import xarray as xr

from codegen.keys import TruncationKey
from harmonicvesicle.cli import main
from harmonicvesicle.kernels import kernel_for
from harmonicvesicle.measured import (FRAME_OK, FRAME_STATUS, MISSING_POINTS, NO_POINTS, NOT_STAR_SHAPED,
                                      analyse_contours)
from harmonicvesicle.observe.section import contour_observables

PHI = 2 * np.pi * np.arange(256) / 256


def _section(k: int):
    return 8.0 + 1.2 * np.cos(2 * (PHI - 0.3 - 0.02 * k)) + 0.2 * np.cos(3 * PHI)


def _write_csv(path, secs, missing: dict, token="nan"):
    """Contour points per frame; the points of frame k listed in missing[k] are written with ``token``."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "x_um", "y_um"])
        for k, r in enumerate(secs):
            for j, (x, y) in enumerate(zip(r * np.cos(PHI), r * np.sin(PHI))):
                if j in missing.get(k, ()):
                    w.writerow([k, token, token])
                else:
                    w.writerow([k, f"{x:.6f}", f"{y:.6f}"])


# ------------------------------------------------------------------ 1. missing contour points
def test_a_few_missing_points_are_dropped_not_a_star_shape_failure(tmp_path, capsys):
    """Frames 0..3 lose a few scattered points (NaN, NA, empty, one a run of 4): they are analysed on the
    points they have, A_q within 0.02 um of the true section's; frame 4 loses a 30-point arc (longer than
    1/32 of the contour), frame 5 half its points: both missing_points, not not_star_shaped; the warning
    says how many points were dropped and which frames were refused."""
    secs = [_section(k) for k in range(6)]
    missing = {0: (5,), 1: (10, 80, 81, 200), 2: (40, 41, 42, 43), 3: (0, 255, 128),
               4: tuple(range(30, 60)), 5: tuple(range(0, 256, 2))}
    for token in ("nan", "NA", ""):
        p = tmp_path / f"c_{token or 'empty'}.csv"
        _write_csv(p, secs, missing, token)
        rec = analyse_contours(p, frame_interval_s=0.1)
        assert [FRAME_STATUS[int(s)] for s in rec.status] == ["ok"] * 4 + ["missing_points"] * 2, rec.status
        assert NOT_STAR_SHAPED not in rec.status
        assert len(rec.notes) == 1 and "12 missing point(s) dropped from 4 frame(s)" in rec.notes[0], rec.notes
        assert "2 frame(s) recorded as missing_points" in rec.notes[0] and "first: frame 4" in rec.notes[0]
    truth = contour_observables(np.array(secs[:4]), 8)
    got = contour_observables(rec.radius[:4], 8)
    assert np.all(np.abs(got.amplitudes[:, 2:] - truth.amplitudes[:, 2:]) < 0.02)
    assert np.all(np.abs(got.theta - truth.theta) < 0.01)
    out = tmp_path / "m.nc"
    assert main(["analyse", str(p), "-o", str(out), "--frame-interval", "0.1"]) == 0
    err = capsys.readouterr().err
    assert "missing point(s) dropped" in err and err.count("\n") == 1, err
    ds = xr.load_dataset(out)
    assert [int(s) for s in ds["frame_status"].values[0]] == [FRAME_OK] * 4 + [MISSING_POINTS] * 2
    assert "6 missing_points" in ds["frame_status"].attrs["comment"]
    assert "missing_points 2" in ds.attrs["frame_status_counts"] and "dropped" in ds.attrs["notes"]


def test_netcdf_missing_points_inside_a_contour_and_padding(tmp_path):
    """netCDF: NaN after a frame's last point is padding (no point lost), NaN before it a missing point; a
    frame of NaN only has no points."""
    secs = [_section(k) for k in range(3)]
    nc = tmp_path / "c.nc"
    with netCDF4.Dataset(nc, "w") as f:
        f.createDimension("frame", 4)
        f.createDimension("point", 300)
        x = f.createVariable("x", "f8", ("frame", "point"))
        y = f.createVariable("y", "f8", ("frame", "point"))
        x.units = y.units = "um"
        X, Y = np.full((4, 300), np.nan), np.full((4, 300), np.nan)
        for k, r in enumerate(secs):
            X[k, :256], Y[k, :256] = r * np.cos(PHI), r * np.sin(PHI)
        X[1, [7, 99]] = np.nan
        X[2, 100:140] = np.nan
        x[:], y[:] = X, Y
    rec = analyse_contours(nc, frame_interval_s=0.1)
    assert list(rec.status) == [FRAME_OK, FRAME_OK, MISSING_POINTS, NO_POINTS]
    assert "2 missing point(s) dropped from 1 frame(s)" in rec.notes[0]


# ------------------------------------------------------------------ 2. the report says what is unknown
_NONE_OR_NAN = re.compile(r"\b(None|nan|NaN)\b")


def test_the_report_of_a_measurement_says_the_flow_is_not_given(tmp_path):
    pytest.importorskip("matplotlib")
    p = tmp_path / "c.csv"
    _write_csv(p, [_section(k) for k in range(40)], {3: (1, 2)})
    out = tmp_path / "m.nc"
    assert main(["analyse", str(p), "-o", str(out), "--frame-interval", "0.1"]) == 0
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "summary.txt").read_text()
    assert not _NONE_OR_NAN.search(text), text
    assert "measured report" in text and "flow: not given" in text and "not measured" in text
    assert "S, Lambda: the flow was not given" in text
    from harmonicvesicle.plots.report import _segment_title, load_run

    assert _segment_title(load_run(out), 0).endswith("(flow not given)")


SCENE = """
name = "messages"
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
[model]
q_max = 2
odd_modes = true
noise = false
[run]
seed = 3
sample_interval_s = 1.0
step_s = 0.25
[output]
path = "run.nc"
"""


def test_the_report_of_a_run_says_why_a_value_is_unknown(tmp_path, cache):
    """A steady TT has no period and no completed dwell: the tables print "--" and a legend says why."""
    pytest.importorskip("matplotlib")
    from harmonicvesicle.config.scene import load_scene, with_output
    from harmonicvesicle.plots.report import load_run, summary_text
    from harmonicvesicle.runtime.run import run_scene

    sc = tmp_path / "s.toml"
    sc.write_text(textwrap.dedent(SCENE))
    run = run_scene(with_output(load_scene(sc), str(tmp_path / "run.nc")), progress=False)
    text = summary_text(load_run(run))
    assert not _NONE_OR_NAN.search(text), text
    assert "--: not known: period, spread: no period" in text, text
    assert "r0 = 10.0 um" in text and "not given" not in text


# ------------------------------------------------------------------ 3. a cold start says so
def test_a_kernel_missing_from_the_cache_is_announced_once(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("HARMONICVESICLE_QUIET", raising=False)
    key = TruncationKey(2)
    k1 = kernel_for(key, str(tmp_path))
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert re.fullmatch(r"harmonicvesicle: deriving the q_max 2 kernel \(odd modes, leading order, energy order 3; "
                        r"about \d+ s, once: it is then cached in " + re.escape(str(tmp_path)) + r"\) \.\.\.",
                        lines[0]), lines[0]
    assert re.fullmatch(r"harmonicvesicle: the q_max 2 kernel is derived and cached \(\d+\.\d s\)", lines[1])
    k2 = kernel_for(key, str(tmp_path))
    assert capsys.readouterr().err == ""
    assert k2.path == k1.path
    # silenced: HARMONICVESICLE_QUIET=1 (the cli's -q) or notify=None; or sent elsewhere
    monkeypatch.setenv("HARMONICVESICLE_QUIET", "1")
    kernel_for(key, str(tmp_path / "q1"))
    monkeypatch.delenv("HARMONICVESICLE_QUIET")
    kernel_for(key, str(tmp_path / "q2"), notify=None)
    assert capsys.readouterr().err == ""
    seen = []
    kernel_for(key, str(tmp_path / "q3"), notify=seen.append)
    assert len(seen) == 2 and "deriving the q_max 2 kernel" in seen[0] and capsys.readouterr().err == ""


def test_a_numba_compilation_is_detected_before_the_first_call():
    """announce_compilation says so before a dispatcher's first call in a process, and not after it."""
    from numba import njit

    from harmonicvesicle.kernels import announce_compilation, numba_will_compile

    @njit
    def f(x):
        return x + 1

    seen = []
    assert numba_will_compile([f])
    assert announce_compilation([f], "f", 1.0, notify=seen.append)
    assert seen == ["harmonicvesicle: compiling f (numba; about 1 s, in every process: they are not cached) ..."]
    f(1)
    assert not numba_will_compile([f]) and not announce_compilation([f], notify=seen.append) and len(seen) == 1
