"""The report: refuses anything but a finished run file before making a folder; spectra compare one
quantity per axis; contours have axis labels and a time legend."""

import json
import os
import shutil
import textwrap

import netCDF4
import numpy as np
import pytest
import xarray as xr

from harmonicvesicle import ParameterError
from harmonicvesicle.cli import main
from harmonicvesicle.observe.section import section_map
from harmonicvesicle.observe.regimes import REGIME_NAMES
from harmonicvesicle.plots.report import (analysis_window, check_run_file, contours_figure, load_run,
                                    mean_square_amplitude, projected_mean_square, spectra_figure, summary_text,
                                    timeline_figure, write_report)
from harmonicvesicle.runtime.run import run_scene
from harmonicvesicle.config.scene import load_scene, with_output

pytest.importorskip("matplotlib")

# a small scene (as in test_run.py, shorter): TT then TU, 2 realisations, 100 records per segment; a fixed step
# (stable for both flows) spares its three runs the accuracy pilots, which the report does not look at
SCENE = """
name = "report-test"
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
[[flow]]
duration_s = 100.0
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
chunk_samples = 50
step_s = 0.25
analysis_skip_fraction = 0.3
[output]
path = "run.nc"
modes = MODES
q_obs = 8
"""

SWEEP = """
model = "ltv"
[fixed]
S = 3.0
[axes]
Lambda = [0.6, 1.3]
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A finished run without modes (the default output), one with modes, and a partial (interrupted) run."""
    d = tmp_path_factory.mktemp("runs")
    out = {}
    for name, modes in (("plain", "false"), ("modes", "true")):
        p = d / f"{name}.toml"
        p.write_text(textwrap.dedent(SCENE.replace("MODES", modes)))
        out[name] = run_scene(with_output(load_scene(p), str(d / f"{name}.nc")))
    out["scene_toml"] = d / "plain.toml"
    out["partial"] = run_scene(with_output(load_scene(d / "plain.toml"), str(d / "cut.nc")), stop_after_chunks=1)
    assert str(out["partial"]).endswith(".part")
    return out


def _assert_refused(tmp_path, capsys, path, needle):
    """ParameterError naming the file and the cause on one line; no folder made; the CLI exits 2 with one line."""
    out = tmp_path / "rep"
    with pytest.raises(ParameterError) as info:
        write_report(path, out)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and needle in msg, msg
    assert not out.exists()
    assert not (path.parent / (path.stem + "_report")).exists()
    assert main(["report", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and err.startswith("harmonicvesicle report: error:"), err
    assert not out.exists()


def test_report_refuses_a_sweep_toml(tmp_path, capsys):
    p = tmp_path / "sweep.toml"
    p.write_text(textwrap.dedent(SWEEP))
    _assert_refused(tmp_path, capsys, p, "is a sweep file (TOML), not a run file")


def test_report_refuses_a_scene_toml(tmp_path, capsys, runs):
    p = tmp_path / "scene.toml"
    shutil.copy(runs["scene_toml"], p)
    _assert_refused(tmp_path, capsys, p, "is a scene file (TOML), not a run file")


def test_report_refuses_a_sweep_file(tmp_path, capsys):
    from harmonicvesicle.sweeps import load_sweep, run_sweep, write_atomic

    sw = tmp_path / "sweep.toml"
    sw.write_text(textwrap.dedent(SWEEP))
    nc = write_atomic(run_sweep(load_sweep(sw), workers=1), tmp_path / "sweep.nc")
    _assert_refused(tmp_path, capsys, nc, "is a sweep result (written by `harmonicvesicle sweep`), not a run file")


def test_report_refuses_a_partial_run(tmp_path, capsys, runs):
    p = tmp_path / "cut.nc.part"
    shutil.copy(runs["partial"], p)
    _assert_refused(tmp_path, capsys, p, "is a partial run file (complete = 0)")
    q = tmp_path / "marked.nc"                 # a finished file marked incomplete
    shutil.copy(runs["plain"], q)
    with netCDF4.Dataset(q, "a") as f:
        f.setncattr("complete", np.int32(0))
    _assert_refused(tmp_path, capsys, q, "is a partial run file")


def test_report_refuses_corrupt_and_foreign_files(tmp_path, capsys, runs):
    data = runs["plain"].read_bytes()
    cut = tmp_path / "cut.nc"                  # netCDF4/HDF5 cut short
    cut.write_bytes(data[: len(data) // 3])
    _assert_refused(tmp_path, capsys, cut, "is a corrupt or truncated netCDF file")
    with xr.open_dataset(runs["plain"], decode_times=False) as ds:     # classic format cut short: reads as 0
        ds.load().to_netcdf(tmp_path / "classic.nc", format="NETCDF3_64BIT")
    c3 = tmp_path / "classic_cut.nc"
    c3.write_bytes((tmp_path / "classic.nc").read_bytes()[:30_000])
    _assert_refused(tmp_path, capsys, c3, "corrupt or truncated run file")
    junk = tmp_path / "junk.nc"
    junk.write_bytes(bytes(range(256)) * 4)
    _assert_refused(tmp_path, capsys, junk, "is not a netCDF file")
    empty = tmp_path / "empty.nc"
    empty.write_bytes(b"")
    _assert_refused(tmp_path, capsys, empty, "is empty")
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"x": ("t", [1.0, 2.0])}).to_netcdf(foreign)
    _assert_refused(tmp_path, capsys, foreign, "not a harmonicvesicle run file (no 'complete' attribute)")
    lacking = tmp_path / "lacking.nc"
    with xr.open_dataset(runs["plain"], decode_times=False) as ds:
        ds.load().drop_vars("A_fluctuation").to_netcdf(lacking)
    _assert_refused(tmp_path, capsys, lacking, "lacks the run variable(s) A_fluctuation")


def test_check_run_file_accepts_a_finished_run(runs):
    assert check_run_file(runs["plain"]) == runs["plain"]
    with pytest.raises(ParameterError, match="no such file"):
        check_run_file(runs["plain"].parent / "nothing.nc")
    with pytest.raises(ParameterError, match="is a directory"):
        check_run_file(runs["plain"].parent)


def test_write_report_writes_the_figures_and_summary(tmp_path, runs):
    src = tmp_path / "run.nc"
    shutil.copy(runs["plain"], src)
    files = write_report(src)                  # default folder: RUN_report beside the file
    assert [f.name for f in files] == ["timeline.png", "spectra.png", "contours.png", "summary.txt"]
    assert all(f.parent == tmp_path / "run_report" for f in files)
    for f in files[:3]:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 20_000
    assert "report-test" in files[3].read_text()
    assert sorted(os.listdir(tmp_path / "run_report")) == sorted(f.name for f in files)   # no temporaries
    blocked = tmp_path / "file_not_folder"
    blocked.write_text("x")
    with pytest.raises(ParameterError, match="exists and is not a directory"):
        write_report(src, blocked)


def _window(ds, j):
    scene = json.loads(ds.attrs["scene"])
    a, b = float(ds["segment_start_s"].values[j]), float(ds["segment_end_s"].values[j])
    skip = a + scene["run"]["analysis_skip_fraction"] * (b - a)
    t = ds["time"].values
    return (t > skip + 1e-9) & (t <= b + 1e-9)


def test_mean_square_amplitude_is_the_mean_of_A_squared_per_segment(runs):
    """<A_q^2> per realisation over each segment's analysis window (skip fraction from the scene, here 0.3):
    a direct numpy computation; and <A^2> = <A>_t^2 + the run's A_fluctuation of the same realisation (same
    window as the run's analysis, per realisation: nothing pooled). A realisation with a NaN in the window
    gets NaN there and leaves the others as they were."""
    ds = load_run(runs["plain"])
    A = ds["A"].transpose("realization", "time", "q").values
    msq = mean_square_amplitude(ds)
    assert msq.shape == (2, 2, ds.sizes["q"])
    assert ds["A_fluctuation"].dims == ("realization", "segment", "q")
    for j in range(2):
        w = _window(ds, j)
        assert w.sum() == 70 and np.array_equal(w, analysis_window(ds["time"].values, *(
            float(ds[v].values[j]) for v in ("segment_start_s", "segment_end_s")), 0.3))
        direct = np.mean(A[:, w, :] ** 2, axis=1)
        assert np.allclose(msq[:, j], direct, rtol=1e-13, atol=0)
        assert np.allclose(msq[:, j], ds["A_mean"].values[:, j] ** 2 + ds["A_fluctuation"].values[:, j], rtol=1e-10)
    # the mean square, not the variance: in TT the steady A_2 dominates it
    assert np.all(msq[:, 0, 2] > 100 * ds["A_fluctuation"].values[:, 0, 2])
    bad = ds.copy(deep=True)
    w1 = np.nonzero(_window(ds, 1))[0]
    bad["A"][dict(realization=1, time=int(w1[5]))] = np.nan
    m2 = mean_square_amplitude(bad)
    assert np.array_equal(m2[:, 0], msq[:, 0]) and np.array_equal(m2[0, 1], msq[0, 1])
    assert np.all(np.isnan(m2[1, 1]))


def test_projected_mean_square_from_the_modes(runs):
    """With the modes in the file: <|r_q|^2> = r0^2 <|sum_i M_qi u_i|^2> over the window, per realisation
    (section_map, a direct numpy computation), 0 at q = 1 (about the centroid); at q = 2 it agrees with the
    contours' <A_2^2> (the steady deformation dominates). Without modes: None."""
    ds = load_run(runs["modes"])
    pm = projected_mean_square(ds)
    u = ds["modes"].transpose("realization", "time", "mode").values
    lm = np.stack([ds["mode_l"].values, ds["mode_m"].values], axis=1)
    M = section_map(lm, ds.sizes["q"] - 1)
    r0 = float(ds.attrs["r0_um"])
    assert r0 == 10.0
    msq = mean_square_amplitude(ds)
    for j in range(2):
        w = _window(ds, j)
        assert np.all(np.isfinite(u[:, w, :]))
        rq = r0 * np.einsum("qi,eti->etq", M, u[:, w, :])
        direct = np.mean(np.abs(rq) ** 2, axis=1)
        direct[:, 1] = 0.0
        assert np.allclose(pm[:, j], direct, rtol=1e-10, atol=1e-15)
        assert np.all(np.abs(pm[:, j, 2] / msq[:, j, 2] - 1) < 0.02)
    assert projected_mean_square(load_run(runs["plain"])) is None


def _lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_spectra_figure_compares_one_quantity_per_axis(runs):
    """Top row: <|r_q|^2> (the label says so): per regime present, the simulated <A_q^2> from the records
    (the mean over that regime's realisations) beside eps(q) and the projected thermal spectrum with that
    regime's tension, no variance. Bottom row: the fluctuations about the mean, ensemble_A_fluctuation and
    the projected simulated mode variances, each labelled as what it is and with its regime."""
    for key in ("plain", "modes"):
        ds = load_run(runs[key])
        fig = spectra_figure(ds)
        axs = np.array(fig.axes).reshape(2, 2)
        assert "<|r_q|^2>" in axs[0, 0].get_ylabel() and "<A_q^2>" in axs[0, 0].get_ylabel()
        assert "fluctuation about the mean" in axs[1, 0].get_ylabel()
        q = ds["q"].values
        sel = q >= 2
        msq = mean_square_amplitude(ds)
        for j in range(2):
            top, bot = _lines(axs[0, j]), _lines(axs[1, j])
            present = [(k, int(c)) for k, c in enumerate(ds["regime_class"].values)
                       if ds["ensemble_count"].values[j, k]]
            assert present, "every segment has a regime"
            for k, c in present:
                name = f"{REGIME_NAMES[c]} ({int(ds['ensemble_count'].values[j, k])} real.)"
                mem = ds["regime"].values[:, j] == c
                assert np.allclose(top[f"{name}: simulated <A_q^2> (records)"].get_ydata(),
                                   msq[mem, j].mean(axis=0)[sel])
                eps = ds["ensemble_eps_thermal"].values[j, k, sel]   # negative below sigma r0^2/kappa = -6: not drawn
                y = top[f"{name}: thermal eps(q), mean tension"].get_ydata()
                assert np.allclose(y[eps > 0], eps[eps > 0]) and np.all(np.isnan(y[eps <= 0]))
                proj = ds["ensemble_eps_projected"].values[j, k, sel]
                y = top[f"{name}: thermal 3D spectrum projected"].get_ydata()
                assert np.allclose(y[proj > 0], proj[proj > 0]) and np.all(np.isnan(y[proj <= 0]))
                assert (f"{name}: simulated 3D modes projected" in top) == (key == "modes")
                fl = [ln for lab, ln in bot.items() if lab.startswith(name) and "<(A_q - <A_q>)^2>" in lab]
                assert len(fl) == 1 and np.allclose(fl[0].get_ydata(), ds["ensemble_A_fluctuation"].values[j, k, sel])
                assert np.allclose(ds["ensemble_A_fluctuation"].values[j, k],
                                   ds["A_fluctuation"].values[mem, j].mean(axis=0))
            assert not any("A_q - <A_q>" in lab or "r_q - <r_q>" in lab for lab in top)
            assert any("<|r_q - <r_q>|^2>" in lab for lab in bot)   # the run always has the modes (partial file)
            assert axs[1, j].get_xlabel() == "azimuthal wavenumber q"
        assert axs[0, 1].get_legend() is not None and axs[1, 1].get_legend() is not None


def test_summary_text_per_realisation_and_per_regime(runs):
    """summary.txt has one line per segment and realisation (regime, period with how it was obtained or why
    it is missing, fractions of time TT/TR/TU, switches) and a per-regime block."""
    ds = load_run(runs["plain"])
    text = summary_text(ds)
    assert "TT/TR/TU" in text and "per regime" in text and "never pooled across regimes" in text
    assert "steady" in text                       # the TT segment's period: NaN, reason "steady"
    assert "theta_winding" in text                # the TU segment's period: from the winding of theta
    assert text.count("\n") > 2 * 2 + 8


def test_contours_figure_has_axis_labels_and_a_time_legend(runs):
    ds = load_run(runs["plain"])
    fig = contours_figure(ds)
    assert len(fig.axes) == 2
    for j, ax in enumerate(fig.axes):
        assert ax.get_xlabel().startswith("x [um]") and ax.get_ylabel() == "y [um]"
        legend = ax.get_legend()
        assert legend is not None
        assert [t.get_text() for t in legend.get_texts()] == [f"t = {t:.4g} s" for t in ds["contour_time"].values[j]]
        assert ax.get_title().startswith(f"segment {j}: ")


def test_timeline_figure_labels(runs):
    fig = timeline_figure(load_run(runs["plain"]))
    a, b = fig.axes[:2]
    assert "theta" in a.get_ylabel() and "A_q" in b.get_ylabel() and b.get_xlabel() == "time t [s]"
