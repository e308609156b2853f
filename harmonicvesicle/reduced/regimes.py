"""Regime classification of the reduced models, two ways (docs/physics.md sections 2 and 4).

Stage: analysis of the reference models.

(a) Dynamical: the fixed points are solved for (:mod:`.fixedpoints`), with
    their linear stability; a trajectory from the initial state is then
    integrated until it enters the neighbourhood of a solved stable fixed point
    (TT if psi > 0 there, TT_negative_psi otherwise) or its Poincare returns
    repeat (a limit cycle: TU if the longitude 2 psi winds over one period, TR
    if it does not). Neither within the time limit: undetermined.
(b) Empirical: the experiments' rule on the inclination angle, applied to
    psi(t) sampled on the attractor: rms > pi/5 -> TU; else mean > rms -> TT;
    else TR. "rms" is the root-mean-square deviation from the mean (the
    standard deviation): with the root-mean-square of psi itself no steady
    state could ever be TT. The rule has no class of its own for fixed points
    with psi < 0; it calls them TR.

A stable fixed point near Theta = -pi/2 is the prolate shape aligned with the
vorticity axis (it exists for small S); it has psi > 0 and so belongs to TT
by the rule above; ``Theta_mean`` tells it apart from in-plane tank treading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from harmonicvesicle.reduced import integrate as _int
from harmonicvesicle.reduced.fixedpoints import FP_PSI, FP_THETA, FP_TRACE, fixed_points, stable_mask

from harmonicvesicle.observe import (REGIME_FLAG_MEANINGS, REGIME_FLAG_VALUES, REGIME_NAMES, TR, TT, TT_NEGATIVE_PSI, TU,  # noqa: F401
                       UNDETERMINED)

# columns of the classification table
(C_REGIME, C_REGIME_EMP, C_PSI_MEAN, C_PSI_RMS, C_THETA_MEAN, C_PERIOD, C_WINDING, C_STATUS, C_T_END,
 C_STEPS, C_N_STABLE_POS, C_N_STABLE_NEG, C_CYCLE_PERIOD) = range(13)
N_COLUMNS = 13


@dataclass(frozen=True)
class ClassifyOptions:
    """Numerical settings of the attractor search (times in units of tau)."""

    rtol: float = 1e-8
    atol: float = 1e-10
    t_max_factor: float = 500.0      # time limit = t_max_factor / min(S, 1)
    max_steps: int = 3_000_000
    fp_tol: float = 1e-5             # distance on the unit sphere that counts as arrival at a fixed point
    cycle_tol: float = 1e-6          # Poincare-return mismatch (with extrapolation) that counts as a cycle
    min_cycle_length: float = 1e-3   # path length per period below which a "cycle" is a spiral into a focus
    n_meas_periods: float = 2.0      # measurement window on a cycle, in periods
    n_samples: int = 512             # samples of psi in the window
    Theta0: float = 0.1              # initial state (Theta, psi)
    psi0: float = math.pi / 4

    def as_array(self) -> np.ndarray:
        return np.array([self.rtol, self.atol, self.t_max_factor, self.max_steps, self.fp_tol, self.cycle_tol,
                         self.min_cycle_length, self.n_meas_periods, self.n_samples, self.Theta0, self.psi0],
                        dtype=np.float64)


@njit(cache=True)
def empirical_regime(mean, rms):
    """The experiments' rule (docs/physics.md section 4) on the mean and rms (std) of the angle."""
    if not (math.isfinite(mean) and math.isfinite(rms)):
        return UNDETERMINED
    if rms > math.pi / 5.0:
        return TU
    if mean > rms:
        return TT
    return TR


@njit(cache=True)
def classify_core(p, opts, row):
    """Classify one parameter point p = [S, Lambda, a1, a2]; fills one table row."""
    S = p[0]
    rtol, atol, t_max_factor, max_steps = opts[0], opts[1], opts[2], int(opts[3])
    fp_tol, cycle_tol, min_len, n_meas = opts[4], opts[5], opts[6], opts[7]
    n_samples = int(opts[8])
    Theta0, psi0 = opts[9], opts[10]
    table = fixed_points(p[0], p[1], p[2], p[3])
    mask = stable_mask(table)
    n_st = 0
    n_pos = 0
    for j in range(table.shape[0]):
        if mask[j]:
            n_st += 1
            if table[j, FP_PSI] > 0.0:
                n_pos += 1
    fps = np.empty((n_st, 4))
    fp_rows = np.empty(n_st, dtype=np.int64)
    k = 0
    for j in range(table.shape[0]):
        if mask[j]:
            Th = table[j, FP_THETA]
            ps = table[j, FP_PSI]
            fps[k, 0] = math.cos(Th) * math.cos(2.0 * ps)
            fps[k, 1] = math.cos(Th) * math.sin(2.0 * ps)
            fps[k, 2] = math.sin(Th)
            fps[k, 3] = table[j, FP_TRACE]
            fp_rows[k] = j
            k += 1
    n0 = np.array([math.cos(Theta0) * math.cos(2.0 * psi0), math.cos(Theta0) * math.sin(2.0 * psi0),
                   math.sin(Theta0)])
    t_max = t_max_factor / min(S, 1.0)
    samples = np.full((n_samples, 3), np.nan)     # NaN where a failed run leaves them unwritten
    res = np.empty(_int.N_RESULTS)
    _int.trajectory_core(p, n0, fps, t_max, rtol, atol, fp_tol, cycle_tol, min_len, max_steps, n_meas,
                         n_samples, samples, res)
    status = int(res[_int.R_STATUS])
    regime = UNDETERMINED
    psi_mean = res[_int.R_PSI_MEAN]
    psi_rms = res[_int.R_PSI_RMS]
    Theta_mean = math.nan       # a failed trajectory leaves its samples unwritten (they are not read then)
    if status != _int.ST_FAILED:
        Theta_mean = 0.0
        for s in range(n_samples):
            r = math.sqrt(samples[s, 0] ** 2 + samples[s, 1] ** 2 + samples[s, 2] ** 2)
            Theta_mean += math.asin(max(-1.0, min(1.0, samples[s, 2] / r)))
        Theta_mean /= n_samples
    if status == _int.ST_FIXED_POINT:
        j = fp_rows[int(res[_int.R_FP_INDEX])]
        psi_mean = table[j, FP_PSI]     # the solved value, not the one waited for
        psi_rms = 0.0
        Theta_mean = table[j, FP_THETA]
        regime = TT if psi_mean > 0.0 else TT_NEGATIVE_PSI
    elif status == _int.ST_CYCLE:
        regime = TU if abs(res[_int.R_WINDING]) >= 0.5 else TR
    row[C_REGIME] = regime
    row[C_REGIME_EMP] = empirical_regime(psi_mean, psi_rms) if status != _int.ST_FAILED else UNDETERMINED
    row[C_PSI_MEAN] = psi_mean
    row[C_PSI_RMS] = psi_rms
    row[C_THETA_MEAN] = Theta_mean
    # the oscillation period as the experiments define it: the cycle's period in TR, the time of one
    # full revolution (psi through 2 pi, i.e. two turns of the longitude 2 psi) in TU
    T = res[_int.R_PERIOD] if status == _int.ST_CYCLE else math.nan
    row[C_CYCLE_PERIOD] = T
    row[C_PERIOD] = 2.0 * T / abs(res[_int.R_WINDING]) if regime == TU else T
    row[C_WINDING] = res[_int.R_WINDING] if status == _int.ST_CYCLE else 0.0
    row[C_STATUS] = status
    row[C_T_END] = res[_int.R_T_END]
    row[C_STEPS] = res[_int.R_STEPS]
    row[C_N_STABLE_POS] = n_pos
    row[C_N_STABLE_NEG] = n_st - n_pos


@njit(parallel=True, cache=True)
def _classify_batch(P, opts, out):
    for k in prange(P.shape[0]):
        classify_core(P[k], opts, out[k])


def classify_batch(P: np.ndarray, options: ClassifyOptions = ClassifyOptions()) -> np.ndarray:
    """Classify many parameter points (rows of P = [S, Lambda, a1, a2]) in parallel; a (m, 12) table."""
    P = np.ascontiguousarray(np.atleast_2d(P), dtype=np.float64)
    out = np.empty((P.shape[0], N_COLUMNS))
    _classify_batch(P, options.as_array(), out)
    return out


@dataclass(frozen=True)
class Classification:
    regime: int
    regime_empirical: int
    psi_mean: float
    psi_rms: float
    Theta_mean: float
    period_tau: float        # TR: period of the cycle; TU: one full revolution (psi through 2 pi)
    winding: float
    cycle_period_tau: float  # time after which the state repeats
    status: int
    message: str
    t_end_tau: float
    n_steps: int
    n_stable_positive: int
    n_stable_negative: int

    @property
    def regime_name(self) -> str:
        return REGIME_NAMES[self.regime]

    @property
    def regime_empirical_name(self) -> str:
        return REGIME_NAMES[self.regime_empirical]


def classify(p: np.ndarray, options: ClassifyOptions = ClassifyOptions()) -> Classification:
    """Classify one parameter point p = [S, Lambda, a1, a2] (see :func:`models.model_parameters`)."""
    row = classify_batch(np.asarray(p, dtype=float)[None, :], options)[0]
    status = int(row[C_STATUS])
    return Classification(int(row[C_REGIME]), int(row[C_REGIME_EMP]), row[C_PSI_MEAN], row[C_PSI_RMS],
                          row[C_THETA_MEAN], row[C_PERIOD], row[C_WINDING], row[C_CYCLE_PERIOD], status,
                          _int.STATUS_MESSAGES[status], row[C_T_END], int(row[C_STEPS]),
                          int(row[C_N_STABLE_POS]), int(row[C_N_STABLE_NEG]))
