"""Measured vesicles: tracking across frames. A larger neighbour drifting into the central third must not
replace the vesicle (frames drawn here with numpy, tests/drawn_frames.draw)."""

import numpy as np
import pytest

from harmonicvesicle.measured import FRAME_STATUS, DetectionSettings, analyse_frames, open_frames
from drawn_frames import draw
from drawn_frames import stack as _stack

pytest.importorskip("skimage")

SIZE = 256
C = (SIZE - 1) / 2.0


def _movie(tmp_path, n=32, lost=(30, 31)):
    """A vesicle of R_eq ~20 px at the centre and a larger disc (26 px) approaching along the diagonal, its
    centre from 110 px to 63.5 px from the frame centre (1.5 px per frame): inside the central third
    (85 px) from frame 17 on, never touching the vesicle (gap >= 17 px). In the frames ``lost`` the vesicle
    is not drawn (only the neighbour)."""
    frames = []
    for k in range(n):
        d = (110.0 - 1.5 * k) / np.sqrt(2.0)
        frames.append(draw(k, size=SIZE, radius=20.0, extra=[(C + d, C + d, 26.0, 0.4)], vesicle=k not in lost))
    return _stack(tmp_path / "m.tif", frames)


def test_a_larger_neighbour_entering_the_central_third_does_not_replace_the_vesicle(tmp_path):
    """From frame 17 the central rule alone takes the neighbour (the old behaviour: the centroid jumps ~85 px,
    status ok). With tracking, frames 17..29 are the vesicle, flagged frame_jump = 1 with status ok, and their
    radius equals, to the last bit, the analysis with a seed point at the frame centre (the oracle: the
    contour that encloses the vesicle's centre); the centroid moves by less than 1 px over the movie (the
    drawn vesicle does not move; the noise moves the centroid by ~0.01 px). Frames 30 and 31 hold only the
    neighbour: no contour continues the vesicle, so they are missing with the status vesicle_jump."""
    tif = _movie(tmp_path)
    rec = analyse_frames(open_frames(tif))
    seeded = analyse_frames(open_frames(tif), settings=DetectionSettings(seed_px=(C, C)))
    names = [FRAME_STATUS[int(s)] for s in rec.status]
    assert names[:30] == ["ok"] * 30 and names[30:] == ["vesicle_jump"] * 2, names
    assert rec.jump[:17].sum() == 0 and np.all(rec.jump[17:] == 1), rec.jump
    assert np.array_equal(rec.radius[:30], seeded.radius[:30])
    assert np.max(np.hypot(*(rec.centroid[:30] - rec.centroid[0]).T)) < 1.0 * 0.2
    assert np.all(np.isnan(rec.radius[30:]))
    assert any("vesicle_jump" in n for n in rec.notes)


def test_tracking_gives_the_same_records_whatever_the_worker_count(tmp_path):
    """Detection runs in worker chunks, the tracking along time in the parent: one and two workers give the
    same status, jump flags and radii (equal to the last bit), with the neighbour's takeover inside the
    second worker's chunk and across the chunk boundary (frame 16)."""
    tif = _movie(tmp_path)
    one = analyse_frames(open_frames(tif))
    two = analyse_frames(open_frames(tif), workers=2)
    assert np.array_equal(one.status, two.status) and np.array_equal(one.jump, two.jump)
    assert np.array_equal(one.radius, two.radius, equal_nan=True)
