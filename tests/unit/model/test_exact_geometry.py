"""Tests of harmonicvesicle.model.exact_geometry: exact area, volume, Helfrich energy and fixed-volume gradients.

References: (i) the sphere; (ii) tests/exact_shapes.py (sympy-differentiated surface, 2H and dA from the
fundamental forms, not from the radial-graph formula used by exact_geometry; about 1e-13); (iii) central
finite differences of the exact functions; (iv) the generated cubic and quartic expansions, which must
agree with the exact shapes to their order; (v) grid refinement.
"""

import math

import numpy as np
import pytest

from codegen.basis import Mode
from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from exact_shapes import surface_functions
from harmonicvesicle.model.exact_geometry import ExactGeometry, default_grid
from harmonicvesicle.model.spectral import functional, gradients, problem_from_kernel, real_harmonics


def all_modes(q):
    return np.array([(l, m) for l in range(2, q + 1) for m in range(-l, l + 1)], dtype=np.int64)


def smooth_state(modes, amplitude, seed):
    """Random state with u_lm ~ amplitude * 6/(l(l+1)) (an l^-2 decay, as a bending-dominated spectrum)."""
    l = modes[:, 0]
    return amplitude * np.random.default_rng(seed).normal(size=len(modes)) * 6.0 / (l * (l + 1))


def test_harmonics_match_spectral_real_harmonics():
    modes = all_modes(5)
    g = ExactGeometry(modes)
    TH, PH = np.meshgrid(g.theta, g.phi, indexing="ij")
    ref = real_harmonics(modes, TH.ravel(), PH.ravel())
    for i in range(len(modes)):
        f = g.jet(np.eye(len(modes))[i])[0]
        assert np.max(np.abs(f.ravel() - ref[:, i])) < 1e-13


def test_sphere():
    modes = all_modes(6)
    r = ExactGeometry(modes).evaluate(np.zeros(len(modes)))
    assert abs(r.area - 4 * math.pi) < 1e-13
    assert abs(r.energy - 8 * math.pi) < 1e-12
    assert abs(r.volume - 4 * math.pi / 3) < 1e-14 and abs(r.u00) < 1e-16
    # round-off of sums of terms of size l^4 ~ 1e3 over the grid
    assert np.max(np.abs(r.grad_area)) < 1e-12 and np.max(np.abs(r.grad_energy)) < 1e-11


@pytest.mark.parametrize("seed", [3, 8])
def test_against_independent_sympy_quadrature(seed):
    modes = all_modes(3)
    u = smooth_state(modes, 0.1, seed)
    ev = surface_functions(tuple(Mode(int(l), int(m)) for l, m in modes))
    A, V, F, u00 = ev(u)
    r = ExactGeometry(modes).evaluate(u)
    assert abs(r.volume - 4 * math.pi / 3) < 1e-14
    assert abs(r.u00 - u00) < 1e-13
    assert abs(r.area - A) < 1e-11 * A
    assert abs(r.energy - F) < 1e-11 * F


@pytest.mark.parametrize("q,seed", [(4, 1), (5, 2)])
def test_gradients_against_finite_differences(q, seed):
    """Central differences with step h = 1e-4 of the exact functions at fixed volume: truncation error
    h^2 |f'''|/6 ~ 1e-8 |f| (|f'''| ~ l^6 |u|-independent scale ~ 1e4..1e5 at l = 5 for the energy) plus
    round-off 1e-16 |f|/h ~ 1e-11 |f|; tolerance 1e-6 of the gradient's size (or of 1)."""
    modes = all_modes(q)
    g = ExactGeometry(modes)
    u = smooth_state(modes, 0.1, seed)
    r = g.evaluate(u)
    h = 1e-4
    fd_a, fd_f = np.empty(len(u)), np.empty(len(u))
    for i in range(len(u)):
        e = np.zeros_like(u)
        e[i] = h
        ap, fp = g.values(u + e)
        am, fm = g.values(u - e)
        fd_a[i] = (ap - am) / (2 * h)
        fd_f[i] = (fp - fm) / (2 * h)
    assert np.max(np.abs(fd_a - r.grad_area)) < 1e-6 * max(1.0, np.max(np.abs(r.grad_area)))
    assert np.max(np.abs(fd_f - r.grad_energy)) < 1e-6 * max(1.0, np.max(np.abs(r.grad_energy)))


def test_volume_exact_on_minimal_grid():
    """rho^3 is a product of three band-limited functions (degree 3 L): exact for n_theta >= (3L+1)/2,
    n_phi >= 3L + 1. The minimal grid gives the same u00 as a large one to round-off."""
    q = 6
    modes = all_modes(q)
    u = smooth_state(modes, 0.2, 4)
    small = ExactGeometry(modes, n_theta=(3 * q + 2) // 2, n_phi=3 * q + 1).evaluate(u, gradients=False)
    large = ExactGeometry(modes, n_theta=80, n_phi=160).evaluate(u, gradients=False)
    assert abs(small.u00 - large.u00) < 1e-15


@pytest.mark.parametrize("q,amplitude,seed", [(2, 0.1, 1), (3, 0.1, 5), (4, 0.08, 6), (6, 0.05, 7), (8, 0.05, 9)])
def test_grid_convergence_to_machine_precision(q, amplitude, seed):
    """The default rule is converged: A and F change by < 1e-13 relative, the gradients by < 1e-12 of their
    size (their round-off floor is ~4e-13 at q 8), when the grid is refined by 1.5 and by 2 in both directions."""
    modes = all_modes(q)
    assert (ExactGeometry(modes).n_theta, ExactGeometry(modes).n_phi) == default_grid(q)
    g = ExactGeometry(modes)
    u = smooth_state(modes, amplitude, seed)
    assert np.max(np.abs(g.jet(u)[0])) > 0.05       # a visibly deformed shape
    for factor in (1.5, 2.0):
        values, grads = g.convergence(u, factor)
        assert values < 1e-13 and grads < 1e-12, (factor, values, grads)


# ------------------------------------------------------------ against the expansions
@pytest.fixture(scope="module")
def problems(cache):
    return {order: problem_from_kernel(kernel_for(TruncationKey(3, energy_order=order), notify=None),
                                       viscosity_contrast=1.0, thermal=0.0, excess_area=0.5)
            for order in (3, 4)}


def _expanded(P, u):
    ge, ga = np.zeros_like(u), np.zeros_like(u)
    gradients(u, *P.tables, ge, ga)
    return (functional(u, *P.tables, 1, P.area_constant), functional(u, *P.tables, 0, P.energy_constant), ga, ge)


@pytest.mark.parametrize("order", [3, 4])
def test_expansion_errors_fall_at_the_expansion_order(problems, order):
    """u = eps u_dir: exact - expanded of A and F is O(eps^(order+1)) (halving eps divides it by 16 for the
    cubic, 32 for the quartic kernel), and of the gradients O(eps^order) (ratio 8, 16; max norm over the
    modes). Tolerance on the ratios 10 eps_max = 0.4 (the next term changes them by a relative O(eps) with
    coefficient ratios of order 1..10, as in test_codegen_quartic). The exact side is converged to 1e-13
    relative, far below the smallest residual (1e-9)."""
    P = problems[order]
    modes = P.modes
    g = ExactGeometry(modes)
    rng = np.random.default_rng(12)
    u_dir = rng.normal(size=len(modes))
    u_dir /= np.linalg.norm(u_dir)
    eps_list = [0.04, 0.02, 0.01]
    err = {"area": [], "energy": [], "grad_area": [], "grad_energy": []}
    for eps in eps_list:
        u = eps * u_dir
        r = g.evaluate(u)
        A, F, ga, ge = _expanded(P, u)
        err["area"].append(r.area - A)
        err["energy"].append(r.energy - F)
        err["grad_area"].append(np.max(np.abs(r.grad_area - ga)))
        err["grad_energy"].append(np.max(np.abs(r.grad_energy - ge)))
    tol = 10 * eps_list[0]
    for name, target in (("area", 2 ** (order + 1)), ("energy", 2 ** (order + 1)),
                         ("grad_area", 2 ** order), ("grad_energy", 2 ** order)):
        e = err[name]
        ratios = [e[i] / e[i + 1] for i in range(2)]
        assert all(abs(rt / target - 1) < tol for rt in ratios), (name, ratios, e)
        assert abs(e[-1]) > 1e-12, (name, e)   # resolved above round-off
