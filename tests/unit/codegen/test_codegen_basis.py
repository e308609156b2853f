"""Tests of codegen.basis: the real-harmonic convention and the exact coupling integrals.

Every exact number is compared with Gauss-Legendre (in cos theta) x uniform
(in phi) quadrature. The integrands are polynomials on the sphere of degree
d <= 3 q_max, integrated exactly by n_theta > d/2 nodes and n_phi > d points,
so the only error is round-off: tolerance 1e-12 (sums of O(100) products of
O(1) numbers in double precision).
"""

import itertools

import numpy as np
import pytest
import sympy as sp

from codegen.basis import (Mode, cubic_couplings, gaunt, mode_table, overlap, phi_derivative,
                           real_harmonic_numeric, real_harmonic_sympy, strain_projection)

ROUNDOFF = 1e-12


def grid(n_theta, n_phi):
    x, w = np.polynomial.legendre.leggauss(n_theta)
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    TH, PH = np.meshgrid(np.arccos(x), phi, indexing="ij")
    W = np.outer(w, np.full(n_phi, 2 * np.pi / n_phi))
    return TH, PH, W


def test_mode_table_counts_and_filters():
    """Degrees 2..q_max have 2l+1 modes each; --no-odd drops odd l; symmetric-only keeps l+m even."""
    assert len(mode_table(4)) == 5 + 7 + 9
    assert all(m.l % 2 == 0 for m in mode_table(6, odd=False))
    sym = mode_table(4, symmetric_only=True)
    assert all((m.l + m.m) % 2 == 0 for m in sym)
    assert [(m.l, m.m) for m in mode_table(2, symmetric_only=True)] == [(2, -2), (2, 0), (2, 2)]


def test_convention_matches_scipy_condon_shortley():
    """Y_{l,m} = sqrt2 Re Y_l^m (m>0), sqrt2 Im Y_l^|m| (m<0): the exact polynomial form equals the scipy form."""
    th, ph = sp.symbols("theta phi")
    rng = np.random.default_rng(1)
    t = rng.uniform(0, np.pi, 7)
    p = rng.uniform(0, 2 * np.pi, 7)
    for md in mode_table(6) + (Mode(0, 0), Mode(1, -1), Mode(1, 1)):
        f = sp.lambdify((th, ph), real_harmonic_sympy(md, th, ph), "numpy")
        np.testing.assert_allclose(f(t, p), real_harmonic_numeric(md, t, p), atol=ROUNDOFF)


def test_relation_to_complex_harmonics():
    """Y_l^m = (Y_{l,m} + i Y_{l,-m})/sqrt2 and Y_l^{-m} = (-1)^m (Y_{l,m} - i Y_{l,-m})/sqrt2, m > 0."""
    from scipy.special import sph_harm_y
    TH, PH, _ = grid(5, 9)
    for l in range(1, 6):
        for m in range(1, l + 1):
            yr, yi = real_harmonic_numeric(Mode(l, m), TH, PH), real_harmonic_numeric(Mode(l, -m), TH, PH)
            np.testing.assert_allclose(sph_harm_y(l, m, TH, PH), (yr + 1j * yi) / np.sqrt(2), atol=ROUNDOFF)
            np.testing.assert_allclose(sph_harm_y(l, -m, TH, PH), (-1) ** m * (yr - 1j * yi) / np.sqrt(2),
                                       atol=ROUNDOFF)


def test_orthonormality_exact_and_quadrature():
    """int Y_a Y_b = delta_ab, both from the exact integrals and from quadrature."""
    modes = mode_table(5) + (Mode(1, 0), Mode(1, 1))
    TH, PH, W = grid(8, 12)
    Y = {md: real_harmonic_numeric(md, TH, PH) for md in modes}
    for a, b in itertools.product(modes, repeat=2):
        exact = overlap(a, b).to_float()
        assert exact == (1.0 if a == b else 0.0)
        assert abs(np.sum(W * Y[a] * Y[b]) - exact) < ROUNDOFF


def test_gaunt_against_quadrature_all_triples_q4():
    """Every triple integral int Y_i Y_j Y_k at q_max = 4 (odd l included, l = 0, 1 too)."""
    modes = (Mode(0, 0), Mode(1, -1), Mode(1, 0), Mode(1, 1)) + mode_table(4)
    TH, PH, W = grid(8, 16)   # degree <= 12: 7 nodes exact; frequencies <= 12 < 16
    Y = {md: real_harmonic_numeric(md, TH, PH) for md in modes}
    n_nonzero = 0
    for a, b, c in itertools.combinations_with_replacement(modes, 3):
        q = np.sum(W * Y[a] * Y[b] * Y[c])
        g = gaunt(a, b, c)
        assert abs(q - g.to_float()) < ROUNDOFF, (a, b, c, q, g)
        n_nonzero += not g.is_zero()
    assert n_nonzero > 100


def test_gaunt_sample_q10_and_table():
    """Random triples at q_max = 10 against quadrature, and cubic_couplings lists exactly the nonzero ones."""
    modes = mode_table(10)
    TH, PH, W = grid(17, 32)
    rng = np.random.default_rng(2)
    table = cubic_couplings(modes, use_disk_cache=False)
    keys = list(table)
    picks = [keys[i] for i in rng.choice(len(keys), 60, replace=False)]
    for (i, j, k) in picks:
        q = np.sum(W * real_harmonic_numeric(modes[i], TH, PH) * real_harmonic_numeric(modes[j], TH, PH)
                   * real_harmonic_numeric(modes[k], TH, PH))
        assert abs(q - table[(i, j, k)].to_float()) < ROUNDOFF
    # a few triples absent from the table must vanish by quadrature
    absent = 0
    while absent < 20:
        i, j, k = sorted(rng.integers(0, len(modes), 3))
        if (i, j, k) in table:
            continue
        q = np.sum(W * real_harmonic_numeric(modes[i], TH, PH) * real_harmonic_numeric(modes[j], TH, PH)
                   * real_harmonic_numeric(modes[k], TH, PH))
        assert abs(q) < ROUNDOFF
        absent += 1


def test_gradient_coupling_identity():
    """int Y_i grad Y_j . grad Y_k = (L_j + L_k - L_i)/2 G_ijk (Green's identity), checked by quadrature."""
    th, ph = sp.symbols("theta phi")
    modes = [Mode(2, 0), Mode(2, -2), Mode(3, 1), Mode(3, -1), Mode(4, 2), Mode(2, 1)]
    TH, PH, W = grid(10, 20)
    val, dth, dph = {}, {}, {}
    for md in modes:
        e = real_harmonic_sympy(md, th, ph)
        val[md] = sp.lambdify((th, ph), e)(TH, PH) * np.ones_like(TH)
        dth[md] = sp.lambdify((th, ph), sp.diff(e, th))(TH, PH) * np.ones_like(TH)
        dph[md] = sp.lambdify((th, ph), sp.diff(e, ph) / sp.sin(th))(TH, PH) * np.ones_like(TH)
    for a, b, c in itertools.product(modes, repeat=3):
        q = np.sum(W * val[a] * (dth[b] * dth[c] + dph[b] * dph[c]))
        La, Lb, Lc = (x.l * (x.l + 1) for x in (a, b, c))
        assert abs(q - (Lb + Lc - La) / 2 * gaunt(a, b, c).to_float()) < ROUNDOFF


def test_phi_derivative_and_strain_projection():
    """d/dphi Y_{l,m} = -m Y_{l,-m}; int Y_{l,m} 2xy = 4 sqrt(pi/15) delta_{l2} delta_{m,-2}."""
    TH, PH, W = grid(8, 16)
    h = 1e-6
    for md in mode_table(4):
        c, other = phi_derivative(md)
        fd = (real_harmonic_numeric(md, TH, PH + h) - real_harmonic_numeric(md, TH, PH - h)) / (2 * h)
        # central difference error ~ h^2 |Y'''| / 6 <= 1e-12 * m^3 * max|Y|, max|Y| < 2
        np.testing.assert_allclose(fd, c * real_harmonic_numeric(other, TH, PH), atol=1e-8)
        xy2 = 2 * np.sin(TH) ** 2 * np.cos(PH) * np.sin(PH)
        q = np.sum(W * real_harmonic_numeric(md, TH, PH) * xy2)
        assert abs(q - strain_projection(md).to_float()) < ROUNDOFF
    assert sp.simplify(strain_projection(Mode(2, -2)).to_sympy() - 4 * sp.sqrt(sp.pi / 15)) == 0
