"""The studies' second-order variants (``--hydrodynamics second`` of studies 4 and 5 and the exact runs' step
chosen by accuracy in exact_tt_edge): the scenes they build differ from the leading-order ones in the
hydrodynamics (and, for study 4, in the vesicles the mobility validity map admits) and nothing else, and the
exact runs with a time tolerance are other files than the fixed-step ones."""

import exact_tt_edge as ete
import shapes_spectra as ss
import transients as tr
from harmonicvesicle.model.mobility import mobility_valid_excess_area


def test_study_4_keeps_the_vesicles_the_mobility_map_admits():
    lead, second = ss.config(False), ss.config(False, "second")
    top = mobility_valid_excess_area(second.q_max)
    assert second.vesicles == tuple(D for D in lead.vesicles if D <= top) and second.vesicles
    assert second.intermittent == tuple(D for D in lead.intermittent if D <= top) and second.intermittent
    assert any(D > top for D in lead.vesicles)             # the filter does remove a vesicle
    a = ss.make_scene("x", 0.64, [ss.segment(0.64, 10.0, {"Lambda": 1.45}, 2, "TR")], lead, "x.nc")
    b = ss.make_scene("x", 0.64, [ss.segment(0.64, 10.0, {"Lambda": 1.45}, 2, "TR")], second, "x.nc")
    assert a.model.hydrodynamics == "leading" and b.model.hydrodynamics == "second"
    assert a.flow == b.flow and a.run == b.run and a.vesicle == b.vesicle
    moved = dict(ss.config(False, "second", 2.0, 4.0).regime_flows)     # the segments moved to another order's
    assert moved["TR"] == {"Lambda": 2.0} and moved["TU"] == {"Lambda": 4.0} and moved["TT"] == dict(ss.REGIME_FLOWS)["TT"]


def test_study_5_scenes_differ_in_the_hydrodynamics_only():
    flows = [{"duration_s": 100.0, "S": 30.0, "Lambda": 1.45}]
    a = tr.scene_dict(flows, 6, True, 4, 5, "x.nc")
    b = tr.scene_dict(flows, 6, True, 4, 5, "x.nc", hydrodynamics="second")
    assert a["model"].pop("hydrodynamics") == "leading" and b["model"].pop("hydrodynamics") == "second"
    assert a == b
    assert tr.PHASE_FILES["second"] != tr.PHASE_FILES["leading"]


def test_exact_runs_with_a_time_tolerance_are_other_files():
    fixed = ete.run_name(0.64, 10.0, "L1.8", 4, "exact", 1e-2, 15.0)
    tol = ete.run_name(0.64, 10.0, "L1.8", 4, "exact", 1e-2, 15.0, time_tolerance=1e-3)
    assert fixed != tol and "dt-tol0.001" in tol
    assert ete.run_name(0.64, 10.0, "L1.8", 4, "leading", 1e-2, 15.0, time_tolerance=1e-3) == \
        ete.run_name(0.64, 10.0, "L1.8", 4, "leading", 1e-2, 15.0)
    d = ete.scene_dict(0.64, 10.0, 1.8, 4, "exact", 15.0, 1e-2, 0.02, "x", time_tolerance=1e-3)
    assert d["model"]["stokes_time_order"] == 2 and d["model"]["stokes_time_tolerance"] == 1e-3
    assert "step_s" not in d["run"]                        # the step starts at the stability step
    f = ete.scene_dict(0.64, 10.0, 1.8, 4, "exact", 15.0, 1e-2, 0.02, "x")
    assert f["model"]["stokes_time_order"] == 1 and f["run"]["step_s"] == f["run"]["sample_interval_s"]


def test_the_exact_transients_scenes_differ_in_the_hydrodynamics_only():
    """studies/exact_transient.py: the three orders' switch scenes are study 5's forward TT -> TR switch at
    q_max 4 (Lambda 0.7 then 1.45 at S 30, whole samples) and differ in model.hydrodynamics (and the exact one's
    stokes settings) alone (the settling rules are study 5's, tested in tests/integration/test_study_transients.py)."""
    import exact_transient as xt

    scenes = {h: xt.scene_dict(h, 3.0, 12.0, 2.0, 1e-2, 1e-3, "x") for h in xt.ORDERS}
    ex = scenes["exact"]["model"]
    assert ex.pop("stokes_time_tolerance") == 1e-3 and ex.pop("stokes_time_order") == 2
    assert ex.pop("stokes_tolerance") == 1e-2
    models = [scenes[h]["model"].pop("hydrodynamics") for h in xt.ORDERS]
    assert models == list(xt.ORDERS) and scenes["leading"] == scenes["second"] == scenes["exact"]
    f = scenes["leading"]["flow"]
    assert [g["Lambda"] for g in f] == [tr.LAMBDA_OF["TT"], tr.LAMBDA_OF["TR"]] and all(g["S"] == 30.0 for g in f)
    P = tr.flow_period(30.0, tr.LAMBDA_OF["TR"])
    assert abs(f[1]["duration_s"] - 12.0 * P) <= 1.0 and f[1]["duration_s"] % 2.0 == 0.0
