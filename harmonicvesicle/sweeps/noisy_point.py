"""One noisy point of a spectral sweep: the ensemble run as ``harmonicvesicle run`` runs it, the analysis reduced.

Stage: sweeps (the per-point computation of a noisy spectral sweep, called by
:func:`harmonicvesicle.sweeps.spectral.compute_point`). May import: numpy, the sweep's constants
(:mod:`harmonicvesicle.sweeps.spectral_spec`) and the packages below the sweeps (solvers, observe, runtime,
model) through their packages."""

from __future__ import annotations

import math

import numpy as np

from harmonicvesicle.observe import UNDETERMINED
from harmonicvesicle.sweeps.spectral_spec import Q_REPORT

def _noisy_point(plan) -> dict:
    """The ensemble of one point, run as harmonicvesicle run runs a one-segment scene; the analysis reduced."""
    from harmonicvesicle.solvers import OK, STEPPERS, realization_streams
    from harmonicvesicle.observe import section_observables
    from harmonicvesicle.runtime import REGIME_CLASSES, analyse, apply_energy_monitor, expansion_errors
    from harmonicvesicle.model import sphere_state

    sc = plan.scene
    P = plan.problem
    n_real = plan.n_realizations
    stepper = STEPPERS[plan.stepper]
    U = np.repeat(sphere_state(P)[None], n_real, axis=0)
    streams = realization_streams(sc.run.seed, n_real)
    status = np.zeros((n_real, 3))
    dt = plan.sample_dt
    nq = sc.output.q_obs + 1
    theta = np.full((n_real, plan.n_samples), np.nan)
    A = np.full((n_real, plan.n_samples, nq), np.nan)
    tension = np.full((n_real, plan.n_samples), np.nan)
    extras = {"energy_expansion_error": np.full((n_real, plan.n_samples), np.nan),
              "area_expansion_error": np.full((n_real, plan.n_samples), np.nan)}
    t_s = np.full(plan.n_samples, np.nan)
    done = 0
    warned = set()
    steps = 0
    while done < plan.n_samples:
        k = min(sc.run.chunk_samples, plan.n_samples - done)
        t0 = done * dt
        r = stepper.advance(P, U, t0=t0, record_dt=dt, n_records=k, flow=plan.flow, streams=streams, status=status,
                            max_deformation=sc.run.max_deformation, step=plan.steps[0])
        for e in range(n_real):
            if r.status[e, 0] != OK and status[e, 0] == OK:
                status[e] = r.status[e]
        de, da = expansion_errors(plan, r.u, r.sigma)
        apply_energy_monitor(plan, r, t0, status, de, warned)
        da[~np.isfinite(de)] = np.nan
        ok = np.all(np.isfinite(r.u), axis=-1)
        for e in range(n_real):
            if np.any(ok[e]):
                obs = section_observables(P.modes, r.u[e, ok[e]], sc.vesicle.radius_um, sc.output.q_obs)
                theta[e, done:done + k][ok[e]] = obs.theta
                A[e, done:done + k][ok[e]] = obs.amplitudes
        tension[:, done:done + k] = r.sigma
        t_s[done:done + k] = (t0 + dt * (np.arange(k) + 1)) * plan.t_kappa_s      # as the run computes them
        extras["energy_expansion_error"][:, done:done + k] = de
        extras["area_expansion_error"][:, done:done + k] = da
        if r.n_steps is not None:
            steps += int(np.sum(r.n_steps))
        done += k
        if np.all(status[:, 0] != OK):
            break
    if done < plan.n_samples:        # every realisation stopped: the rest of the records stay NaN, as in a run
        t_s[done:] = dt * (np.arange(done, plan.n_samples) + 1) * plan.t_kappa_s
    rec = {"time": t_s, "theta": theta, "A": A, "tension": tension, **extras}
    out = analyse(plan, rec, status)
    v = {k: np.asarray(x[1]) for k, x in out.items()}
    regime = v["regime"][:, 0].astype(int)
    n_cls = len(REGIME_CLASSES)
    counts = np.array([np.sum(regime == c) for c in REGIME_CLASSES], dtype=float)
    time_frac = v["ensemble_regime_fraction"][0]
    if counts.sum() > 0:
        best = counts.max()
        tied = [j for j in range(n_cls) if counts[j] == best]
        if len(tied) > 1:      # a tie of realisations goes to the class with more of the time, else undetermined
            tf = [time_frac[j] if np.isfinite(time_frac[j]) else -1.0 for j in tied]
            top = [tied[i] for i in range(len(tied)) if tf[i] == max(tf)]
            most = REGIME_CLASSES[top[0]] if len(top) == 1 else UNDETERMINED
        else:
            most = REGIME_CLASSES[tied[0]]
    else:
        most = UNDETERMINED
    jm = REGIME_CLASSES.index(most) if most in REGIME_CLASSES else None
    tau_s = _tau_of(plan)
    period_s = float(v["ensemble_period"][0, jm]) if jm is not None else math.nan
    qsel = list(Q_REPORT)
    with np.errstate(invalid="ignore"):
        A_mean = np.nanmean(v["A_mean"][:, 0, qsel], axis=0) if np.any(np.isfinite(v["A_mean"][:, 0, 2])) else \
            np.full(len(qsel), np.nan)
    good = np.isfinite(v["theta_mean"][:, 0])
    ng = int(good.sum())
    th_m = v["theta_mean"][good, 0]
    th_r = v["theta_rms"][good, 0]
    return {
        "regime": np.int8(most),
        "realization_fraction": (counts / n_real).astype(float),
        "undetermined_fraction": np.float64(np.sum(regime == UNDETERMINED) / n_real),
        "time_fraction": np.asarray(time_frac, dtype=float),
        "negative_inclination_fraction": np.float64(np.nanmean(v["negative_inclination_fraction"][:, 0])
                                                    if ng else math.nan),
        "steady_negative_fraction": np.float64(np.sum(v["steady_negative_inclination"][:, 0]) / n_real),
        "theta_mean": np.float64(th_m.mean() if ng else math.nan),
        "theta_rms": np.float64(th_r.mean() if ng else math.nan),
        "theta_mean_spread": np.float64(th_m.std(ddof=1) if ng > 1 else math.nan),
        "A_mean": np.asarray(A_mean, dtype=float),
        "period": np.float64(period_s / tau_s),
        "period_s": np.float64(period_s),
        "period_spread_s": np.float64(v["ensemble_period_std"][0, jm]) if jm is not None else np.float64(math.nan),
        "period_count": np.int32(v["ensemble_period_count"][0, jm]) if jm is not None else np.int32(0),
        "regime_switches": np.float64(np.mean(v["regime_switches"][good, 0]) if ng else math.nan),
        "n_realizations": np.int32(n_real),
        "n_stopped": np.int32(np.sum(status[:, 0] != OK)),
        "step_s": np.float64(plan.steps[0] * plan.t_kappa_s),
        "n_steps": np.int64(steps),
        "realization_regime": regime.astype(np.int8),
    }


def _tau_of(plan) -> float:
    from harmonicvesicle.runtime import _tau_s

    return _tau_s(plan.scene)
