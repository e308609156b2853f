"""The one runtime drift (harmonicvesicle.model.spectral.drift, used by the integrators and by
harmonicvesicle.kernels.loader.Kernel) with an emitted kernel's tables equals the sympy drift of the exact model
(codegen.model.symbolic_drift), q_max = 2, 3, 4 with odd modes, energy orders 3 and 4.

Units: spectral's (time t_kappa = eta r0^3/kappa), i.e. symbolic_drift with kappa = eta = r0 = 1.
The sympy side uses the exact coefficients to 30 digits (``digits=30``: surds as 30-digit Floats, the
viscosity contrast substituted); the runtime side the correctly rounded doubles of the kernel.

Tolerance, from the size of the terms: the drift is v_i - Gamma_i (gF_i + sigma gA_i) with
sigma = [sum_j gA_j (v_j - Gamma_j gF_j)] / sum_j Gamma_j gA_j^2, so with
sigma_scale = sum_j |gA_j| (|v_j| + Gamma_j |gF_j|) / sum_j Gamma_j gA_j^2 (the size of sigma's terms)
the terms of component i are bounded by
scale_i = |v_i| + Gamma_i (|gF_i| + (|sigma| + sigma_scale) |gA_i|). Double round-off (tables, sums of
at most a few thousand couplings, the division) is below 1e-14 scale_i; the check is
|runtime - sympy| <= 1e-12 scale_i per component and |sigma - sigma_sympy| <= 1e-12 sigma_scale.
"""

import numpy as np
import pytest
import sympy as sp

from codegen.emit import emit
from codegen.keys import TruncationKey
from codegen.model import build_model, symbolic_drift
from harmonicvesicle.kernels.loader import load_kernel
from harmonicvesicle.model import spectral

from kernel_checks import ETA, KAPPA, R0  # noqa: E402

CASES = [(2, 3), (3, 3), (4, 3), (2, 4), (3, 4), (4, 4)]


@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("kernels_runtime"))


def _term_scale(kernel, u, s, w, c, gamma):
    n = u.shape[0]
    ge, ga, v = np.empty(n), np.empty(n), np.empty(n)
    spectral.gradients(u, *kernel.spectral_tables, ge, ga)
    spectral.flow_rates(u, s, w, c, *kernel.flow_tables, v)
    den = float(np.sum(gamma * ga * ga))
    sigma_scale = float(np.sum(np.abs(ga) * (np.abs(v) + gamma * np.abs(ge)))) / den
    sigma = float(np.sum(ga * (v - gamma * ge))) / den
    return np.abs(v) + gamma * (np.abs(ge) + (abs(sigma) + sigma_scale) * np.abs(ga)), sigma_scale


@pytest.mark.parametrize("q_max, order", CASES)
def test_runtime_drift_equals_symbolic_drift(outdir, q_max, order):
    """spectral.drift with the kernel's tables, mobility and strain coefficient equals symbolic_drift of the
    same key at random small states, flows and viscosity contrasts (5 points per key), to 1e-12 of the terms."""
    key = TruncationKey(q_max, energy_order=order)
    model = build_model(key)
    kernel = load_kernel(emit(key, outdir), key)
    n = len(model.modes)
    assert n == len(kernel.modes) and (order == 3) == (len(model.quartic) == 0)
    assert [tuple(x) for x in kernel.modes] == [(m.l, m.m) for m in model.modes]
    rng = np.random.default_rng(100 * q_max + order)
    for _ in range(5):
        u = 0.15 * rng.normal(size=n) / kernel.modes[:, 0] ** 0.5
        s, w = rng.uniform(-4.0, 4.0, 2)
        lam = float(rng.uniform(0.05, 10.0))
        gamma = np.asarray(kernel.module.mobility(lam), dtype=np.float64)
        c = float(kernel.module.strain_coefficient(lam))
        got = np.empty(n)
        sig = spectral.drift(u, s, w, c, gamma, *kernel.spectral_tables, *kernel.flow_tables, got)
        exact, sig_exact = symbolic_drift(model, [sp.Float(x, 30) for x in u], sp.Float(s, 30), sp.Float(w, 30),
                                          contrast=sp.Float(lam, 30), digits=30)
        exact = np.array([float(e) for e in exact])
        scale, sigma_scale = _term_scale(kernel, u, s, w, c, gamma)
        assert np.all(np.abs(got - exact) <= 1e-12 * scale), np.max(np.abs(got - exact) / scale)
        assert abs(sig - float(sig_exact)) <= 1e-12 * sigma_scale
        # the loader's SI method is the same function: du/dt [1/s] = (kappa/(eta r0^3)) x the t_kappa drift
        rate = KAPPA / (ETA * R0 ** 3)
        si = kernel.drift(u, s * rate, w * rate, lam, KAPPA, ETA, R0)
        assert np.all(np.abs(si - rate * got) <= 1e-13 * rate * scale)
        assert abs(kernel.tension(u, s * rate, w * rate, lam, KAPPA, ETA, R0) - sig) <= 1e-13 * sigma_scale


def test_symbolic_drift_numeric_mode_equals_exact_mode():
    """symbolic_drift(..., contrast, digits) (used above for speed) is the exact construction evaluated
    numerically: at q_max = 3 it equals the radical form with lambda substituted afterwards, to 1e-25."""
    from codegen.hydro import viscosity_contrast
    model = build_model(TruncationKey(3))
    rng = np.random.default_rng(7)
    a = [sp.Float(x, 30) for x in 0.1 * rng.normal(size=len(model.modes))]
    ex, sx = symbolic_drift(model, a, sp.Float(1.25, 30), sp.Float(-0.5, 30))
    nu, sn = symbolic_drift(model, a, sp.Float(1.25, 30), sp.Float(-0.5, 30), contrast=sp.Rational(3, 2), digits=30)
    lam = sp.Rational(3, 2)
    for e, v in zip(ex, nu):
        assert abs(sp.N(e.subs(viscosity_contrast, lam), 30) - v) < 1e-25
    assert abs(sp.N(sx.subs(viscosity_contrast, lam), 30) - sn) < 1e-25 * abs(sn)
