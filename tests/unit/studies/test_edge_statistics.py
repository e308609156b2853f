"""The bootstrap edge of studies/edge_statistics.py on synthetic per-realisation fractions with known answers.

Oracles: a linear crossing without spread (the edge exactly, no error); the bootstrap error of one point's mean
against the binomial standard error sqrt(p (1 - p) / n); the edge's error against the delta method through the
crossing's formula; the share of resamples without a crossing against its probability. The resamples are
seeded, so the margins (several times the bootstrap's own sampling error) are fixed, not luck.
"""

import math

import numpy as np
import pytest
import xarray as xr

import edge_statistics as es


def test_a_linear_crossing_without_spread_is_read_exactly_with_no_error():
    x = np.array([1.8, 1.9, 2.0, 2.1, 2.2])
    y = 0.5 + (x - 1.95) / 0.5                         # through 1/2 at 1.95, between grid points
    rising = es.bootstrap_edge(x, [np.full(8, v) for v in y], rising=True, resamples=200)
    assert rising["edge"] == pytest.approx(1.95, abs=1e-12)
    assert rising["se"] == pytest.approx(0.0, abs=1e-12) and rising["no_crossing"] == 0
    falling = es.bootstrap_edge(x, [np.full(8, 1.0 - v) for v in y], rising=False, resamples=200)
    assert falling["edge"] == pytest.approx(1.95, abs=1e-12) and falling["se"] == pytest.approx(0.0, abs=1e-12)


def test_the_error_of_a_point_is_the_binomial_standard_error():
    n, k = 50, 15                                      # realisations entirely in the class or not: p = 0.3
    f = np.r_[np.ones(k), np.zeros(n - k)]
    b = es.bootstrap_edge([0.0, 1.0], [np.zeros(10), f], rising=True, resamples=4000, seed=3)
    p = k / n
    assert b["point_mean"][1] == pytest.approx(p)
    # the bootstrap's own relative error is about 1/sqrt(2 x 4000) = 1.1 %
    assert b["point_se"][1] == pytest.approx(math.sqrt(p * (1 - p) / n), rel=0.05)
    assert b["point_se"][0] == 0.0


def test_the_error_of_the_edge_follows_the_delta_method():
    # at x = 0 a fraction m0 = 0.2 from 100 binomial realisations (se 0.04), at x = 1 exactly 1: the edge is
    # (1/2 - m0)/(1 - m0) = 0.375, and its error |d edge/d m0| se = 0.5/(1 - m0)^2 x 0.04 = 0.03125
    f0 = np.r_[np.ones(20), np.zeros(80)]
    b = es.bootstrap_edge([0.0, 1.0], [f0, np.ones(16)], rising=True, resamples=4000, seed=5)
    assert b["edge"] == pytest.approx(0.375, abs=1e-12)
    assert b["se"] == pytest.approx(0.5 / 0.8 ** 2 * 0.04, rel=0.1)
    assert b["p16"] < 0.375 < b["p84"] and b["no_crossing"] == 0
    again = es.bootstrap_edge([0.0, 1.0], [f0, np.ones(16)], rising=True, resamples=4000, seed=5)
    assert again["se"] == b["se"]                      # seeded: the same resamples


def test_resamples_without_a_crossing_are_counted_and_left_out():
    # two realisations at the top point, 0 and 1: a resample's mean there is 0 (no crossing), 1/2 (edge 1) or 1
    # (edge 1/2) with probabilities 1/4, 1/2, 1/4; the crossings' spread is 0.5 sqrt(2)/3
    b = es.bootstrap_edge([0.0, 1.0], [np.zeros(4), np.array([0.0, 1.0])], rising=True, resamples=4000, seed=7)
    assert b["no_crossing"] / 4000 == pytest.approx(0.25, abs=0.03)      # 4.4 standard deviations
    assert b["edge"] == pytest.approx(1.0)
    assert b["se"] == pytest.approx(0.5 * math.sqrt(2) / 3, rel=0.1)


def test_pooled_sets_join_their_realisations_point_by_point():
    def ds(vals):
        a = np.asarray(vals, float)                    # (Lambda, realisation, class)
        return xr.Dataset({"realization_time_fraction": (("Lambda", "realization", "regime_class"), a)},
                          coords={"Lambda": [1.9, 2.0]})
    a = ds([[[0, 1, 0], [0, 0, 1]], [[0, 0, 1], [0, 0, 1]]])
    b = ds([[[0, 1, 0]], [[0, 1, 0]]])
    got = es.point_fractions([a, b], 2)
    assert [g.tolist() for g in got] == [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
    with pytest.raises(ValueError):
        es.point_fractions([a, ds([[[0, 1, 0]], [[0, 1, 0]], [[0, 1, 0]]]).assign_coords(Lambda=[1, 2, 3])], 2)
