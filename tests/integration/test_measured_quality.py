"""Measured vesicles, the defects of real movies on frames drawn here with numpy (independent of the
project's renderer): a blank frame, a gap in a folder's numbering, a saturated 8-bit movie, dust on the
membrane. Each gets its own record or flag, never a silent wrong value."""

import numpy as np
import pytest
from drawn_frames import C0, PX, SIZE, draw  # noqa: F401
from drawn_frames import stack as _stack

from harmonicvesicle.measured import FRAME_STATUS, analyse_frames, open_frames

pytest.importorskip("skimage")
tifffile = pytest.importorskip("tifffile")


def test_an_all_zero_frame_is_a_blank_frame_not_cut_by_the_border(tmp_path):
    """Frames 2 (all zero) and 4 (constant 20000) of six are recorded as missing with the status blank_frame;
    the other frames are found (ok). Before, the all-zero frame's flat field made the whole frame one dark
    region touching the border (cut_by_the_frame_border)."""
    frames = [draw(k) for k in range(6)]
    frames[2] = np.zeros((SIZE, SIZE))
    frames[4] = np.full((SIZE, SIZE), 20000.0)
    rec = analyse_frames(open_frames(_stack(tmp_path / "f.tif", frames)))
    names = [FRAME_STATUS[int(s)] for s in rec.status]
    assert names == ["ok", "ok", "blank_frame", "ok", "blank_frame", "ok"], names
    assert np.all(np.isnan(rec.radius[[2, 4]])) and np.all(np.isfinite(rec.radius[[0, 1, 3, 5]]))


def _folder(path, frames, numbers, fmt="frame_{:04d}.tif"):
    path.mkdir()
    for f, n in zip(frames, numbers):
        tifffile.imwrite(path / fmt.format(n), np.clip(np.rint(f), 0, 65535).astype(np.uint16), imagej=True,
                         resolution=(1 / PX, 1 / PX), metadata={"unit": "um", "finterval": 0.1})
    return path


def test_a_gap_in_the_folder_numbering_is_a_missing_record_not_a_shift(tmp_path):
    """Files frame_0000 .. frame_0009 without frame_0004 and frame_0005: ten records, 4 and 5 missing with the
    status frame_not_in_input, and every other record is the analysis of the file of its number (the oracle:
    the same files analysed from the complete folder, equal to the last bit), at time 0.1 x number. Before,
    frames 6..9 were records 4..7 (one interval early per absent frame) and the gap was not seen."""
    frames = [draw(k) for k in range(10)]
    full = analyse_frames(open_frames(_folder(tmp_path / "full", frames, range(10))))
    kept = [k for k in range(10) if k not in (4, 5)]
    src = open_frames(_folder(tmp_path / "gap", [frames[k] for k in kept], kept))
    rec = analyse_frames(src)
    assert rec.time.size == 10 and np.allclose(rec.time, 0.1 * np.arange(10))
    assert [FRAME_STATUS[int(s)] for s in rec.status[[4, 5]]] == ["frame_not_in_input"] * 2
    assert np.all(np.isnan(rec.radius[[4, 5]]))
    assert np.array_equal(rec.radius[kept], full.radius[kept])
    assert any("frame_not_in_input" in n and "frame 4" in n for n in rec.notes), rec.notes


def test_repeated_or_decreasing_frame_numbers_are_refused_naming_the_file(tmp_path, capsys):
    """frame_3.tif beside frame_003.tif (the same number twice), or a_5.tif before b_1.tif (a number that
    decreases along the sorted names): a one-line error naming the file, nothing written."""
    from harmonicvesicle.cli import main

    frames = [draw(k) for k in range(3)]
    dup = _folder(tmp_path / "dup", frames, [1, 3, 3], fmt="frame_{:d}.tif")
    (dup / "frame_3.tif").rename(dup / "frame_003.tif")
    tifffile.imwrite(dup / "frame_3.tif", np.zeros((SIZE, SIZE), np.uint16))
    dec = tmp_path / "dec"
    dec.mkdir()
    for name, f in zip(["a_5.tif", "b_1.tif"], frames):
        tifffile.imwrite(dec / name, np.clip(f, 0, 65535).astype(np.uint16))
    for folder, needle in ((dup, "repeats"), (dec, "decreases")):
        out = tmp_path / f"{folder.name}.nc"
        rc = main(["analyse", str(folder), "-o", str(out), "--pixel-size", str(PX), "--frame-interval", "0.1"])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and needle in err and "Traceback" not in err, err
        assert str(folder) in err and not out.exists()


def test_a_saturated_8_bit_movie_is_said_in_one_line_and_recorded(tmp_path):
    """An 8-bit movie exposed so that the halo (1.3 x background before the blur) is clipped at 255
    (background 230): one warning line names the file and saturation, and saturated_fraction in the file is
    above 1e-3 in every frame. The same vesicle exposed at background 120 (halo top ~150, 70 noise sd below
    255): no warning, saturated_fraction 0 (the probability of a pixel at 255 or 0 there is < 1e-300)."""
    import xarray as xr

    from harmonicvesicle.measured import analyse_input

    for bg, expect in ((230.0, True), (120.0, False)):
        tif = _stack(tmp_path / f"b{int(bg)}.tif", [draw(k, background=bg) for k in range(4)], dtype=np.uint8)
        lines = []
        out, _ = analyse_input(tif, tmp_path / f"b{int(bg)}.nc", warn=lines.append)
        said = [ln for ln in lines if "saturated" in ln]
        sat = xr.load_dataset(out)["saturated_fraction"].values[0]
        if expect:
            assert len(said) == 1 and str(tif) in said[0] and "\n" not in said[0], lines
            assert np.all(sat > 1e-3), sat
        else:
            assert not said and np.all(sat == 0), (lines, sat)


def test_dust_crossing_the_membrane_flags_the_frame_and_leaves_it_out(tmp_path):
    """A dark speck of 3 px radius (as dark as the interior) centred on the membrane in frames 3..5 of ten
    bulges the contour outward by up to ~3 px over a few samples (the clean contour's noise is ~0.02 px:
    over 100 robust sigmas): those frames are missing with the status outlier_contour_points and
    contour_outliers > 0; the seven clean frames are analysed exactly as without the dust (the same frames
    drawn with the same noise: equal to the last bit) and none is flagged (false-alarm probability 5e-7 per
    frame at the stated 6 sigma)."""
    R = 22.0
    dust = [(C0 + R * (1 + 0.12), C0, 3.0, 0.4)]           # on the membrane at phi = 0 (k = 3..5: ~0.2 rad turn)
    clean = [draw(k) for k in range(10)]
    dusty = [draw(k, extra=dust if 3 <= k <= 5 else ()) for k in range(10)]
    a = analyse_frames(open_frames(_stack(tmp_path / "a.tif", clean)))
    b = analyse_frames(open_frames(_stack(tmp_path / "b.tif", dusty)))
    names = [FRAME_STATUS[int(s)] for s in b.status]
    assert names == ["ok"] * 3 + ["outlier_contour_points"] * 3 + ["ok"] * 4, names
    assert np.all(b.outliers[3:6] > 0) and np.all(b.outliers[[0, 1, 2, 6, 7, 8, 9]] == 0)
    assert np.all(a.outliers == 0) and np.all(a.status == 0)
    keep = [0, 1, 2, 6, 7, 8, 9]
    assert np.array_equal(a.radius[keep], b.radius[keep])
