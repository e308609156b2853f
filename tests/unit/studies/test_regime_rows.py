"""studies/regime_rows.py on a synthetic diagram with known answers: which points belong to a regime (purity),
the regime means with their standard errors, the ratios' first-order errors, the TU period ratio over
2 pi/omega and its rank correlation with S."""

import math

import numpy as np
import pytest
import xarray as xr

import regime_rows as rr


def _diagram():
    S, L = np.array([4.0, 10.0, 30.0, 60.0]), np.array([0.8, 2.0, 3.0])
    tf = np.zeros((4, 3, 3))
    tf[:, 0, 0] = 1.0                                   # Lambda 0.8: TT everywhere
    tf[:, 1, 1] = [1.0, 0.85, 0.79, 1.0]                # Lambda 2.0: TR, one point below the purity
    tf[:, 1, 2] = 1.0 - tf[:, 1, 1]
    tf[:, 2, 2] = 1.0                                   # Lambda 3.0: TU
    A = np.zeros((4, 3, 2))
    A[:, 0] = [[1.0, 0.1], [1.2, 0.1], [1.4, 0.1], [1.6, 0.1]]
    A[:, 1] = [[0.8, 0.2], [0.8, 0.2], [9.0, 9.0], [0.8, 0.2]]
    A[:, 2] = [[0.7, 0.3]] * 4
    omega = np.full((4, 3), 2.0)
    period = np.full((4, 3), np.nan)
    period[:, 2] = np.pi * np.array([1.4, 1.3, 1.2, 1.1])     # ratios 1.4 .. 1.1 falling with S
    return xr.Dataset({"time_fraction": (("S", "Lambda", "regime_class"), tf),
                       "A_mean": (("S", "Lambda", "q"), A), "vorticity_per_s": (("S", "Lambda"), omega),
                       "period_s": (("S", "Lambda"), period)}, coords={"S": S, "Lambda": L, "q": [2, 3]})


def test_regime_means_take_the_pure_points_with_the_error_of_a_mean():
    m = rr.regime_means(_diagram(), 0.8)
    mean, se, n = m["TT"]
    assert n == 4 and mean[0] == pytest.approx(1.3)
    assert se[0] == pytest.approx(np.std([1.0, 1.2, 1.4, 1.6], ddof=1) / 2)
    mean, se, n = m["TR"]
    assert n == 3 and mean[0] == pytest.approx(0.8) and se[0] == pytest.approx(0.0, abs=1e-15)  # the 0.79 point out
    assert rr.regime_means(_diagram(), 0.9)["TR"][2] == 2


def test_a_ratio_carries_both_relative_errors():
    v, e = rr.ratio(2.0, 0.2, 1.0, 0.05)
    assert v == pytest.approx(2.0) and e == pytest.approx(2.0 * math.hypot(0.1, 0.05))


def test_tu_period_ratio_and_its_rank_correlation_with_S():
    (L, v, e, n, rho), = rr.tu_periods(_diagram(), 0.8)
    assert L == pytest.approx(3.0) and n == 4
    assert v == pytest.approx(1.25) and e == pytest.approx(np.std([1.4, 1.3, 1.2, 1.1], ddof=1) / 2)
    assert rho == pytest.approx(-1.0)


def test_a_purity_out_of_range_is_one_line(tmp_path):
    with pytest.raises(SystemExit, match="--purity 0.3 out of range"):
        rr.main(["--purity", "0.3", "--out", str(tmp_path)])
