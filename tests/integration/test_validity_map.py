"""Smoke test of studies/validity_map.py: its helpers, one small case per kind, the report on a tiny map."""

import math

import numpy as np
import pytest

import validity_map as vm


def test_l2_angle_is_the_observed_inclination_of_a_pure_l2_state():
    p = vm.expanded_problem(4, 3, 0.5)
    u = np.zeros(p.n_modes)
    u[vm.mode_index(p.modes, 2, 0)] = -0.3
    for theta in (0.1, 0.45, -0.3):
        u[vm.mode_index(p.modes, 2, 2)] = 0.4 * math.cos(2 * theta)
        u[vm.mode_index(p.modes, 2, -2)] = 0.4 * math.sin(2 * theta)
        assert abs(vm.l2_angle(p.modes, u) - theta) < 1e-14
        assert abs(float(vm.inclination(p.modes, u)) - theta) < 1e-12


def test_rotation_generator_is_a_zero_mode_of_the_exact_energy():
    p = vm.expanded_problem(4, 3, 0.64)
    u = vm.sphere_state(p)
    u[vm.mode_index(p.modes, 4, 2)] = 0.02
    g = vm.geometry(p.modes)
    r = vm.rotation_generator(p.modes, u)
    ev = g.evaluate(u)
    assert np.linalg.norm(r) > 0.1
    assert abs(ev.grad_energy @ r) < 1e-11 * np.linalg.norm(ev.grad_energy) * np.linalg.norm(r)
    assert abs(ev.grad_area @ r) < 1e-11 * np.linalg.norm(ev.grad_area) * np.linalg.norm(r)


def test_ground_state_q2_cubic_and_exact():
    """q_max 2, Delta 0.64: the cubic kernel's relaxed state and constrained minimum agree (F 28.698,
    sigma -5.343, found before this study); the exact minimum (F 29.017, sigma -6.463) is a strict local
    minimum; the cubic energy is off by 0.32 kappa there (a disagreement), its tension just within tolerance."""
    states = {}
    row = vm.ground_expanded(3, 0.64, 2, states)
    assert row["relax_status"] == "converged" and row["relax_min_agree"] is True
    assert abs(row["F"] - 28.6976) < 1e-3 and abs(row["sigma"] + 5.3434) < 1e-3
    assert abs(row["area_error"]) > 1e-3          # the cubic area is not the true area
    ex = vm.ground_exact(0.64, 2, states, second_way=False)
    assert ex["status"] == "ok" and ex["min_is_local_min"] is True
    assert ex["grid_conv_values"] < vm.GRID_TOL_VALUES and abs(ex["min_area_error"]) < 1e-10
    vm.add_marks([row, ex])
    assert abs(ex["F"] - 29.0165) < 1e-3 and abs(ex["sigma"] + 6.4628) < 1e-3
    assert abs(row["dF"] + 0.3189) < 1e-3 and row["agree_F"] is False and row["agree_sigma"] is True
    assert row["agree"] is False


def test_tank_treading_q2_cubic():
    states = {}
    vm.ground_expanded(3, 0.3, 2, states)
    row = vm.tt_case("3", 0.3, 2, states)
    assert row["regime"] == "TT" and row["tt_start"] == "ground state"
    assert 0.0 < row["theta"] < math.pi / 4
    assert abs(row["theta"] - row["theta_l2"]) < 1e-12     # q_max 2: the section is the l = 2 part


def test_marks_and_trust_summary():
    def g(energy, d, q, F, s):
        r = vm.empty_row("ground", energy, d, q)
        r.update(F=F, sigma=s)
        return r
    rows = [g("exact", 0.1, 2, 26.0, -6.0), g("exact", 0.5, 2, 27.0, -5.0),
            g("3", 0.1, 2, 26.05, -5.9), g("3", 0.5, 2, 27.5, -5.0)]
    vm.add_marks(rows)
    assert rows[2]["agree"] is True and rows[3]["agree"] is False
    rows = [{k: vm.fmt(v) for k, v in r.items()} for r in rows]
    ts = vm.trust_summary(rows, (0.1, 0.5), (2,))
    assert ts[("3", "ground")][0] == 0.1 and ts[("3", "ground")][1][0] == 0.5


def test_quick_ground_map_writes_outputs(tmp_path):
    rows = vm.main(["--quick", "--out", str(tmp_path), "--kinds", "ground", "--deltas", "0.2", "--qmax", "2",
                    "--energies", "3", "exact"])
    assert {r["energy"] for r in rows} == {"3", "exact"}
    for name in ("validity_map.csv", "validity_map.md", "validity_map.png", "validity_map_states.npz"):
        assert (tmp_path / name).stat().st_size > 0
    again = vm.main(["--quick", "--out", str(tmp_path), "--kinds", "ground", "--deltas", "0.2", "--qmax", "2",
                     "--energies", "3", "exact"])          # resumable: nothing recomputed
    assert sorted(vm.num(r["seconds"]) for r in again) == pytest.approx(sorted(vm.num(r["seconds"]) for r in rows))
