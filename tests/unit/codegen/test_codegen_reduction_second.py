"""The q_max = 2 model with second-order hydrodynamics in DBPVM's variables, at O(sqrt(Delta)).

codegen.reduction maps the generated model (flow-plane symmetric subspace, cubic energy and area, on its
area constraint) to (Theta, psi) and expands tau dpsi/dt, tau dTheta/dt in eps = sqrt(Delta) exactly
(truncated power series with sympy coefficients; tau = S Lambda/(2 omega)). The derivation gives, at O(eps)
(codegen/NOTES.md, "DBPVM term by term"):

    tau dpsi/dt   |_eps = S cos 2psi [ (Lambda2/2) tan Theta - k sin 3Theta / cos Theta ],      k = sqrt(10)/(168 sqrt(pi))
    tau dTheta/dt |_eps = S sin 2psi [ 4 k cos 2Theta + 2 k cos 4Theta + H(Theta; lambda) ] + 4 k sin 6Theta + B2(Theta; lambda)

with H = k [(465 lambda + 240) cos 2Theta + (225 lambda + 720) cos 4Theta]/(23 lambda + 32) and
B2 = k (225 lambda + 720)/(23 lambda + 32) sin 6Theta (:data:`SECOND_ORDER_THETA`). Against DBPVM term by term:

* psi: the Lambda2 term is DBPVM's exactly, and it comes from the second-order hydrodynamics alone; the
  -k sin 3Theta/cos Theta term is in the leading-order model already (the flow part of the tension acting
  through the cubic area), and DBPVM does not have it;
* Theta, flow part: the total is Lambda1 (cos 4Theta + cos 2Theta) + Lambda2 cos 2Theta + k (cos 2Theta - cos 4Theta),
  i.e. DBPVM's plus a lambda-independent leading-order term;
* Theta, bending part: cos 3Theta + k (317 lambda + 848)/(23 lambda + 32) sin 6Theta (4 k from the cubic area,
  the rest from the shape-dependent mobility); DBPVM keeps cos 3Theta alone.

No redefinition Theta -> Theta + eps g(Theta) removes the differences (NOTES.md). The quartic energy
changes nothing at this order on the l = 2 shell (the same result at energy order 4).
"""

import pytest
import sympy as sp

from codegen.hydro import viscosity_contrast as lam
from codegen.reduction import Lam, S, Theta, dbpvm_corrections, harmonics, psi, reduced_equations

k = sp.sqrt(10) / (168 * sp.sqrt(sp.pi))
L2 = 10 * sp.sqrt(10) / (7 * sp.sqrt(sp.pi)) * (lam - 2) / (23 * lam + 32)

LEADING = {
    "psi": S * sp.cos(2 * psi) * (-k * sp.sin(3 * Theta) / sp.cos(Theta)),
    "Theta": S * sp.sin(2 * psi) * (4 * k * sp.cos(2 * Theta) + 2 * k * sp.cos(4 * Theta)) + 4 * k * sp.sin(6 * Theta),
}


# what the second-order hydrodynamics adds to the Theta equation at O(eps) (derived; see the module docstring)
SECOND_ORDER_THETA = (S * sp.sin(2 * psi) * k * ((465 * lam + 240) * sp.cos(2 * Theta) + (225 * lam + 720) * sp.cos(4 * Theta))
                      / (23 * lam + 32) + k * (225 * lam + 720) / (23 * lam + 32) * sp.sin(6 * Theta))


def _second_order_expected():
    return {"psi": LEADING["psi"] + S * sp.cos(2 * psi) * L2 / 2 * sp.tan(Theta),
            "Theta": LEADING["Theta"] + SECOND_ORDER_THETA}


def _check_at_points(expr, expected, contrast):
    """expr == expected at a few (Theta, psi, S, Lambda) points (exact series, numbers to 1e-12)."""
    pts = [(0.3, 0.2, 1.7, 0.9), (1.1, -0.7, 0.4, 1.6), (-0.5, 1.3, 2.2, 1.1)]
    for th, ps, s_, L_ in pts:
        sub = {Theta: th, psi: ps, S: s_, Lam: L_}
        a = complex(sp.N(expr.subs(sub), 20))
        b = complex(sp.N(expected.subs(lam, contrast).subs(sub), 20))
        assert abs(a - b) <= 1e-12 * max(1.0, abs(b)), (th, ps, a, b)


@pytest.mark.parametrize("contrast", [sp.Integer(3)])
def test_leading_order_reduction_at_first_order_in_sqrt_delta(contrast):
    """Leading-order hydrodynamics: LTV at O(1) (tested in test_codegen_reduction) and the k terms at O(eps)."""
    out, _ = reduced_equations("leading", 3, contrast, simplify=False)
    for name in ("psi", "Theta"):
        _check_at_points(out[name][1], LEADING[name], contrast)


@pytest.mark.parametrize("contrast", [sp.Integer(3)])
def test_second_order_reduction_gives_dbpvm_lambda2(contrast):
    """Second order: the psi equation gains DBPVM's (S/2) Lambda2 tan Theta cos 2psi exactly; the Theta equation
    its derived terms (the O(1) part is LTV, unchanged)."""
    out, _ = reduced_equations("second", 3, contrast, simplify=False)
    exp = _second_order_expected()
    for name in ("psi", "Theta"):
        _check_at_points(out[name][1], exp[name], contrast)
    ltv = {"psi": S / 2 * (sp.cos(2 * psi) / sp.cos(Theta) - Lam), "Theta": -S * sp.sin(Theta) * sp.sin(2 * psi)
           + sp.cos(3 * Theta)}
    for name in ("psi", "Theta"):
        _check_at_points(out[name][0], ltv[name], contrast)


@pytest.mark.slow
def test_second_order_reduction_symbolic_in_lambda():
    """The same with lambda symbolic, read off as closed forms (harmonics of psi, Fourier in Theta); compared with
    DBPVM term by term (about 10 minutes)."""
    out, _ = reduced_equations("second", 3, None, simplify=False)
    exp = _second_order_expected()
    for name in ("psi", "Theta"):
        got = harmonics(out[name][1])
        want = harmonics(exp[name])
        for key in got:
            assert sp.simplify(got[key] - want[key]) == 0, (name, key, got[key], want[key])
    d = harmonics(dbpvm_corrections()["psi"])
    assert sp.simplify(d["S cos2psi"] - L2 / 2 * sp.tan(Theta)) == 0
