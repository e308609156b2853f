"""The second-order drift with its table passes fused (spectral.mobility_pair) equals the per-table passes.

Oracle: the drift as it was computed before the passes were fused, written out here from the per-table
functions that stay in spectral.py (apply_mobility for M(u) ge and M(u) ga, apply_spin_mobility for the spin's
force part N(u) on each, strain_spin for the strain part of the spin, then the same tension). The fused drift
takes the same sums in another order (the force rows first into the dense M1(u), then the products), so the
two agree to round-off: each component is a sum of at most N = (force rows per component) + n terms, each at
most max |K_ik g_k| <= 30 |drift| for the states below, so the difference is below N eps 30 |drift| <= 2e-12
|drift| at N <= 300 (q_max 4: 740 force rows over 21 components, at most 110 per component). Independently the
fused drift equals the symbolic drift (tests/unit/codegen/test_codegen_hydro2.py).
"""

import numpy as np
import pytest

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import (EMPTY_HYDRO, apply_mobility, apply_spin_mobility, drift, model_drift,
                                            model_gradients, problem_from_kernel, strain_spin)


def _per_table_drift(P, u, s, w, hy):
    """The drift by the per-table passes (the implementation before the fusion)."""
    n = u.shape[0]
    out, ge, ga, mf, ma = (np.empty(n) for _ in range(5))
    model_gradients(u, *P.tables, P.geometry, ge, ga)
    ri, rc, si, sv = P.flow_tables
    out[:] = 0.0
    for t in range(ri.shape[0]):
        out[ri[t, 0]] += w * rc[t] * u[ri[t, 1]]
    for t in range(si.shape[0]):
        out[si[t]] += s * P.strain_coefficient * sv[t]
    for t in range(hy[2].shape[0]):
        out[hy[2][t, 0]] += s * hy[3][t] * u[hy[2][t, 1]]
    strain_spin(u, s, hy, out)
    apply_mobility(u, ge, P.gamma, hy, mf)
    apply_mobility(u, ga, P.gamma, hy, ma)
    apply_spin_mobility(u, ge, hy, mf)
    apply_spin_mobility(u, ga, hy, ma)
    sig = ga @ (out - mf) / (ga @ ma)
    return out - mf - sig * ma, sig


@pytest.mark.parametrize("q_max", [3, 4])
@pytest.mark.parametrize("spin", [True, False])
def test_the_fused_second_order_drift_equals_the_per_table_passes_to_round_off(q_max, spin):
    """At q_max 3 and 4 (odd modes), random near-sphere states, flows and viscosity contrasts, with the spin
    tables and with them zeroed: |fused - per-table| <= 2e-12 max |drift| (the round-off bound above), the
    tension to 2e-12 relative."""
    k = kernel_for(TruncationKey(q_max, hydrodynamics="second"), notify=None)
    rng = np.random.default_rng(q_max)
    for _ in range(4):
        lam = float(rng.uniform(0.2, 20.0))
        P = problem_from_kernel(k, viscosity_contrast=lam, thermal=0.0, excess_area=0.5)
        hy = P.hydro if spin else tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
        u = 0.3 * rng.normal(size=P.n_modes) / k.modes[:, 0] ** 1.5
        s, w = rng.uniform(-3, 3, 2)
        out = np.empty(P.n_modes)
        sig = model_drift(u, s, w, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, hy, out)
        ref, sig_ref = _per_table_drift(P, u, s, w, hy)
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(out - ref)) <= 2e-12 * scale, (lam, np.max(np.abs(out - ref)) / scale)
        assert abs(sig - sig_ref) <= 2e-12 * abs(sig_ref)


def test_the_leading_order_drift_is_untouched_by_the_fusion():
    """With EMPTY_HYDRO model_drift is spectral.drift bit for bit (the fused passes are not entered)."""
    k = kernel_for(TruncationKey(4), notify=None)
    P = problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.0, excess_area=0.5)
    u = 0.3 * np.random.default_rng(0).normal(size=P.n_modes) / k.modes[:, 0] ** 1.5
    a, b = np.empty(P.n_modes), np.empty(P.n_modes)
    sa = model_drift(u, 1.3, 0.7, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, EMPTY_HYDRO, a)
    sb = drift(u, 1.3, 0.7, P.strain_coefficient, P.gamma, *P.tables, *P.flow_tables, b)
    assert sa == sb and np.array_equal(a, b)
