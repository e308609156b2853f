"""studies/rule_vs_rule.py --quick: the experiments' rule applied alike to the reduced and the spectral model.

The conclusion it checks: by one and the same rule, LTV, KFM and DBPVM are TR from their TT boundary (where
the fixed point's psi changes sign) to beyond their tumbling onset, so the rule-TR band of the stored noisy
spectral scan (TR at Lambda = 1.13, 1.42, 1.70 at S = 10 and 30, TT at 0.85, TU at 2.27) lies inside the
reduced models' rule-TR band, and the noise-free spectral model at S = 30, Lambda = 1.3 is a steady state with
negative inclination that the rule calls TR, as it calls LTV's psi < 0 fixed point.
"""

import math

import pytest

import rule_vs_rule as rvr
from harmonicvesicle.observe.regimes import TR, TT, TT_NEGATIVE_PSI, TU


@pytest.fixture(scope="module")
def quick(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("rule_vs_rule")
    return rvr.run(True, str(out), log=lambda m: None), out


def test_outputs_written(quick):
    _, out = quick
    for f in ("rule_vs_rule.md", "rule_vs_rule.csv", "rule_vs_rule.png"):
        assert (out / f).stat().st_size > 0
    text = (out / "rule_vs_rule.md").read_text()
    assert "| LTV | 30 |" in text and "| DBPVM | 10 |" in text and "spectral q4" in text


def test_reduced_rule_tr_band_starts_at_the_tt_boundary_and_passes_the_tumbling_onset(quick):
    res, _ = quick
    tol = 2.5e-3
    for (m, S), d in res["ranges"].items():
        tr = d["rule"][TR]
        assert len(tr) == 1, (m, S, tr)
        lo, hi = tr[0]
        assert abs(lo - d["tt_edge"]) < tol, (m, S, lo, d["tt_edge"])
        assert 1.65 < hi < 1.85, (m, S, hi)
        # the dynamical psi < 0 fixed point band starts at the same edge and the rule calls all of it TR
        (nlo, nhi), = d["dyn"][TT_NEGATIVE_PSI]
        assert abs(nlo - d["tt_edge"]) < tol and 1.38 < nhi < 1.45
        assert lo - tol <= nlo and nhi <= hi
        # the rule's TU starts later than the dynamical tumbling: part of the tumbling cycles are rule-TR
        tu_dyn = min(a for a, _ in d["dyn"][TU])
        assert tu_dyn < hi - 0.1
        assert d["rule"][TT][0][0] == 0.8 and d["rule"][TU][-1][1] == 2.6
    assert abs(res["ranges"]["LTV", 30.0]["tt_edge"] - 2 / math.sqrt(3)) < 1e-12


def test_stored_noisy_scan_is_inside_the_reduced_models_rule_band(quick):
    res, _ = quick
    c = res["conclusion"]
    for S in (10.0, 30.0):
        pts = c[f"stored_noisy_S{S:g}_TR_points"]
        assert [round(x, 2) for x in pts] == [1.13, 1.42, 1.7]
        lo = min(c[f"{m}_S{S:g}_rule_TR"][0][0] for m in ("LTV", "KFM", "DBPVM"))
        hi = max(c[f"{m}_S{S:g}_rule_TR"][0][1] for m in ("LTV", "KFM", "DBPVM"))
        assert all(lo - 0.01 <= x <= hi for x in pts)
        stored = {round(r["Lambda"], 2): r["rule"] for r in res["spectral"]
                  if r["source"] == "spectral_noisy_stored" and r["S"] == S}
        assert stored[0.85] == "TT" and stored[2.27] == "TU"
        for m in ("LTV", "KFM", "DBPVM"):     # the reduced models agree with the scan at its TT and TU points
            d = res["ranges"][m, S]
            assert d["rule"][TT][0][1] > 0.85 and d["rule"][TU][0][0] < 2.266


def test_noise_free_spectral_is_a_steady_negative_inclination_that_the_rule_calls_tr(quick):
    res, _ = quick
    (row,) = [r for r in res["spectral"] if r["source"] == "spectral_noise_free"]
    assert row["S"] == 30.0 and row["Lambda"] == 1.3 and row["q_max"] == 4
    assert row["rule"] == "TR" and row["dynamical"] == "TT_negative_psi"
    assert -0.04 < row["theta_mean"] < -0.02 and row["late_rms"] < 0.01


def test_rule_helpers():
    assert rvr.reduced_rule("ltv", 30.0, 1.0)[0] == TT
    r, mean, rms = rvr.reduced_rule("ltv", 30.0, 1.3)
    assert r == TR and mean < 0 and rms < 1e-6          # a fixed point with psi < 0: rule TR
    assert rvr.reduced_rule("ltv", 30.0, 2.0)[0] == TU
    assert rvr.reduced_dynamical("ltv", 30.0, 1.3) == TT_NEGATIVE_PSI
    grid = [0.8, 1.0, 1.2]
    labels, edges = rvr.labels_and_edges(lambda x: TT if x < 1.1 else TR, grid, 1e-6)
    assert labels == [TT, TT, TR] and abs(edges[0][0] - 1.1) < 1e-6
    rg = rvr.ranges_from_edges(grid, labels, edges)
    assert rg[TT] == [(0.8, pytest.approx(1.1, abs=1e-6))] and rg[TR][0][1] == 1.2
    cr = rvr.coarse_ranges([1.0, 0.8, 1.2, 1.4], ["TT", "TT", "TR", "TT"])
    assert cr["TR"] == [(1.2, 1.2, (1.0, 1.2), (1.2, 1.4))] and len(cr["TT"]) == 2
