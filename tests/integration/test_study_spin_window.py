"""studies/spin_window.py --quick: the spin moves the Hopf edge of the trembling window at chi = 10 (Delta 0.43).

The conclusion it checks: with the spin (the membrane's O(f) rigid rotation, Jeffery's term) the Hopf point of
the q_max 2 second-order model moves from about 1.39 to about 2.03, and DBPVM with the reduction's spin column
moves alike (1.45 -> 2.06). Oracles, independent of the study's own code where they can be:

* the study's DBPVM (its own RK4 on the sphere and finite-difference Jacobian) reproduces the project's DBPVM:
  the Hopf line of harmonicvesicle.reduced.bifurcation, 1.4520 (docs/physics.md), to 1e-4 (that table's
  rounding), and the first tumbling of the project's sweep, 1.6070 on a grid of 0.001
  (studies/results/second_order_window/window.csv), to 1.5e-3 (the grid plus the quick bisection's 5e-4);
* the spectral model with the spin tables zeroed is the model before the spin: its Hopf point equals the
  window study's second order, 1.3915, to 1e-4 (that file's rounding, computed by the same rule);
* the spectral model with the spin and DBPVM with the spin column agree as the two models agree without it
  (1.3915 against 1.4520: 0.06, the reduction's O(Delta) remainder): within 0.1, and both move by more than 0.5.
"""

import csv
import math
import os

import pytest

import spin_window as sw


@pytest.fixture(scope="module")
def quick(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("spin_window")
    return sw.run(True, str(out), log=lambda m: None), out


def test_outputs_written(quick):
    _, out = quick
    text = (out / "spin_window.md").read_text()
    assert "| DBPVM + spin column |" in text and "Farutin" in text
    with open(out / "spin_window.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4


def test_the_studys_dbpvm_is_the_projects_dbpvm(quick):
    res, _ = quick
    r = res[("DBPVM", 0.43)]
    assert abs(float(r["hopf_Lambda"]) - 1.4520) < 1e-4
    assert abs(float(r["tumbling_Lambda"]) - 1.6070) < 1.5e-3


def test_the_spin_moves_the_hopf_edge_of_both_models_alike(quick):
    res, _ = quick
    spec = float(res[(sw.sow.Spectral.label(2, "second", True), 0.43)]["hopf_Lambda"])
    bare = float(res[(sw.sow.Spectral.label(2, "second", False), 0.43)]["hopf_Lambda"])
    red = float(res[("DBPVM + spin column", 0.43)]["hopf_Lambda"])
    red0 = float(res[("DBPVM", 0.43)]["hopf_Lambda"])
    assert abs(bare - 1.3915) < 1e-4
    assert spec - bare > 0.5 and red - red0 > 0.5
    assert abs(spec - red) < 0.1


def test_the_quick_rows_equal_the_committed_results(quick):
    """The full study's file holds the same Hopf points as this quick run at Delta 0.43 (the same fixed point and
    eigenvalue rule; the continuation grids differ, so to the root finders' tolerances: brentq's 1e-8 on Lambda
    for DBPVM, 1e-7 for the spectral model, and 1e-6 for the guess's route to the same fixed point)."""
    res, _ = quick
    path = os.path.join(sw.HERE, "results", "spin_window", "spin_window.csv")
    with open(path) as fh:
        full = {(r["model"], float(r["excess_area"])): r for r in csv.DictReader(fh)}
    compared = 0
    for key, row in res.items():
        assert key in full, f"{key} missing from the committed table"
        h_quick, h_full = float(row["hopf_Lambda"]), float(full[key]["hopf_Lambda"])
        assert math.isfinite(h_quick) and math.isfinite(h_full)
        assert abs(h_quick - h_full) < 1e-6, (key, h_quick, h_full)
        compared += 1
    assert compared == 4
