"""The per-S differences of studies/headline_edges.py between two diagrams (q_max 8 against 6, say) on synthetic
rows with known answers: the differences, their errors in quadrature, the weighted mean with its error (scaled
by sqrt(chi^2/dof) only where the scatter exceeds the errors), and a refusal of different S grids."""

import math

import pytest

import headline_edges as he


def _rows(S, tt, tu, err):
    return [{"S": s, "tt_edge": a, "tt_error": err, "tu_edge": b, "tu_error": err} for s, a, b in zip(S, tt, tu)]


def test_a_constant_shift_is_found_with_the_error_of_a_mean():
    S = [4.0, 10.0, 30.0, 60.0]
    ref = _rows(S, [1.0, 1.02, 1.01, 1.0], [1.9, 2.0, 2.2, 2.3], 0.03)
    new = _rows(S, [1.0, 1.02, 1.01, 1.0], [2.0, 2.1, 2.3, 2.4], 0.04)
    d = he.differences(new, ref)
    for r in d["rows"]:
        assert r["tu"] == pytest.approx(0.1) and r["tt"] == pytest.approx(0.0, abs=1e-15)
        assert r["tu_error"] == pytest.approx(0.05)                 # hypot(0.03, 0.04)
    mean, err, chi2, n = d["tu"]
    assert mean == pytest.approx(0.1) and n == 4 and chi2 == pytest.approx(0.0, abs=1e-20)
    assert err == pytest.approx(0.05 / 2)                            # no scatter: the error of a mean of 4


def test_scatter_beyond_the_errors_widens_the_error_of_the_mean():
    S = [4.0, 10.0, 30.0, 60.0]
    ref = _rows(S, [1.0] * 4, [2.0] * 4, 0.0)
    new = _rows(S, [1.0] * 4, [2.2, 1.8, 2.2, 1.8], 0.01)           # +-0.2 where the errors say 0.01
    mean, err, chi2, n = he.differences(new, ref)["tu"]
    assert mean == pytest.approx(0.0, abs=1e-12)
    assert chi2 == pytest.approx(4 * 0.2 ** 2 / 0.01 ** 2 / 3)
    assert err == pytest.approx(0.01 / 2 * math.sqrt(chi2))


def test_different_S_grids_are_refused():
    with pytest.raises(SystemExit, match="different S grids"):
        he.differences(_rows([4.0, 10.0], [1, 1], [2, 2], 0.1), _rows([4.0, 12.0], [1, 1], [2, 2], 0.1))
