"""Tests of harmonicvesicle.model.exact_compiled: the compiled exact geometry against the numpy reference
(exact_geometry.ExactGeometry.evaluate, itself tested in test_exact_geometry.py), and the runtime grid rule."""

import math

import numpy as np
import pytest

from harmonicvesicle.model.exact_compiled import (EMPTY_GEOMETRY, choose_grid, evaluate_on, exact_evaluate,
                                            geometry_tables, grid_change)
from harmonicvesicle.model.exact_geometry import ExactGeometry, default_grid


def all_modes(q):
    return np.array([(l, m) for l in range(2, q + 1) for m in range(-l, l + 1)], dtype=np.int64)


def mode_set(q, which, seed=0):
    """All modes, only even l, or only m >= 0, in a shuffled order (the compiled code must not assume any)."""
    modes = all_modes(q)
    if which == "even_l":
        modes = modes[modes[:, 0] % 2 == 0]
    elif which == "m_nonneg":
        modes = modes[modes[:, 1] >= 0]
    if which != "all":
        modes = modes[np.random.default_rng(seed).permutation(len(modes))]
    return np.ascontiguousarray(modes)


def smooth_state(modes, amplitude, seed):
    l = modes[:, 0]
    return amplitude * np.random.default_rng(seed).normal(size=len(modes)) * 6.0 / (l * (l + 1))


def prolate_state(modes, delta, seed=0):
    """The prolate l = 2 shape plus thermal-like higher modes (u_lm ~ 0.2/sqrt((l-1)(l+2)l(l+1))), the (2, 0)
    amplitude set so that the exact area is 4 pi + delta (bisection on a fine grid)."""
    l = modes[:, 0]
    u = 0.2 * np.random.default_rng(seed).normal(size=len(modes)) / np.sqrt((l - 1) * (l + 2) * l * (l + 1))
    i20 = int(np.flatnonzero((modes[:, 0] == 2) & (modes[:, 1] == 0))[0])
    geo = geometry_tables(modes, *default_grid(int(l.max()), 24, 12))

    def excess(a):
        v = u.copy()
        v[i20] = a
        return evaluate_on(geo, v, 0)[0][0] - 4 * math.pi - delta

    lo, hi = 0.0, 0.1
    while excess(hi) < 0:
        lo, hi = hi, hi + 0.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0 else (lo, mid)
    u[i20] = 0.5 * (lo + hi)
    return u


def compiled(geo, u, want):
    ge = np.full(len(u), 7.0)
    ga = np.full(len(u), 7.0)
    a, f, u00 = exact_evaluate(np.ascontiguousarray(u), geo, want, ge, ga)
    return a, f, u00, ge, ga


@pytest.mark.parametrize("q", [2, 4, 6])
@pytest.mark.parametrize("which", ["all", "even_l", "m_nonneg"])
def test_agrees_with_numpy_reference(q, which):
    modes = mode_set(q, which, seed=q)
    u = smooth_state(modes, 0.15, seed=10 + q)
    ref = ExactGeometry(modes).evaluate(u)
    geo = geometry_tables(modes)
    for want in (0, 1, 2):
        a, f, u00, ge, ga = compiled(geo, u, want)
        assert abs(a - ref.area) < 1e-13 * ref.area
        assert abs(u00 - ref.u00) < 1e-13
        if want == 1:
            assert math.isnan(f)
        else:
            assert abs(f - ref.energy) < 1e-13 * ref.energy
        if want >= 1:
            assert np.max(np.abs(ga - ref.grad_area)) < 1e-12 * np.max(np.abs(ref.grad_area))
        else:
            assert np.all(ga == 7.0)                     # untouched
        if want == 2:
            assert np.max(np.abs(ge - ref.grad_energy)) < 1e-12 * np.max(np.abs(ref.grad_energy))
        else:
            assert np.all(ge == 7.0)


@pytest.mark.parametrize("n_theta,n_phi", [(30, 61), (31, 62)])
def test_odd_and_even_phi_grids(n_theta, n_phi):
    """An odd n_phi takes the path without the half-period split; both agree with the reference on that grid."""
    modes = mode_set(4, "all")
    u = smooth_state(modes, 0.15, seed=3)
    ref = ExactGeometry(modes, n_theta, n_phi).evaluate(u)
    a, f, u00, ge, ga = compiled(geometry_tables(modes, n_theta, n_phi), u, 2)
    assert abs(a - ref.area) < 1e-13 * ref.area and abs(f - ref.energy) < 1e-13 * ref.energy
    assert np.max(np.abs(ga - ref.grad_area)) < 1e-12 * np.max(np.abs(ref.grad_area))
    assert np.max(np.abs(ge - ref.grad_energy)) < 1e-12 * np.max(np.abs(ref.grad_energy))


def test_sphere():
    modes = all_modes(6)
    a, f, u00, ge, ga = compiled(geometry_tables(modes), np.zeros(len(modes)), 2)
    assert abs(a - 4 * math.pi) < 1e-13 and abs(f - 8 * math.pi) < 1e-12 and abs(u00) < 1e-15
    assert np.max(np.abs(ga)) < 1e-12 and np.max(np.abs(ge)) < 1e-11


def test_not_a_radial_graph_is_nan():
    modes = all_modes(3)
    geo = geometry_tables(modes)
    u = np.zeros(len(modes))
    u[np.flatnonzero((modes[:, 0] == 2) & (modes[:, 1] == 0))[0]] = 3.0    # r < 0 around the equator
    with pytest.raises(ValueError):
        ExactGeometry(modes).evaluate(u)
    for want in (0, 1, 2):
        a, f, u00, ge, ga = compiled(geo, u, want)
        assert math.isnan(a) and math.isnan(f) and math.isnan(u00)
        assert np.all(np.isnan(ga)) == (want >= 1) and np.all(np.isnan(ge)) == (want == 2)
    u = smooth_state(modes, 0.1, 1)
    u[0] = np.nan
    assert all(math.isnan(x) for x in compiled(geo, u, 2)[:3])


def test_tables_and_empty_geometry():
    modes = mode_set(4, "m_nonneg", seed=1)
    geo = geometry_tables(modes)
    P, T, trig, idx = geo
    nt, nph = default_grid(4)
    assert P.shape == (3, nt, 5, 9) and T.shape == (3, 9, nph)
    assert trig.shape == (6, nt) and idx.shape == (2, len(modes))
    assert all(x.flags.c_contiguous for x in geo)
    assert [x.dtype for x in geo] == [np.float64] * 3 + [np.int64]
    assert np.array_equal(idx[0], modes[:, 0]) and np.array_equal(idx[1], modes[:, 1] + 4)
    assert abs(trig[0].sum() * nph - 4 * math.pi) < 1e-13            # weights incl. 2 pi/n_phi
    assert len(EMPTY_GEOMETRY) == 4 and EMPTY_GEOMETRY[0].shape[1] == 0
    assert [x.ndim for x in EMPTY_GEOMETRY] == [x.ndim for x in geo]
    assert [x.dtype for x in EMPTY_GEOMETRY] == [x.dtype for x in geo]
    assert all(x.flags.c_contiguous for x in EMPTY_GEOMETRY)
    u = np.zeros(len(modes))
    assert all(math.isnan(x) for x in compiled(EMPTY_GEOMETRY, u, 2)[:3])
    # no modes at all: the sphere
    a, f, u00, _, _ = compiled(geometry_tables(np.zeros((0, 2), dtype=np.int64)), np.zeros(0), 2)
    assert abs(a - 4 * math.pi) < 1e-13 and abs(f - 8 * math.pi) < 1e-12


# ------------------------------------------------------------ grid rule
def test_choose_grid_is_the_smallest_converged_rung():
    modes = all_modes(4)
    u = prolate_state(modes, 0.64)
    tol = 1e-10
    nt, nph = choose_grid(modes, u, tol)
    K = next(k for k in range(4, 41, 2) if default_grid(4, k, 12) == (nt, nph))
    assert grid_change(modes, u, K) < tol
    assert K == 4 or grid_change(modes, u, K - 2) >= tol
    # the chosen grid is within ~tol of a much finer one (the K + 4 difference bounds the error: geometric)
    (v, ga, ge), (v1, ga1, ge1) = evaluate_on(geometry_tables(modes, nt, nph), u), \
        evaluate_on(geometry_tables(modes, *default_grid(4, 48, 12)), u)
    assert abs(v[0] - v1[0]) < tol * v1[0] and abs(v[1] - v1[1]) < tol * v1[1]
    assert np.max(np.abs(ga - ga1)) < tol * np.max(np.abs(ga1))
    assert np.max(np.abs(ge - ge1)) < tol * np.max(np.abs(ge1))
    # a looser tolerance gives a coarser grid, a nearly spherical state the coarsest
    assert choose_grid(modes, u, 1e-6)[0] < nt
    assert choose_grid(modes, 1e-3 * u, tol) == default_grid(4, 4, 12)


def test_choose_grid_raises_when_not_converged_or_not_a_graph():
    modes = all_modes(2)
    u = prolate_state(modes, 2.5)              # max|r - 1| ~ 0.6: needs an exactness degree ~ 300
    with pytest.raises(ValueError, match=r"by exactness degree \d+ .*max\|r - 1\| = 0\.\d"):
        choose_grid(modes, u, 1e-10, max_degree=200)
    with pytest.raises(ValueError, match="not a radial graph"):
        choose_grid(modes, np.array([0.0, 0.0, 3.0, 0.0, 0.0]), 1e-10)
