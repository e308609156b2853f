"""Measured vesicles: what goes wrong in real movies and contour files gives a clear one-line message or a
missing-frame record, and nothing already written is lost. Synthetic frames (render.render_contours of
elliptical contours), no simulation: fast."""

import csv
import math

import netCDF4
import numpy as np
import pytest
import xarray as xr

from harmonicvesicle.cli import main
from harmonicvesicle.measured import (FRAME_STATUS, NO_CONTOUR, NO_POINTS, UNREADABLE, DetectionSettings, analyse_frames,
                                      detect_contour, open_frames, polar_radius, write_measured)
from harmonicvesicle.plots.render import RenderSettings, blank_frame, render_contours, write_stack

pytest.importorskip("skimage")
pytest.importorskip("tifffile")

ST = RenderSettings(size_px=192, pixel_size_um=0.2, noise=0.02, seed=1)
PHI = 2 * np.pi * np.arange(256) / 256


def _section(k: int, n: int = 8):
    """An ellipse-like section (um) turning slowly: r = 8 + 1.2 cos 2(phi - a_k) + 0.2 cos 3 phi."""
    a = 0.3 + 0.1 * k / n
    return 8.0 + 1.2 * np.cos(2 * (PHI - a)) + 0.2 * np.cos(3 * PHI)


def _frames(n=8, neighbours=(), blank=()):
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        if k in blank:
            out.append(blank_frame(ST, neighbours=neighbours, rng=rng))
        else:
            out.append(render_contours(_section(k, n), ST, neighbours=neighbours, rng=rng))
    return np.array(out)


def _tif(path, frames):
    return write_stack(frames, path, pixel_size_um=ST.pixel_size_um, frame_interval_s=0.1)


def _one_line_error(capsys, argv, *needles):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith(f"harmonicvesicle {argv[0]}: error:"), err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err


def test_a_frame_without_vesicle_is_a_missing_record(tmp_path, capsys):
    """Frame 3 shows only background: it is kept, with NaN theta and A_q, frame_missing = 1 and the status
    no_closed_contour; the other frames are analysed; the statistics use the finite frames; report reads it."""
    tif = _tif(tmp_path / "f.tif", _frames(blank=(3,)))
    out = tmp_path / "m.nc"
    assert main(["analyse", str(tif), "-o", str(out)]) == 0
    assert "1 missing (no_closed_contour 1)" in capsys.readouterr().out
    ds = xr.load_dataset(out)
    assert ds.sizes["time"] == 8
    assert np.isnan(ds["theta"].values[0, 3]) and np.all(np.isnan(ds["A"].values[0, 3]))
    assert ds["frame_missing"].values[0].tolist() == [0, 0, 0, 1, 0, 0, 0, 0]
    assert int(ds["frame_status"].values[0, 3]) == NO_CONTOUR
    assert np.all(np.isfinite(np.delete(ds["theta"].values[0], 3)))
    assert int(ds["missing_frame_count"].values[0, 0]) == 1
    assert math.isfinite(float(ds["theta_mean"].values[0, 0]))
    pytest.importorskip("matplotlib")
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0


def test_two_objects_the_rule_takes_the_central_vesicle_a_seed_the_other(tmp_path):
    """A second object (a 3 um disc off centre) does not change the vesicle's theta and A_q beyond the
    noise (same frames, same noise, without it: the contours differ by less than 0.05 px); a seed point
    inside the other object selects it instead."""
    neighbour = [(-12.0, 12.0, 3.0)]
    plain = _frames()
    two = _frames(neighbours=neighbour)
    res = {}
    for name, fr in (("plain", plain), ("two", two)):
        tif = _tif(tmp_path / f"{name}.tif", fr)
        rec = analyse_frames(open_frames(tif))
        assert not rec.missing.any()
        res[name] = rec.radius
    assert np.max(np.abs(res["two"] - res["plain"])) < 0.05 * ST.pixel_size_um
    # the seed point (column, row) inside the neighbour: the neighbour's contour (radius about 3 um)
    col = (-12.0 / ST.pixel_size_um) + ST.size_px / 2 - 0.5
    row = ST.size_px / 2 - 0.5 - 12.0 / ST.pixel_size_um
    det = detect_contour(two[0], DetectionSettings(seed_px=(col, row)))
    assert det.status == 0
    xy = np.stack([det.contour[:, 1], -det.contour[:, 0]], axis=1) * ST.pixel_size_um
    rad, _ = polar_radius(xy, 256)
    assert abs(rad.mean() - 3.0) < 0.3


def test_truncated_tiff_gives_missing_records_and_a_one_line_warning(tmp_path, capsys):
    """A TIFF cut short: the frames whose bytes are in the file are analysed, the others are recorded as
    missing (unreadable_frame) and one warning line names the file; a TIFF cut inside its first frame is a
    one-line error naming the file. An existing output is not touched by the failing run."""
    tif = _tif(tmp_path / "full.tif", _frames())
    data = tif.read_bytes()
    cut = tmp_path / "cut.tif"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "m.nc"
    assert main(["analyse", str(cut), "-o", str(out)]) == 0
    cap = capsys.readouterr()
    warn = [ln for ln in cap.err.splitlines() if "warning" in ln]
    assert warn and all(str(cut) in ln for ln in warn), cap.err
    ds = xr.load_dataset(out)
    status = ds["frame_status"].values[0].astype(int)
    assert ds.sizes["time"] == 8
    assert status[0] == 0 and status[-1] == UNREADABLE
    assert np.all(np.isnan(ds["theta"].values[0][status == UNREADABLE]))
    assert np.all(np.isfinite(ds["theta"].values[0][status == 0])) and (status == 0).sum() >= 3
    before = out.read_bytes()
    tiny = tmp_path / "tiny.tif"
    tiny.write_bytes(data[:400])
    _one_line_error(capsys, ["analyse", str(tiny), "-o", str(out), "--overwrite"], str(tiny))
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["full.tif", "cut.tif", "m.nc", "tiny.tif"])


def test_wrong_pixel_size_is_refused_naming_the_field(tmp_path, capsys):
    """A pixel size that disagrees with the file's metadata, one that makes the vesicle implausible, and a
    non-positive one: each a one-line error naming --pixel-size; nothing is written."""
    tif = _tif(tmp_path / "f.tif", _frames(n=4))
    out = tmp_path / "m.nc"
    _one_line_error(capsys, ["analyse", str(tif), "-o", str(out), "--pixel-size", "0.3"], "--pixel-size",
                    "0.2", str(tif))
    _one_line_error(capsys, ["analyse", str(tif), "-o", str(out), "--pixel-size", "200", "--ignore-metadata"],
                    "--pixel-size", "plausible")
    _one_line_error(capsys, ["analyse", str(tif), "-o", str(out), "--pixel-size", "-1"], "--pixel-size")
    assert not out.exists()
    # a folder of PNG frames has no metadata: the pixel size and the interval are required
    d = tmp_path / "frames"
    d.mkdir()
    import imageio.v3 as iio

    for k, f in enumerate(_frames(n=4)):
        iio.imwrite(d / f"frame_{k}.png", f)
    _one_line_error(capsys, ["analyse", str(d), "-o", str(out)], "--pixel-size")
    assert main(["analyse", str(d), "-o", str(out), "--pixel-size", "0.2", "--frame-interval", "0.1"]) == 0
    assert xr.load_dataset(out).sizes["time"] == 4


def _write_contour_csv(path, frames, unit="um", skip_points=()):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", f"x_{unit}", f"y_{unit}"])
        for k, r in enumerate(frames):
            if k in skip_points:
                w.writerow([k, "", ""])
                continue
            for x, y in zip(r * np.cos(PHI), r * np.sin(PHI)):
                w.writerow([k, f"{x:.6f}", f"{y:.6f}"])


def test_contour_files_csv_and_netcdf(tmp_path, capsys):
    """Contour points per frame (CSV, netCDF) go through the same observers: the points are the vertices of
    a polygon, which lies within the chord sag l^2 kappa/8 of the smooth section (l the longest edge, kappa
    the largest curvature), so A_q is recovered within that (|delta r_q| <= max |delta r|) and theta within
    sag/(2 A_2); a frame listed without points is a missing record."""
    secs = [_section(k) for k in range(6)]
    p = tmp_path / "c.csv"
    _write_contour_csv(p, secs, skip_points=(2,))
    out = tmp_path / "c.nc"
    assert main(["analyse", str(p), "-o", str(out), "--frame-interval", "0.1"]) == 0
    ds = xr.load_dataset(out)
    assert int(ds["frame_status"].values[0, 2]) == NO_POINTS and np.isnan(ds["theta"].values[0, 2])
    from harmonicvesicle.observe.section import contour_observables

    truth = contour_observables(np.array(secs), 16)
    good = [0, 1, 3, 4, 5]
    r = np.array(secs)
    k = np.fft.rfftfreq(256, 1 / 256)
    r1 = np.fft.irfft(1j * k * np.fft.rfft(r, axis=1), 256, axis=1)
    r2 = np.fft.irfft(-(k ** 2) * np.fft.rfft(r, axis=1), 256, axis=1)
    kappa = np.abs(r ** 2 + 2 * r1 ** 2 - r * r2) / (r ** 2 + r1 ** 2) ** 1.5
    xy = np.stack([r * np.cos(PHI), r * np.sin(PHI)], axis=-1)
    edge = np.linalg.norm(np.roll(xy, -1, axis=1) - xy, axis=-1)
    sag = float(edge.max() ** 2 * kappa.max() / 8)
    for q in range(2, 7):
        assert np.all(np.abs(ds["A"].values[0, good, q] - truth.amplitudes[good, q]) <= sag), q
    assert np.all(np.abs(ds["theta"].values[0, good] - truth.theta[good]) <= sag / (2 * truth.amplitudes[good, 2]))
    nc = tmp_path / "c_in.nc"
    with netCDF4.Dataset(nc, "w") as f:
        f.createDimension("frame", 6)
        f.createDimension("point", 256)
        x = f.createVariable("x", "f8", ("frame", "point"))
        y = f.createVariable("y", "f8", ("frame", "point"))
        x.units = y.units = "um"
        x[:] = np.array([r * np.cos(PHI) for r in secs])
        y[:] = np.array([r * np.sin(PHI) for r in secs])
    assert main(["analyse", str(nc), "-o", str(tmp_path / "c2.nc"), "--frame-interval", "0.1"]) == 0
    d2 = xr.load_dataset(tmp_path / "c2.nc")
    assert np.all(np.abs(d2["A"].values[0, :, 2] - truth.amplitudes[:, 2]) <= sag)
    assert np.allclose(d2["A"].values[0, good, 2], ds["A"].values[0, good, 2], atol=1e-5)   # CSV: 6 decimals
    capsys.readouterr()


def test_empty_contour_files_are_refused_and_nothing_written_is_lost(tmp_path, capsys):
    """An empty CSV, a CSV with only its header, a CSV without the coordinate columns and a netCDF contour
    file without points: one-line errors naming the file. An existing output stays byte for byte, with or
    without --overwrite, and no temporary file is left."""
    good = tmp_path / "good.csv"
    _write_contour_csv(good, [_section(k) for k in range(4)])
    out = tmp_path / "m.nc"
    assert main(["analyse", str(good), "-o", str(out), "--frame-interval", "0.1"]) == 0
    before = out.read_bytes()
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    header = tmp_path / "header.csv"
    header.write_text("frame,x_um,y_um\n")
    nocols = tmp_path / "nocols.csv"
    nocols.write_text("frame,a,b\n0,1,2\n")
    ncp = tmp_path / "empty.nc"
    with netCDF4.Dataset(ncp, "w") as f:
        f.createDimension("frame", 2)
        f.createDimension("point", 4)
        f.createVariable("x", "f8", ("frame", "point"))[:] = np.nan
        f.createVariable("y", "f8", ("frame", "point"))[:] = np.nan
    for bad, needle in ((empty, "empty"), (header, "no contour points"), (nocols, "x_um"), (ncp, "no frame")):
        _one_line_error(capsys, ["analyse", str(bad), "-o", str(out), "--frame-interval", "0.1", "--overwrite"],
                        str(bad), needle)
        assert out.read_bytes() == before
    _one_line_error(capsys, ["analyse", str(good), "-o", str(out), "--frame-interval", "0.1"], "exists")
    assert out.read_bytes() == before
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["good.csv", "m.nc", "empty.csv", "header.csv", "nocols.csv", "empty.nc"]), names


def test_render_refuses_a_run_without_modes_and_bad_settings(tmp_path, capsys):
    """render needs the shape (output.modes = true): a measured file (no modes) is refused in one line naming
    it; settings out of range name the option."""
    p = tmp_path / "c.csv"
    _write_contour_csv(p, [_section(k) for k in range(4)])
    m = tmp_path / "m.nc"
    assert main(["analyse", str(p), "-o", str(m), "--frame-interval", "0.1"]) == 0
    _one_line_error(capsys, ["render", str(m), "-o", str(tmp_path / "r.tif")], "output.modes", str(m))
    _one_line_error(capsys, ["render", str(m), "-o", str(tmp_path / "r.tif"), "--noise", "-0.1"], "--noise")
    assert not (tmp_path / "r.tif").exists()


def test_frame_status_vocabulary_is_in_the_file(tmp_path):
    """The codes of frame_status are written out in its comment (one vocabulary)."""
    tif = _tif(tmp_path / "f.tif", _frames(n=4))
    out = write_measured(analyse_frames(open_frames(tif)), tmp_path / "m.nc")
    ds = xr.load_dataset(out)
    for code, name in FRAME_STATUS.items():
        assert f"{code} {name}" in ds["frame_status"].attrs["comment"]
    assert ds.attrs["source"] == "harmonicvesicle analyse" and "selection_rule" in ds.attrs


def test_two_workers_give_the_same_records(tmp_path):
    """analyse --workers 2 shares the frames among processes; the records are the same as with one."""
    tif = _tif(tmp_path / "f.tif", _frames(n=32, blank=(5,)))
    one = analyse_frames(open_frames(tif))
    two = analyse_frames(open_frames(tif), workers=2)
    assert np.array_equal(one.status, two.status)
    assert np.array_equal(one.radius, two.radius, equal_nan=True)
    assert np.array_equal(one.noise, two.noise, equal_nan=True)


def test_a_plain_tiff_cut_short_is_said_so(tmp_path, capsys):
    """A plain (not ImageJ) TIFF cut short: its page index ends early; the frames it still lists are analysed
    and one warning line names the file."""
    import tifffile

    p = tmp_path / "plain.tif"
    tifffile.imwrite(p, _frames(n=4), photometric="minisblack")
    data = p.read_bytes()
    cut = tmp_path / "cut.tif"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "m.nc"
    assert main(["analyse", str(cut), "-o", str(out), "--pixel-size", "0.2", "--frame-interval", "0.1"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning" in err and str(cut) in err and "truncated" in err, err


def test_bright_interior_polarity(tmp_path):
    """The same frames with the contrast inverted (a vesicle brighter than its surroundings): polarity auto
    finds it and gives the same contour (within 0.01 px)."""
    fr = _frames(n=3)
    st = RenderSettings(**{**ST.__dict__, "noise": 0.0})
    base = blank_frame(st).astype(float)
    inv = np.clip(2 * base - fr.astype(float), 0, 65535).astype(np.uint16)
    a = analyse_frames(open_frames(_tif(tmp_path / "a.tif", fr)))
    b = analyse_frames(open_frames(_tif(tmp_path / "b.tif", inv)))
    assert b.settings["polarity"] == "auto" and not b.missing.any()
    assert np.max(np.abs(a.radius - b.radius)) < 0.01 * ST.pixel_size_um


def test_y_axis_convention(tmp_path):
    """y is up (against the rows) by default, as the renderer draws it: theta of the drawn ellipse (its major
    axis at 0.3 rad from x, counter-clockwise) is recovered; --y-down mirrors it."""
    tif = _tif(tmp_path / "f.tif", _frames(n=2))
    up = write_measured(analyse_frames(open_frames(tif)), tmp_path / "up.nc")
    down = write_measured(analyse_frames(open_frames(tif), y_down=True), tmp_path / "down.nc")
    th_up = xr.load_dataset(up)["theta"].values[0, 0]
    th_down = xr.load_dataset(down)["theta"].values[0, 0]
    from harmonicvesicle.observe.section import contour_observables

    truth = contour_observables(_section(0, 2)[None], 16).theta[0]
    assert abs(th_up - truth) < 0.01 and abs(th_down + truth) < 0.01
