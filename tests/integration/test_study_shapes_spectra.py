"""studies/shapes_spectra.py --quick: shapes and fluctuation spectra per regime (study 4).

The conclusion it checks, on the quick mode (q_max 4, Delta 0.64, S = 10, shear / Lambda 1.45 / Lambda 3,
2 realisations, 3-8 flow periods per segment): the flows reach TT, TR and TU as the project's phase diagram
says; mode 1 is small; the trilobed mode A_3 is larger in TR and TU than in TT (the experiments' "several
times" is a separate, full-mode question: the quick mode gives about 1.45 times); the low mode A_2 fluctuates
far less in TT than in TR and TU; and the files are written.
"""

import math

import numpy as np
import pytest

import shapes_spectra as ss


@pytest.fixture(scope="module")
def quick(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("shapes_spectra")
    return ss.run(True, str(out), log=lambda m: None), out


def test_outputs_written(quick):
    res, out = quick
    for f in ("shapes_spectra.md", "shapes_spectra.csv", "shapes_spectra.nc", "shapes_spectra_modes.png",
              "shapes_spectra_fluctuations.png", "shapes_spectra_contours.png", "shapes_spectra_tr_intermittency.png"):
        assert (out / f).stat().st_size > 0, f
    text = (out / "shapes_spectra.md").read_text()
    assert "## Verdicts" in text and "Run time" in text and "shared 2-core machine" in text
    import xarray as xr

    with xr.open_dataset(out / "shapes_spectra.nc") as ds:
        assert ds.sizes["row"] == len(res["rows"]) == 6       # 3 segments x 2 realisations
        assert np.all(np.isfinite(ds["A_mean"].values[:, :5]))


def test_regimes_are_reached(quick):
    res, _ = quick
    got = [(r["intended"], r["regime"]) for r in res["rows"]]
    # TT (shear, Lambda 0.57) and TU (Lambda 3) are far from the edges (TT ends near 1.0, TU is the majority
    # from 1.9-2.2): every realisation must reach them. TR at 1.45 lies mid-band (1.00-1.80 at S = 10).
    assert all(g == i for i, g in got), got


def test_shapes_per_regime(quick):
    res, _ = quick
    tab = {t["regime"]: t for t in res["conclusion"]["shape_table"]}
    for name in ("TT", "TR", "TU"):
        assert tab[name]["n"] == 2
        # mode 1 is small: about the area centroid it vanishes at linear order (measured 0.012-0.02 of A_2)
        assert tab[name]["A"][1] < 0.05 * tab[name]["A"][2]
    # A_3 larger in TR/TU than in TT. Measured 1.43-1.47 times; realisation-to-realisation spread of the mean
    # A_3 is about 15 % (0.080-0.110 um in TU), i.e. about 0.1 on the ratio of 2-realisation means, so 1.15
    # is 3 such errors below the measured value, and still excludes "no difference" (ratio 1).
    for name in ("TR", "TU"):
        assert tab[name]["A"][3] > 1.15 * tab["TT"]["A"][3], (name, tab[name]["A"][3], tab["TT"]["A"][3])
    # low modes fluctuate far less in TT: measured fluct A_2 TT/TR and TT/TU about 0.01; the bound 0.1 leaves a
    # factor 10 (the experiments' "much less").
    for name in ("TR", "TU"):
        assert tab["TT"]["F"][2] < 0.1 * tab[name]["F"][2]
    # every realisation's spectrum stays below the zero-tension law (measured 0.04-0.09 of it, q = 3, 4): the
    # simulated contour fluctuation is var|r_q|, smaller than the <|r_q|^2> of the references
    for r in res["rows"]:
        assert 0 < r["ratio_eps_zero_tension"] < 0.5


def test_helpers():
    q = np.arange(9, dtype=float)
    y = np.full(9, np.nan)
    y[1:] = 3.0 / q[1:] ** 4
    assert ss.fitted_exponent(y, (3, 4, 5, 6)) == pytest.approx(-4.0)
    z = ss.zero_tension_spectrum(q[1:])
    assert z[2] == pytest.approx(ss.R0_UM ** 2 / ss.KAPPA_KT / 81)
    zz = np.r_[np.nan, z]
    assert ss.geometric_ratio(0.5 * zz, zz, (3, 4, 5)) == pytest.approx(0.5)
    assert math.isnan(ss.geometric_ratio(-zz, zz, (3, 4)))
    # the large-S eps(q) at q = 3, S = 10, Delta = 0.64: r0^2 kT/(kappa 2 5 (12 + 0.77 10 0.8))
    assert ss.large_s_spectrum([3], 10.0, 0.64)[0] == pytest.approx(4.0 / (10 * (12 + 6.16)))
    # Lambda of the shear flow at Delta 0.64: (23 + 32)/(8 sqrt(30 pi)) 0.8
    assert ss.lambda_of(0.64, 1.0) == pytest.approx(55 / (8 * math.sqrt(30 * math.pi)) * 0.8)
    # coincidence: A_2 dips exactly where A_3 peaks and theta is minimal
    dt, P = 1.0, 50.0
    t = np.arange(2000) * dt
    a2 = 1.0 + 0.2 * np.cos(2 * np.pi * t / P)
    a3 = 0.1 - 0.05 * np.cos(2 * np.pi * t / P)
    th = 0.1 + 0.05 * np.cos(2 * np.pi * t / P)
    c = ss.coincidence(a2, a3, th, dt, P)
    assert c["corr_A2_A3"] == pytest.approx(-1.0) and c["corr_A2_theta"] == pytest.approx(1.0)
    assert c["n_A2_minima"] >= 38 and c["frac_A3_max"] == 1.0 and c["frac_theta_min"] == 1.0
    assert c["chance_A3_max"] == pytest.approx(0.2, abs=0.02)     # 40 peaks x (2 x 5 samples) / 2000
    # A_3 delayed by 12 samples (about a quarter period): no coincidence within P/10, no zero-lag correlation
    # (cos(2 pi 12/50) = 0.06), and the lagged correlation finds the delay
    c2 = ss.coincidence(a2, np.roll(a3, 12), th, dt, P)
    assert c2["frac_A3_max"] == 0.0 and abs(c2["corr_A2_A3"]) < 0.1
    assert c2["best_corr_A2_A3"] == pytest.approx(-1.0, abs=1e-6) and c2["best_lag_A2_A3_T"] == pytest.approx(0.24)
