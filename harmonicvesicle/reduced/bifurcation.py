"""Bifurcation lines of the reduced models, computed directly.

Stage: analysis of the reference models.

Two tools:

* :func:`fixed_point_bifurcations` -- for constant a1, a2 and a given S, the
  fixed points form curves parametrised by Theta: dTheta/dt = 0 gives
  sin 2psi = cos 3Theta / (S B(Theta)), the two branches cos 2psi = +-sqrt(1 - sin^2 2psi),
  and dpsi/dt = 0 then gives Lambda = cos 2psi (1 + a2 sin Theta)/cos Theta.
  Along these curves the Hopf condition (trace = 0, det > 0) and the
  saddle-node condition (det = 0) are one equation in Theta each; their roots
  give the exact Lambda of every Hopf and saddle-node point at this S.
* :func:`boundary_by_bisection` -- for any one-parameter family (any sweep
  axis), the parameter where a predicate computed from the solved fixed points
  changes (e.g. "a stable fixed point with psi > 0 exists": the TT boundary)
  is located by bisection to a relative tolerance of 1e-12, so that the TT
  boundary of a diagram is exact and not a grid artefact.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit

from harmonicvesicle.reduced.models import dbpvm_B, dbpvm_jacobian_polar

HOPF, SADDLE_NODE = 1, 2


@njit(cache=True)
def _branch_state(Theta, sign, S, a1, a2):
    """(psi, Lambda) of the fixed point on branch `sign` at this Theta, or NaNs."""
    sT = math.sin(Theta)
    B = dbpvm_B(Theta, a1, a2)
    if B == 0.0:
        return math.nan, math.nan
    s2p = math.cos(3.0 * Theta) / (S * B)
    if abs(s2p) > 1.0:
        return math.nan, math.nan
    c2p = sign * math.sqrt(1.0 - s2p * s2p)
    Lam = c2p * (1.0 + a2 * sT) / math.cos(Theta)
    return 0.5 * math.atan2(s2p, c2p), Lam


@njit(cache=True)
def _trace_det(Theta, sign, S, a1, a2):
    ps, Lam = _branch_state(Theta, sign, S, a1, a2)
    if not math.isfinite(Lam):
        return math.nan, math.nan, math.nan
    J_TT, J_Tp, J_pT, J_pp = dbpvm_jacobian_polar(Theta, ps, S, Lam, a1, a2)
    return J_TT + J_pp, J_TT * J_pp - J_Tp * J_pT, Lam


@njit(cache=True)
def fixed_point_bifurcations(S, a1, a2, n_grid):
    """Hopf and saddle-node points at this S: rows (Lambda, kind, Theta) with kind 1 = Hopf, 2 = SN."""
    out = np.empty((256, 3))
    k = 0
    lo = -0.5 * math.pi * (1.0 - 1e-9)
    hi = -lo
    dT = (hi - lo) / (n_grid - 1)
    for sgn in range(2):
        sign = 1.0 if sgn == 0 else -1.0
        for which in range(2):          # 0: trace (Hopf), 1: det (saddle-node)
            T_prev = lo
            tr, de, L = _trace_det(lo, sign, S, a1, a2)
            v_prev = tr if which == 0 else de
            for i in range(1, n_grid):
                T = lo + i * dT
                tr, de, L = _trace_det(T, sign, S, a1, a2)
                v = tr if which == 0 else de
                if math.isfinite(v) and math.isfinite(v_prev) and v_prev * v < 0.0:
                    a = T_prev
                    b = T
                    va = v_prev
                    for _ in range(60):
                        mid = 0.5 * (a + b)
                        trm, dem, Lm = _trace_det(mid, sign, S, a1, a2)
                        vm = trm if which == 0 else dem
                        if not math.isfinite(vm):
                            break
                        if va * vm <= 0.0:
                            b = mid
                        else:
                            a = mid
                            va = vm
                    Tr = 0.5 * (a + b)
                    trr, der, Lr = _trace_det(Tr, sign, S, a1, a2)
                    ok = math.isfinite(Lr) and Lr >= 0.0
                    if which == 0 and not der > 0.0:
                        ok = False            # trace = 0 at a saddle is no Hopf point
                    if ok and k < out.shape[0]:
                        out[k, 0] = Lr
                        out[k, 1] = HOPF if which == 0 else SADDLE_NODE
                        out[k, 2] = Tr
                        k += 1
                T_prev = T
                v_prev = v
    return out[:k].copy()


def bifurcation_lines(S_values: np.ndarray, a1: float, a2: float, n_grid: int = 4001):
    """Hopf and saddle-node lines in the (S, Lambda) plane for constant a1, a2.

    Returns a dict kind -> (S, Lambda) arrays of points, kind in {"hopf", "saddle_node"}.
    """
    pts = {"hopf": ([], []), "saddle_node": ([], [])}
    for S in np.asarray(S_values, dtype=float):
        for Lam, kind, _ in fixed_point_bifurcations(float(S), float(a1), float(a2), n_grid):
            key = "hopf" if int(kind) == HOPF else "saddle_node"
            pts[key][0].append(S)
            pts[key][1].append(Lam)
    return {k: (np.array(v[0]), np.array(v[1])) for k, v in pts.items()}


def boundary_by_bisection(predicate: Callable[[float], bool], grid: np.ndarray, rtol: float = 1e-12,
                          log: bool = False) -> list[float]:
    """Parameter values where ``predicate`` changes along ``grid``, each located by bisection.

    ``predicate(x)`` is evaluated on the grid values and between neighbours
    whose values differ the change is bisected (in log x if ``log``) until the
    bracket is shorter than rtol times its magnitude.
    """
    grid = np.asarray(grid, dtype=float)
    vals = [bool(predicate(x)) for x in grid]
    found = []
    for i in range(len(grid) - 1):
        if vals[i] == vals[i + 1]:
            continue
        a, b, va = grid[i], grid[i + 1], vals[i]
        for _ in range(200):
            mid = math.sqrt(a * b) if log else 0.5 * (a + b)
            if bool(predicate(mid)) == va:
                a = mid
            else:
                b = mid
            if abs(b - a) <= rtol * max(abs(a), abs(b), 1e-300):
                break
        found.append(0.5 * (a + b))
    return found
