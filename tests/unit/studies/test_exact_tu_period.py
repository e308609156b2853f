"""The step series of studies/exact_tu_period.py: the first-order extrapolation to a zero step on a series with a
known limit, and the slope reading of a period on a synthetic tumbling theta(t)."""

import math

import numpy as np
import pytest
import xarray as xr

import exact_tu_period as etp


def test_a_first_order_series_extrapolates_to_its_limit():
    p = {dt: 1.03 + 2.5 * dt for dt in (0.1, 0.02, 0.01)}
    p0, u = etp.extrapolated(p)
    assert p0 == pytest.approx(1.03, abs=1e-12) and u == pytest.approx(2.5 * 0.01)
    assert all(math.isnan(x) for x in etp.extrapolated({0.01: 1.0}))


def test_the_period_of_a_uniformly_turning_axis_by_both_readings(tmp_path):
    omega, ratio = 0.2, 1.07                        # the axis turns once per ratio * 2 pi/omega
    T = 2 * math.pi / omega
    t = np.arange(1, 2001) * 0.05 * T / 10
    th = (2 * math.pi * t / (ratio * T) + math.pi / 2) % math.pi - math.pi / 2   # pi-periodic theta, a turn per P
    ds = xr.Dataset({"regime": (("realization",), [2]), "segment_vorticity_per_s": (("segment",), [omega]),
                     "segment_start_s": (("segment",), [0.0]), "segment_end_s": (("segment",), [float(t[-1])]),
                     "period": (("realization",), [ratio * T]), "theta": (("realization", "time"), th[None])},
                    coords={"time": t})
    ds.to_netcdf(tmp_path / "run.nc")
    r = etp.periods_of(tmp_path / "run.nc")
    assert r["rule_ratio"] == pytest.approx(ratio) and r["slope_ratio"] == pytest.approx(ratio, rel=1e-9)
    assert r["samples_per_half_turn"] == pytest.approx(0.5 * ratio * T / (t[1] - t[0]))
    assert r["revolutions"] == pytest.approx(0.8 * t[-1] / (ratio * T))
