"""The batched path's generated table passes (solvers.block_kernels) against the table-driven ones.

The generated passes unroll the coupling tables into straight-line vector code with the same IEEE
operations in the same order per realisation, so they must give the same bits, for every block width (the
vector part of WIDTH realisations and the scalar rest), with and without the quartic energy. The file
numba caches them by is this package's own text: a file that differs is written again before it is imported.
"""

import numpy as np
import pytest
from numba import njit

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import problem_from_kernel
from harmonicvesicle.solvers import block_kernels
from harmonicvesicle.solvers.batched import _area_along_b, _area_hessian_times_b, _gradients_b, output_ordered_tables
from harmonicvesicle.solvers.block_kernels import WIDTH, data_pointer, generated_passes, use_generated


@njit
def _call3(f, a, b, c, nb):
    f(data_pointer(a), data_pointer(b), data_pointer(c), nb)


@njit
def _call4(f, a, b, c, nb, x):
    f(data_pointer(a), data_pointer(b), data_pointer(c), nb, x)


def _problem(q, energy_order):
    k = kernel_for(TruncationKey(q, energy_order=energy_order), notify=None)
    return problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.04, excess_area=0.64)


@pytest.mark.parametrize("q,energy_order", [(2, 3), (2, 4), (4, 3)])
def test_generated_passes_equal_the_table_passes_bit_for_bit(cache, q, energy_order):
    P = _problem(q, energy_order)
    ordered = output_ordered_tables(P)
    (p3, i3, c3, p4, i4, c4), (hp3, hi3, hc3, hp4, hi4, hc4) = ordered
    if energy_order == 4:
        assert p4[-1] > 0 and hp4[-1] > 0              # the quartic entries are exercised
    kg, kh, ka = generated_passes(P, ordered)
    rng = np.random.default_rng(q + 10 * energy_order)
    n = P.n_modes
    for nb in (4 * WIDTH, 2 * WIDTH + 5, WIDTH - 3, 1):
        u = 0.3 * rng.standard_normal((n, nb))
        v = 0.3 * rng.standard_normal((n, nb))
        ge, ga, ge0, ga0, h, h0 = (np.full((n, nb), np.nan) for _ in range(6))
        c, c0 = np.full((5, nb), np.nan), np.full((5, nb), np.nan)
        _call3(kg, u, ge, ga, nb)
        _gradients_b(u, P.quad, p3, i3, c3, p4, i4, c4, ge0, ga0, nb, np.empty(nb), np.empty(nb))
        _call3(kh, u, v, h, nb)
        _area_hessian_times_b(u, v, P.quad, hp3, hi3, hc3, hp4, hi4, hc4, h0, nb, np.empty(nb))
        _call4(ka, u, v, c, nb, P.area_constant)
        _area_along_b(u, v, P.quad, P.cubic_index, P.cubic_coef, P.quartic_index, P.quartic_coef, P.area_constant,
                      c0, nb)
        for name, a, b in (("energy gradient", ge, ge0), ("area gradient", ga, ga0), ("area Hessian", h, h0),
                           ("area polynomial", c, c0)):
            assert np.all(np.isfinite(a)), (name, nb)
            assert np.array_equal(a, b), (name, nb, np.max(np.abs(a - b)))


def test_a_changed_generated_file_is_written_again(tmp_path, monkeypatch, cache):
    """Only this module's own text is imported from the cache directory."""
    P = _problem(2, 3)
    ordered = output_ordered_tables(P)
    monkeypatch.setattr(block_kernels, "_LOADED", {})        # as in a fresh process
    first = generated_passes(P, ordered, cache_dir=str(tmp_path))
    files = list((tmp_path / "block_kernels").glob("passes_*.py"))
    assert len(files) == 1
    good = files[0].read_bytes()
    files[0].write_bytes(good + b"\nraise SystemExit('not this package text')\n")
    monkeypatch.setattr(block_kernels, "_LOADED", {})
    again = generated_passes(P, ordered, cache_dir=str(tmp_path))
    assert files[0].read_bytes() == good
    rng = np.random.default_rng(0)
    u = rng.standard_normal((P.n_modes, 11))
    out = [np.empty((P.n_modes, 11)) for _ in range(4)]
    _call3(first[0], u, out[0], out[1], 11)
    _call3(again[0], u, out[2], out[3], 11)
    assert np.array_equal(out[0], out[2]) and np.array_equal(out[1], out[3])


def test_the_choice_of_passes(cache, tmp_path):
    """"auto" generates where the estimated first compilation is short or the passes are compiled already."""
    small, large = _problem(4, 3), _problem(8, 3)
    o_small, o_large = output_ordered_tables(small), output_ordered_tables(large)
    assert block_kernels.compile_estimate(o_small) <= block_kernels.AUTO_MAX_COMPILE_S
    assert block_kernels.compile_estimate(o_large) > block_kernels.AUTO_MAX_COMPILE_S
    d = str(tmp_path)
    assert use_generated("auto", small, o_small, d) and not use_generated("auto", large, o_large, d)
    assert use_generated("generated", large, o_large, d) and not use_generated("tables", small, o_small, d)
    marker = block_kernels._marker(large, o_large, d)        # as after a compilation with "generated"
    marker.parent.mkdir(parents=True)
    marker.touch()
    assert use_generated("auto", large, o_large, d)
    with pytest.raises(ValueError, match="block_kernels must be 'auto', 'generated' or 'tables', not 'fast'"):
        use_generated("fast", small, o_small, d)


def test_an_unwritable_cache_falls_back_to_the_table_passes(tmp_path, monkeypatch, cache):
    """"auto" runs with the table-driven passes (the same bits) where the generated file cannot be written;
    "generated" says which file in one line."""
    from harmonicvesicle.model.spectral import sphere_state
    from harmonicvesicle.solvers import FlowProtocol, max_stable_step, simulate_ensemble

    P = _problem(2, 3)
    blocked = tmp_path / "not_a_folder"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("HARMONICVESICLE_CACHE", str(blocked))
    monkeypatch.setattr(block_kernels, "_LOADED", {})
    u0 = np.repeat(sphere_state(P)[None], 8, axis=0)
    h = max_stable_step(P, 1.0, 1.0)
    kw = dict(t_end=20 * h, step=h, record_every=5, flow=FlowProtocol.constant(1.0, 1.0), seed=3, batched=True)
    auto = simulate_ensemble(P, u0, block_kernels="auto", **kw)
    ref = simulate_ensemble(P, u0, block_kernels="tables", **kw)
    assert np.array_equal(auto.u, ref.u, equal_nan=True)
    with pytest.raises(OSError, match="cannot write the generated batched passes"):
        simulate_ensemble(P, u0, block_kernels="generated", **kw)
