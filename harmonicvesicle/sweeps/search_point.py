"""The noise-free point of a spectral sweep: the attractor search (Poincare returns at the maxima of n_z of
the l = 2 modes mapped to the reduced models' unit vector; fixed points by stationarity or by a spiral
contracting into a focus, cycles by repeating returns; TT / TT_negative_psi / TR / TU by the sign of psi
and the winding of the longitude 2 psi).

Stage: sweeps (the per-point computation of a noise-free spectral sweep, called by
:func:`harmonicvesicle.sweeps.spectral.compute_point`). May import: numpy, model, solvers and observe
through their packages, and :mod:`harmonicvesicle.sweeps.spectral_spec`."""

from __future__ import annotations

import math

import numpy as np

from harmonicvesicle.observe import (TR, TT, TT_NEGATIVE_PSI, TU, UNDETERMINED, regime_from_inclination,
                                     section_observables)
from harmonicvesicle.solvers import OK, STEPPERS, integrate_deterministic
from harmonicvesicle.sweeps.spectral_spec import (Q_REPORT, REFINE_SAMPLES, SEARCH_SAMPLES_PER_FLOW_TIME, ST_CYCLE,
                                                  ST_FAILED, ST_FIXED_POINT, ST_STEP_LIMIT, ST_TIME_LIMIT,
                                                  SearchOptions)


def _l2_indices(modes) -> tuple:
    idx = {}
    for i, (l, m) in enumerate(np.asarray(modes)):
        if l == 2 and m in (2, -2, 0):
            idx[int(m)] = i
    return idx[2], idx[-2], idx[0]


def _state_from_angles(P, Theta: float, psi: float) -> np.ndarray:
    """The l = 2 shape of the reduced models' mapping (docs/physics.md section 2) on the area constraint."""
    from harmonicvesicle.model import onto_area

    u = np.zeros(P.n_modes)
    i22, i2m2, i20 = _l2_indices(P.modes)
    u[i22] = math.cos(Theta) * math.cos(2 * psi)
    u[i2m2] = math.cos(Theta) * math.sin(2 * psi)
    u[i20] = -math.sin(Theta)
    return onto_area(P, u)


def _unit_vector(u, idx):
    """n = (a_22, a_2-2, -a_20)/|.|: the reduced models' (cos Theta cos 2psi, cos Theta sin 2psi, sin Theta)."""
    i22, i2m2, i20 = idx
    v = np.stack([u[..., i22], u[..., i2m2], -u[..., i20]], axis=-1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class _Search:
    """What the search of one point shares: the plan's problem and flow, the options, the time scales
    (tau, the sample interval, the time limit, in t_kappa), the l = 2 indices, the state scale, and the
    integrator's status and noise stream (unused: noise free)."""

    def __init__(self, plan, opts: SearchOptions, groups: dict):
        # the plan holds all the point needs (no scene after make_plan)
        self.plan, self.opts = plan, opts
        self.P = P = plan.problem
        self.stepper = STEPPERS[plan.stepper]
        tk = plan.t_kappa_s
        self.tau = tau = plan.tau_s / tk                          # tau in t_kappa
        s, w = float(plan.flow.strain_rate[0]), float(plan.flow.vorticity[0])
        self.dt = dt = min(1.0 / s, 2 * math.pi / w if w > 0 else math.inf) / SEARCH_SAMPLES_PER_FLOW_TIME
        self.t_max = opts.t_max_factor / min(groups["S"], 1.0) * tau
        self.idx = _l2_indices(P.modes)
        self.scale = math.sqrt(plan.excess_area / 2.0)
        self.status = np.zeros((1, 3))
        self.rng = [np.random.default_rng(0)]
        self.chunk = max(20, min(400, math.ceil(4.0 * tau / dt)))     # samples per chunk: about 4 tau

    def run(self, U, t0, record_dt, n_records):
        return self.stepper.advance(self.P, U, t0=t0, record_dt=record_dt, n_records=n_records, flow=self.plan.flow,
                                    streams=self.rng, status=self.status, max_deformation=self.plan.max_deformation,
                                    step=self.plan.steps[0], rtol=self.opts.rtol, atol=self.opts.atol)

    def refine(self, ta, ua, lon_a, path_a):
        """The maximum of n_z between ta and ta + 2 dt, on re-integrated samples."""
        P, plan, opts, idx, scale = self.P, self.plan, self.opts, self.idx, self.scale
        tf = ta + np.linspace(0.0, 2 * self.dt, REFINE_SAMPLES + 1)
        if self.stepper.adaptive:
            r = integrate_deterministic(P, ua, tf, flow=plan.flow, rtol=opts.rtol, atol=opts.atol,
                                        max_deformation=plan.max_deformation, method=plan.stepper, t0=ta)
            uf = r.u[0]
        else:                            # a fixed-step stepper (exact hydrodynamics): its records from ta
            U = np.array(ua, dtype=float)[None].copy()
            uf = np.concatenate([U, self.run(U, ta, 2 * self.dt / REFINE_SAMPLES, REFINE_SAMPLES).u[0]])
        if not np.all(np.isfinite(uf)):
            return None
        nz = _unit_vector(uf, idx)[:, 2]
        j = int(np.clip(np.argmax(nz), 1, REFINE_SAMPLES - 1))
        y0, y1, y2 = nz[j - 1], nz[j], nz[j + 1]
        den = y0 - 2 * y1 + y2
        delta = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        delta = float(np.clip(delta, -1.0, 1.0))
        c0, c1, c2 = 0.5 * delta * (delta - 1), 1 - delta * delta, 0.5 * delta * (delta + 1)
        us = c0 * uf[j - 1] + c1 * uf[j] + c2 * uf[j + 1]
        lon = lon_a + np.concatenate([[0.0], np.cumsum(_wrap(np.diff(np.arctan2(uf[:, idx[1]], uf[:, idx[0]]))))])
        x = uf / scale
        path = path_a + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
        lon_s = c0 * lon[j - 1] + c1 * lon[j] + c2 * lon[j + 1]
        path_s = c0 * path[j - 1] + c1 * path[j] + c2 * path[j + 1]
        return tf[j] + delta * (tf[1] - tf[0]), us / scale, lon_s, path_s


def _cycle_found(secs, opts: SearchOptions):
    """(period, winding) where the last returns repeat (with extrapolation) along a path long enough, else None."""
    n = len(secs)
    for k in range(1, 5):
        if n < 2 * k + 1:
            break
        x0, x1, x2 = secs[-1][1], secs[-1 - k][1], secs[-1 - 2 * k][1]
        d1 = float(np.linalg.norm(x0 - x1))
        d2 = float(np.linalg.norm(x1 - x2))
        if d1 >= opts.cycle_tol:
            continue
        noise = 100.0 * opts.rtol
        if d1 > noise and d2 > 0.0:
            mu = d1 / d2
            if mu >= 1.0 or d1 / (1.0 - mu) >= opts.cycle_tol:
                continue
        if secs[-1][3] - secs[-1 - k][3] < opts.min_cycle_length:
            continue
        return secs[-1][0] - secs[-1 - k][0], (secs[-1][2] - secs[-1 - k][2]) / (2 * math.pi)
    return None


def _focus_found(secs) -> bool:
    """Returns contracting geometrically, their path per period too: a spiral into a stable focus."""
    if len(secs) < 5:
        return False
    d = [float(np.linalg.norm(secs[-i][1] - secs[-i - 1][1])) for i in range(1, 4)]
    p = [secs[-i][3] - secs[-i - 1][3] for i in range(1, 4)]
    if min(d) <= 0 or min(p) <= 0:
        return False
    mu1, mu2 = d[0] / d[1], d[1] / d[2]
    nu1 = p[0] / p[1]
    return mu1 < 0.98 and abs(mu1 - mu2) < 0.1 * mu1 and abs(nu1 - mu1) < 0.1 * mu1 and p[0] < 1.0


def _add_returns(S: _Search, hist: tuple, ts, new_u, k: int, secs: list) -> tuple:
    """The Poincare returns (maxima of n_z) of a chunk of k samples appended to ``secs`` (t, x, lon, path);
    returns the history (t, u, longitude, path) of its last two samples."""
    hist_t, hist_u, lon_hist, path_hist = hist
    idx, scale, dt = S.idx, S.scale, S.dt
    lon_new = lon_hist[-1] + np.cumsum(_wrap(np.diff(np.concatenate(
        [[lon_hist[-1]], np.arctan2(new_u[:, idx[1]], new_u[:, idx[0]])]))))
    xall = np.concatenate([hist_u[-1][None], new_u]) / scale
    path_new = path_hist[-1] + np.cumsum(np.linalg.norm(np.diff(xall, axis=0), axis=1))
    T = np.concatenate([hist_t[-2:], ts])
    UU = np.concatenate([np.array(hist_u[-2:]), new_u])
    LON = np.concatenate([lon_hist[-2:], lon_new])
    PATH = np.concatenate([path_hist[-2:], path_new])
    nz = _unit_vector(UU, idx)[:, 2]
    off = len(T) - k
    for j in range(max(1, off - 1), len(T) - 1):
        if nz[j - 1] < nz[j] >= nz[j + 1]:
            sec = S.refine(T[j - 1], UU[j - 1], LON[j - 1], PATH[j - 1])
            if sec is not None and (not secs or sec[0] > secs[-1][0] + 1e-9 * dt):
                secs.append(sec)
    return list(T[-2:]), list(UU[-2:]), list(LON[-2:]), list(PATH[-2:])


def _find_attractor(S: _Search, U, u0) -> tuple:
    """Integrate U (in place) chunk by chunk until a cycle, a focus or a fixed point is found, or a limit is hit;
    returns (status, t, steps, period, winding, focus)."""
    opts, idx, dt, t_max = S.opts, S.idx, S.dt, S.t_max
    t = 0.0
    steps = 0
    lon_prev = math.atan2(u0[idx[1]], u0[idx[0]])
    hist = ([0.0], [u0.copy()], [lon_prev], [0.0])
    secs = []       # (t, x, lon, path)
    result_status = ST_TIME_LIMIT
    period = math.nan
    winding = math.nan
    focus = None
    while True:
        if t >= t_max - 1e-12 * t_max:
            result_status = ST_TIME_LIMIT
            break
        if steps >= opts.max_steps:
            result_status = ST_STEP_LIMIT
            break
        k = max(1, min(S.chunk, int(math.ceil((t_max - t) / dt - 1e-9))))
        r = S.run(U, t, dt, k)
        steps += int(r.n_steps[0])
        if S.status[0, 0] != OK or not np.all(np.isfinite(r.u[0])):
            result_status = ST_FAILED
            break
        ts = t + dt * (np.arange(k) + 1)
        new_u = r.u[0]
        hist = _add_returns(S, hist, ts, new_u, k, secs)
        t = float(ts[-1])
        cyc = _cycle_found(secs, opts)
        if cyc is not None:
            period, winding = cyc
            result_status = ST_CYCLE
            break
        if _focus_found(secs):
            # the focus itself, by Aitken extrapolation of the returns x_j = x* + c mu^j (the state at the
            # end of the stretch still circles it, with the sign of psi possibly the other one)
            x1, x0, xm = secs[-1][1], secs[-2][1], secs[-3][1]
            mu = float(np.linalg.norm(x1 - x0) / np.linalg.norm(x0 - xm))
            focus = (x1 + (x1 - x0) * mu / (1.0 - mu)) * S.scale
            result_status = ST_FIXED_POINT
            break
        x = new_u / S.scale
        if k >= 2 and float(np.max(np.linalg.norm(x - x[-1], axis=1))) < opts.fp_tol:
            result_status = ST_FIXED_POINT
            break
    return result_status, t, steps, period, winding, focus


def _attractor_states(S: _Search, U, result_status, t, steps, period, winding, focus) -> tuple:
    """The states on the attractor (the fixed point, or a measuring window) and its regime;
    returns (regime, states, status, steps)."""
    opts, idx = S.opts, S.idx
    regime = UNDETERMINED
    u_end = U[0].copy()
    if result_status == ST_FIXED_POINT:
        if focus is not None:
            u_end = focus
        states = u_end[None]
        psi = 0.5 * math.atan2(u_end[idx[1]], u_end[idx[0]])
        regime = TT if psi > 0 else TT_NEGATIVE_PSI
    elif result_status in (ST_CYCLE, ST_TIME_LIMIT, ST_STEP_LIMIT):
        window = opts.n_meas_periods * period if result_status == ST_CYCLE else 0.1 * max(t, S.dt)
        r = S.run(U, t, window / opts.n_samples, opts.n_samples)
        steps += int(r.n_steps[0])
        states = r.u[0]
        if not np.all(np.isfinite(states)):
            result_status = ST_FAILED
            states = u_end[None]
        elif result_status == ST_CYCLE:
            regime = TU if abs(winding) >= 0.5 else TR
    else:
        states = u_end[None]
    return regime, states, result_status, steps


def _search_record(S: _Search, states, regime, result_status, t, steps, period, winding) -> dict:
    """The point's record from the states on its attractor."""
    plan, tau = S.plan, S.tau
    n = _unit_vector(states, S.idx)
    psi_t = 0.5 * np.arctan2(n[:, 1], n[:, 0])
    Theta_t = np.arcsin(np.clip(n[:, 2], -1, 1))
    obs = section_observables(S.P.modes, states, plan.radius_um, max(Q_REPORT))
    th = np.asarray(obs.theta).reshape(-1)
    emp = int(regime_from_inclination(th)) if th.size >= 2 else (TT if th[0] > 0 else TR)
    if result_status == ST_FAILED:
        emp = UNDETERMINED
    cyc_T = period / tau if result_status == ST_CYCLE else math.nan
    per = (2.0 * cyc_T / abs(winding) if regime == TU else cyc_T)
    tau_s = plan.tau_s
    A = np.asarray(obs.amplitudes).reshape(-1, max(Q_REPORT) + 1)[:, list(Q_REPORT)].mean(axis=0)
    return {
        "regime": np.int8(regime),
        "regime_empirical": np.int8(emp),
        "psi_mean": np.float64(psi_t.mean()),
        "psi_rms": np.float64(psi_t.std() if states.shape[0] > 1 else 0.0),
        "Theta_mean": np.float64(Theta_t.mean()),
        "theta_mean": np.float64(th.mean()),
        "theta_rms": np.float64(th.std() if th.size > 1 else 0.0),
        "A_mean": np.asarray(A, dtype=float),
        "period": np.float64(per),
        "period_s": np.float64(per * tau_s),
        "cycle_period": np.float64(cyc_T),
        "winding": np.float64(winding if result_status == ST_CYCLE else 0.0),
        "status": np.int8(result_status),
        "t_end": np.float64(t / tau),
        "n_steps": np.int64(steps),
    }


def _search_point(plan, opts: SearchOptions, groups: dict) -> dict:
    """The noise-free attractor search of one point (see the module docstring)."""
    S = _Search(plan, opts, groups)
    u0 = _state_from_angles(S.P, opts.Theta0, opts.psi0)
    U = u0[None].copy()
    result_status, t, steps, period, winding, focus = _find_attractor(S, U, u0)
    regime, states, result_status, steps = _attractor_states(S, U, result_status, t, steps, period, winding, focus)
    return _search_record(S, states, regime, result_status, t, steps, period, winding)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
