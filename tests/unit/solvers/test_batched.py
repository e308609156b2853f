"""Ensembles computed together (structure of arrays): the batched exp_euler path against the
single-realisation path. Each realisation sees the same operations in the same order, so both paths
must give the same bits for the same random streams, whatever the block size, through stops of the
validity monitor, realisations stopped before the call, flows and the quartic energy."""

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.solvers import (LEFT_SMALL_DEFORMATION, OK, FlowProtocol, batch_block, max_stable_step,
                                     simulate_ensemble)
from harmonicvesicle.solvers.batched import output_ordered_tables
from harmonicvesicle.model.spectral import gradients, problem_from_kernel, sphere_state


@pytest.fixture(scope="module")
def problem(cache):

    def get(q, energy_order=3, thermal=0.04):
        k = kernel_for(TruncationKey(q, energy_order=energy_order), notify=None)
        return problem_from_kernel(k, viscosity_contrast=1.0, thermal=thermal, excess_area=0.64)
    return get


def _same(a, b):
    for name in ("u", "sigma", "status"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


@pytest.mark.parametrize("q,energy_order,scheme,kernels", [
    (4, 3, "exp_euler", "tables"), (4, 3, "exp_euler", "generated"), (6, 3, "exp_euler", "generated"),
    (4, 4, "exp_euler", "tables"), (4, 3, "exp_heun", "generated"), (4, 4, "exp_heun", "generated")])
def test_batched_equals_single_path_bit_for_bit(problem, q, energy_order, scheme, kernels):
    """11 realisations (blocks of 8 with a remainder of 3, and of 16) in a flow: identical records, with the
    table-driven passes and with the generated ones (solvers.block_kernels)."""
    P = problem(q, energy_order)
    n_real = 11
    rng = np.random.default_rng(5)
    u0 = np.stack([sphere_state(P, rng) for _ in range(n_real)])
    h = 0.5 * max_stable_step(P, 2.0, 2.0)
    flow = FlowProtocol.segments([40 * h, 40 * h], [2.0, 2.0], [2.0, 6.0])
    ref = simulate_ensemble(P, u0, t_end=100 * h, step=h, record_every=5, flow=flow, seed=9, batched=False,
                            scheme=scheme)
    assert ref.ok
    for block in (8, 16):
        _same(ref, simulate_ensemble(P, u0, t_end=100 * h, step=h, record_every=5, flow=flow, seed=9, batched=True,
                                     block_size=block, scheme=scheme, block_kernels=kernels))


def test_batched_stops_and_initially_stopped_realisations(problem):
    """With a tight validity bound some realisations stop mid-way (status, step and value as in the single
    path, later records NaN); a realisation stopped before the call is not advanced on either path."""
    P = problem(4)
    n_real = 9
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    status = np.zeros((n_real, 3))
    status[3] = (LEFT_SMALL_DEFORMATION, 7, 0.9)
    h = max_stable_step(P, 3.0, 3.0)
    flow = FlowProtocol.constant(3.0, 3.0)
    kw = dict(t_end=300 * h, step=h, record_every=3, flow=flow, seed=2, max_deformation=0.45, initial_status=status,
              block_kernels="generated")
    a = simulate_ensemble(P, u0, batched=False, **kw)
    b = simulate_ensemble(P, u0, batched=True, block_size=8, **kw)
    _same(a, b)
    _same(simulate_ensemble(P, u0, batched=False, scheme="exp_heun", **kw),
          simulate_ensemble(P, u0, batched=True, block_size=8, scheme="exp_heun", **kw))
    codes = a.status[:, 0]
    assert codes[3] == LEFT_SMALL_DEFORMATION and a.status[3, 1] == 7 and np.all(np.isnan(a.u[3]))
    assert np.any(codes == LEFT_SMALL_DEFORMATION) and np.any(codes == OK), codes


def test_output_ordered_tables_give_the_gradients(problem):
    """The re-ordered tables hold every term once per slot: the batched gradient of a block equals the
    flat-table gradient of each realisation."""
    from harmonicvesicle.solvers.batched import _gradients_b

    P = problem(4, 4)
    (p3, i3, c3, p4, i4, c4), _ = output_ordered_tables(P)
    assert p3[-1] == 3 * len(P.cubic_index) and p4[-1] == 4 * len(P.quartic_index)
    rng = np.random.default_rng(1)
    U = 0.1 * rng.standard_normal((P.n_modes, 5))
    ge, ga = np.empty_like(U), np.empty_like(U)
    _gradients_b(U, P.quad, p3, i3, c3, p4, i4, c4, ge, ga, 5, np.empty(5), np.empty(5))
    for e in range(5):
        g1, g2 = np.empty(P.n_modes), np.empty(P.n_modes)
        gradients(np.ascontiguousarray(U[:, e]), *P.tables, g1, g2)
        assert np.array_equal(g1, ge[:, e]) and np.array_equal(g2, ga[:, e])


def test_batch_block_splits_the_ensemble_over_threads():
    assert batch_block(32, 2) == 16 and batch_block(128, 2) == 64 and batch_block(1000, 2) == 64
    assert batch_block(9, 2) == 8 and batch_block(8, 1) == 8
