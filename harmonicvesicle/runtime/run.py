"""The main job: run a scene, observe it as a microscope would, write netCDF.

Stage: orchestration. ``make_plan`` reads the scene once and decides
everything downstream reads (truncation key and kernel, model, stepper and
step, sampling, observers, output schema and its size); ``run_scene`` then
drives the chosen stepper from the registry (``STEPPERS[plan.stepper]``)
chunk by chunk, reduces the equatorial section of every sampled state to
theta(t) and A_q(t), and appends each chunk to the crash-safe writer with
everything needed to continue (state, status, random-stream states). At the
end the analysis (:func:`analyse`: per realisation and segment the empirical
regime and a steady-negative-inclination flag, mean and rms theta, the period
(TU from the winding of theta, TR from a significance-tested spectral peak),
tension, mean and fluctuation spectra beside the thermal prediction and the
exact projection of the simulated 3D spectrum, the rule on windows of a few
flow periods for intermittency; ensemble summaries per regime) is written and
the file appears atomically. A run in which every realisation stopped, or that holds
no finite record, raises :class:`RunFailedError` after its file is written.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harmonicvesicle import __version__
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.runtime.progress import progress_bar
from harmonicvesicle.observe import TR, TT, TU, UNDETERMINED, flag_attrs
from harmonicvesicle.solvers import (ENERGY_EXPANSION_INVALID, OK, STEPPERS, Status, FlowProtocol, choose_stepper,
                          max_stable_step, realization_streams, status_message)
from harmonicvesicle.config import Scene
from harmonicvesicle.kernels import kernel_for
from harmonicvesicle.model import problem_from_kernel, sphere_state
from harmonicvesicle.io import RunWriter, record_bytes


class RunFailedError(RuntimeError):
    """The run ended without a usable result (every realisation stopped, or no finite record)."""

    def __init__(self, message: str, path: Path | None = None):
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class RunPlan:
    """Everything a run does, decided once from the scene; every later stage reads this, not the scene."""

    scene: Scene
    key: object                 # the truncation key (codegen.keys.TruncationKey)
    kernel: object
    problem: object             # spectral.SpectralProblem bound to the vesicle
    flow: FlowProtocol          # in units of 1/t_kappa, times in t_kappa
    stepper: str                # a name in integrators.STEPPERS
    steps: tuple                # per flow segment, t_kappa (NaN for the adaptive steppers: they choose their own)
    step_choice: tuple          # per flow segment: how its step was chosen (pilot measurements)
    sample_dt: float            # t_kappa between records
    n_samples: int
    n_realizations: int
    t_kappa_s: float
    segments: tuple             # per flow segment: start_s, end_s, rates, S, Lambda (NaN without strain), label
    attrs: dict                 # global attributes of the output file
    keep_modes: bool            # the final file keeps the mode amplitudes
    bytes_partial: int          # size of the record file while running
    bytes_final: int            # upper bound of the final file (uncompressed)
    monitor_geometry: tuple = ()  # exact-geometry tables of the energy monitor (the problem's own when exact)

    @property
    def bytes_total(self) -> int:
        return self.bytes_partial + self.bytes_final


def make_plan(scene: Scene, *, truncation=None, cache_dir: str | None = None) -> RunPlan:
    """The run plan of a scene: truncation, kernel, stepper (chosen here, recorded from here), step, sizes."""
    key = truncation or scene.truncation()
    kernel = kernel_for(key, cache_dir)
    try:
        problem = problem_from_kernel(kernel, viscosity_contrast=scene.vesicle.viscosity_contrast,
                                      thermal=scene.thermal, excess_area=scene.vesicle.excess_area,
                                      energy=scene.energy_model)
        if problem.exact:
            monitor_geometry = problem.geometry
        else:
            from harmonicvesicle.model import geometry_tables
            from harmonicvesicle.model import exact_grid

            try:
                grid = exact_grid(problem)
            except ValueError:         # the monitor of a run far beyond its validity: the default rule
                grid = None            # (the exact values of shapes that are not radial graphs are NaN)
            monitor_geometry = geometry_tables(problem.modes, *(grid or (None, None)))
    except ValueError as exc:
        raise ParameterError("vesicle.excess_area", scene.vesicle.excess_area, None,
                             f"vesicle.excess_area = {scene.vesicle.excess_area:g}: {exc}; the shape is beyond a "
                             "radial graph r(theta, phi) of this model") from None
    grid = f"{monitor_geometry[0].shape[1]} x {monitor_geometry[1].shape[2]}"
    tk = scene.t_kappa_s
    flow = FlowProtocol.segments([s.duration_s / tk for s in scene.flow],
                                 [s.strain_rate_per_s * tk for s in scene.flow],
                                 [s.vorticity_per_s * tk for s in scene.flow])
    dt = scene.run.sample_interval_s / tk
    stepper = choose_stepper(scene.model.noise, scene.model.q_max)
    if not STEPPERS[stepper].stochastic:
        steps = tuple(math.nan for _ in scene.flow)
        choice = tuple({"rule": "adaptive"} for _ in scene.flow)
    elif scene.run.step_s is not None:
        steps = tuple(scene.run.step_s / tk for _ in scene.flow)
        choice = tuple({"rule": "run.step_s"} for _ in scene.flow)
    else:
        pilots = {}             # one pilot per distinct flow (a protocol may return to an earlier flow)
        for s, w in zip(flow.strain_rate, flow.vorticity):
            if (s, w) not in pilots:
                pilots[s, w] = accuracy_step(problem, float(s), float(w), record_dt=dt, stepper=stepper,
                                             tol_theta=scene.run.step_tolerance_rad,
                                             tol_relative=scene.run.step_tolerance_relative)
        picked = [pilots[s, w] for s, w in zip(flow.strain_rate, flow.vorticity)]
        steps = tuple(p[0] for p in picked)
        choice = tuple(p[1] for p in picked)
    n_real = scene.run.ensemble if scene.model.noise else 1
    n_samples = int(round(scene.duration_s / scene.run.sample_interval_s))
    segs = tuple(scene.segment_groups())
    attrs = {
        "title": f"harmonicvesicle run: {scene.name or Path(scene.output.path).stem}",
        "scene": _scene_json_without_path(scene),
        "harmonicvesicle_version": __version__,
        "kernel": os.path.basename(kernel.path),
        "kernel_inputs": json.dumps(kernel.inputs, sort_keys=True),
        "integrator": stepper,
        "integrator_description": STEPPERS[stepper].description,
        "step_s": json.dumps([h * tk if math.isfinite(h) else "adaptive" for h in steps]),
        "step_choice": json.dumps(choice),
        "t_kappa_s": tk,
        "tau_s": _tau_s(scene),
        "segment_labels": json.dumps([g["label"] for g in segs]),
        "n_modes": problem.n_modes,
        "energy_model": (f"exact geometry (quadrature on a {grid} Gauss-Legendre x Fourier grid)" if problem.exact
                         else f"expanded to order {scene.model.energy_order} in the modes"),
        "energy_monitor": (f"exact geometry on a {grid} grid; bound {scene.run.max_energy_error_kT:g} kT, action "
                           f"{scene.run.energy_error_action if not problem.exact else 'none (exact energy)'}"),
        "source": "harmonicvesicle run",
    }
    n_modes, q_obs = problem.n_modes, scene.output.q_obs
    n_extra = len(EXTRA_RECORDS)
    return RunPlan(scene, key, kernel, problem, flow, stepper, steps, choice, dt, n_samples, n_real, tk, segs, attrs,
                   scene.output.modes, n_samples * record_bytes(n_real, q_obs, n_modes, True, n_extra),
                   n_samples * record_bytes(n_real, q_obs, n_modes, scene.output.modes, n_extra), monitor_geometry)


EXTRA_RECORDS = (
    ("energy_expansion_error", "kT", "error of the expanded Helfrich energy at equal true area",
     "(F_expanded - F_exact) + sigma (A_expanded - A_exact) of the recorded shape in units of kT, sigma the "
     "recorded tension: the expansion's energy error plus the energy its area error is worth (to first order, "
     "dF/dA = -sigma on the constraint); the energy monitor's quantity"),
    ("area_expansion_error", "1", "expanded minus exact membrane area of the recorded shape, over r0^2",
     "the constrained area is the model's own (exact geometry: the exact one; expanded: the polynomial's)"),
)


def expansion_errors(plan: RunPlan, u: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The energy monitor's quantities of recorded states u (n_real, k, n_modes) with tensions sigma (n_real, k):
    E = (F_expanded - F_exact) + sigma (A_expanded - A_exact) in kT and A_expanded - A_exact over r0^2;
    NaN where a state is not finite. The exact side on the plan's monitor grid.

    Why the area term: an expanded run holds its polynomial area at A0, so its shapes have the true area
    A_exact = A0 - (A_expanded - A_exact); on the constraint dF/dA = -sigma, so the exact energy at the true
    area A0 differs from F_exact(u) by sigma (A_expanded - A_exact) to first order. E is therefore the error
    of the expanded energy against the exact energy on the same true area, the quantity the ground states
    of the validity map compare (at Delta = 0.05 the area term is almost all of it)."""
    from harmonicvesicle.model import single_thread_blas

    with single_thread_blas():
        return _expansion_errors(plan, u, sigma)


def _expansion_errors(plan, u, sigma):
    from harmonicvesicle.model import exact_evaluate
    from harmonicvesicle.model import functional

    P = plan.problem
    tabs = P.tables()
    geo = plan.monitor_geometry
    kappa_kT = plan.scene.vesicle.bending_rigidity_kT
    de = np.full(u.shape[:2], np.nan)
    da = np.full(u.shape[:2], np.nan)
    dummy = np.empty(0)
    for e in range(u.shape[0]):
        for j in range(u.shape[1]):
            x = u[e, j]
            if not np.all(np.isfinite(x)):
                continue
            a, f, _ = exact_evaluate(np.ascontiguousarray(x), geo, 0, dummy, dummy)
            da[e, j] = functional(x, *tabs, 1, P.area_constant) - a
            de[e, j] = (functional(x, *tabs, 0, P.energy_constant) - f + sigma[e, j] * da[e, j]) * kappa_kT
    return de, da


def apply_energy_monitor(plan: RunPlan, r, t0: float, status: np.ndarray, de: np.ndarray,
                         warned: set | None = None) -> list[str]:
    """The energy monitor on a chunk: with the expanded energy, a realisation whose |energy_expansion_error|
    (:func:`expansion_errors`) exceeds run.max_energy_error_kT at a sample stops there (action "stop": that record and the later ones
    become NaN, status ENERGY_EXPANSION_INVALID with the time and the value) or is reported (action
    "warn", once per realisation). Returns the messages. Exact-geometry runs are not monitored (their
    energy is exact; the expansion's error is recorded as a diagnostic)."""
    sc = plan.scene
    if plan.problem.exact:
        return []
    bound = sc.run.max_energy_error_kT
    msgs = []
    for e in range(de.shape[0]):
        bad = np.nonzero(np.abs(de[e]) > bound)[0]
        if bad.size == 0 or status[e, 0] != OK or (warned is not None and e in warned):
            continue
        j = int(bad[0])
        t_j = t0 + plan.sample_dt * (j + 1)
        row = np.array([ENERGY_EXPANSION_INVALID, t_j, abs(de[e, j])])
        msg = status_message(row, plan.sample_dt, sc.run.max_deformation, e)
        if sc.run.energy_error_action == "warn":
            msg = msg.replace("stopped at", "exceeded the energy bound at") + "; it goes on (energy_error_action = 'warn')"
            if warned is not None:
                warned.add(e)
        msgs.append(msg)
        if sc.run.energy_error_action == "stop":
            status[e] = row
            r.u[e, j:] = np.nan
            r.sigma[e, j:] = np.nan
            de[e, j:] = np.nan
    return msgs


def accuracy_step(problem, strain_rate: float, vorticity: float, *, record_dt: float, stepper: str,
                  tol_theta: float = 0.01, tol_relative: float = 0.02, q_obs: int = 6, max_halvings: int = 10):
    """The step of a segment chosen by accuracy, not by stability alone (times in t_kappa).

    Start from the largest stable step (``max_stable_step`` at the segment's flow, fitted into the
    sample interval) and halve it until halving once more moves the noise-free observables of a pilot
    run by less than the tolerances: the mean and the rms of theta by less than ``tol_theta`` [rad],
    the mean of every contour harmonic A_q, 2 <= q <= q_obs, by less than ``tol_relative`` times the
    mean A_2, and the experiments' regime not at all, over the second half of the pilot (the first
    half is the transient from the initial shape). The pilot is
    the deterministic part of the scheme the run uses, from the run's initial state, over 20 strain
    times 1/s (at least 40 samples). Without flow a quarter of the stability limit is taken: there is
    nothing to resolve but the equilibrium law, whose O(h) bias (measured against an exact reference,
    studies/fixed_area_law.py) is up to 3 % at the odd degrees at the limit and about 1 % at a
    quarter of it. Returns (step, what was measured).
    """
    from harmonicvesicle.observe import regime_from_inclination, section_observables

    h = max_stable_step(problem, strain_rate, vorticity, sphere_state(problem))
    h = record_dt / math.ceil(record_dt / h * (1 - 1e-12))
    if strain_rate == 0.0 and vorticity == 0.0:
        # nothing to resolve but the equilibrium law, whose O(h) bias at the stability limit is up to
        # 3 % at the odd degrees and falls below ~1 % at a quarter of it (studies/fixed_area_law.py)
        return h / 4, {"rule": "a quarter of the stability limit (no flow: the fixed-area law's O(h) bias)",
                       "stable_step": h}
    quiet = problem.with_thermal(0.0)
    n_rec = max(40, math.ceil(20.0 / max(strain_rate, 1e-12) / record_dt))
    flow = FlowProtocol.constant(strain_rate, vorticity)
    u0 = sphere_state(quiet)[None]

    def pilot(step):
        every = int(round(record_dt / step))
        r = STEPPERS[stepper].advance(quiet, u0.copy(), t0=0.0, record_dt=record_dt, n_records=n_rec, flow=flow,
                                      streams=[np.random.default_rng(0)], status=np.zeros((1, 3)),
                                      max_deformation=0.8, step=record_dt / every)
        if not r.ok:
            return None
        obs = section_observables(quiet.modes, r.u[0, n_rec // 2:], 1.0, q_obs)
        return obs.theta, obs.amplitudes

    coarse = pilot(h)
    measured = {"rule": f"halving moves mean and rms theta by < {tol_theta:g} rad, mean A_q by < "
                        f"{tol_relative:g} <A_2> and not the regime (noise-free pilot, {n_rec} samples)",
                "stable_step": h}
    for _ in range(max_halvings):
        fine = pilot(h / 2)
        if coarse is not None and fine is not None:
            d_theta = max(abs(float(np.mean(coarse[0]) - np.mean(fine[0]))),
                          abs(float(np.std(coarse[0]) - np.std(fine[0]))))
            d_amp = float(np.max(np.abs(coarse[1][:, 2:].mean(axis=0) - fine[1][:, 2:].mean(axis=0)))
                          / np.mean(fine[1][:, 2]))
            same = regime_from_inclination(coarse[0]) == regime_from_inclination(fine[0])
            if d_theta <= tol_theta and d_amp <= tol_relative and same:
                return h, {**measured, "halvings": round(math.log2(measured["stable_step"] / h)),
                           "theta_change_rad": d_theta, "amplitude_change": d_amp}
        h /= 2
        coarse = fine
    return h, {**measured, "halvings": max_halvings, "note": "tolerance not reached"}


def _scene_json_without_path(scene: Scene) -> str:
    """The scene as stored in the file: everything but the output path (a file does not name itself, and a
    run resumed from another working directory is the same run)."""
    d = json.loads(scene.to_json())
    d.get("output", {}).pop("path", None)
    return json.dumps(d, sort_keys=True)


def check_output_size(plan: RunPlan, directory: Path) -> None:
    """Refuse, before anything starts, a run whose files would exceed output.max_size_gb or the free space."""
    gb = 1e9
    need = plan.bytes_total
    what = (f"about {need / gb:.3g} GB ({plan.bytes_partial / gb:.3g} GB of records while running, up to "
            f"{plan.bytes_final / gb:.3g} GB final; {plan.n_samples} samples x {plan.n_realizations} realisation(s))")
    advice = "shorten the run, raise run.sample_interval_s, or lower run.ensemble or output.q_obs"
    limit = plan.scene.output.max_size_gb
    if need > limit * gb:
        raise ParameterError("output.max_size_gb", limit, None,
                             f"the run would write {what}, more than output.max_size_gb = {limit:g}; {advice} "
                             "(or raise output.max_size_gb)")
    free = shutil.disk_usage(directory).free
    if need > free:
        raise ParameterError("output.path", str(plan.scene.output.path), None,
                             f"the run would write {what}, but only {free / gb:.3g} GB are free in {directory}; "
                             f"{advice}")


def _observe(plan: RunPlan, u: np.ndarray):
    """theta (n_real, k) and A_q (n_real, k, q_obs + 1) in um of recorded states (NaN where not simulated)."""
    from harmonicvesicle.observe import section_observables

    sc = plan.scene
    ok = np.all(np.isfinite(u), axis=-1)
    theta = np.full(u.shape[:2], np.nan)
    amps = np.full(u.shape[:2] + (sc.output.q_obs + 1,), np.nan)
    for e in range(u.shape[0]):      # one realisation at a time: its records do not depend on the ensemble size
        if np.any(ok[e]):
            obs = section_observables(plan.problem.modes, u[e, ok[e]], sc.vesicle.radius_um, sc.output.q_obs)
            theta[e, ok[e]] = obs.theta
            amps[e, ok[e]] = obs.amplitudes
    return theta, amps


def _segment_index(plan: RunPlan, t_s: np.ndarray) -> np.ndarray:
    starts = np.array([g["start_s"] for g in plan.segments])
    return (np.searchsorted(starts, t_s - 1e-9 * plan.scene.run.sample_interval_s, side="right") - 1).astype(np.int32)


def run_scene(scene: Scene, *, resume: bool = False, overwrite: bool = False, progress: bool = False,
              cache_dir: str | None = None, truncation=None, stop_after_chunks: int | None = None) -> Path:
    """Run a scene to its netCDF file; returns the path of the finished file.

    ``resume`` continues an interrupted run from its partial file (refused if the file belongs to
    another scene); ``overwrite`` replaces an existing output or an interrupted run's partial file
    (without it both are refused). ``stop_after_chunks`` stops (leaving the partial file) after that
    many chunks, for tests of interruption. Raises :class:`RunFailedError` (after writing the file)
    when every realisation stopped or no record is finite.
    """
    plan = make_plan(scene, truncation=truncation, cache_dir=cache_dir)
    sc = scene
    P = plan.problem
    n_real = plan.n_realizations
    path = Path(sc.output.path)
    if not resume:
        check_output_size(plan, path.parent if str(path.parent) else Path("."))
    stepper = STEPPERS[plan.stepper]
    if resume:
        writer, state = RunWriter.resume(path, attrs=plan.attrs)
        U = np.array(state.u, dtype=np.float64)
        streams = [np.random.default_rng() for _ in range(n_real)]
        for g, st in zip(streams, state.rng_states):
            g.bit_generator.state = st
        done = state.n_records
        status = np.array(state.status, dtype=float)
    else:
        seg_table = [{k: g[k] for k in ("start_s", "end_s", "strain_rate_per_s", "vorticity_per_s", "S", "Lambda")}
                     for g in plan.segments]
        # the modes are always kept in the partial file (analysis: contour snapshots, simulated 3D
        # spectrum); the final file has them only when output.modes asks for them
        writer = RunWriter.create(path, n_realizations=n_real, mode_lm=P.modes, q_obs=sc.output.q_obs,
                                  write_modes=True, segments=seg_table, attrs=plan.attrs,
                                  r0_um=sc.vesicle.radius_um, overwrite=overwrite, extra_records=EXTRA_RECORDS)
        U = np.repeat(sphere_state(P)[None], n_real, axis=0)
        streams = realization_streams(sc.run.seed, n_real)
        done = 0
        status = np.zeros((n_real, 3))
    bar = progress_bar(progress, plan.n_samples, "sample", "run", initial=done)
    chunks = 0
    warned = set()
    dt = plan.sample_dt
    try:
        ends = [int(round(g["end_s"] / sc.run.sample_interval_s)) for g in plan.segments]
        while done < plan.n_samples:
            seg = next(j for j, e in enumerate(ends) if e > done)
            k = min(sc.run.chunk_samples, ends[seg] - done)      # a chunk never crosses a change of the flow
            t0 = done * dt
            r = stepper.advance(P, U, t0=t0, record_dt=dt, n_records=k, flow=plan.flow, streams=streams,
                                status=status, max_deformation=sc.run.max_deformation, step=plan.steps[seg])
            for e in range(n_real):
                if r.status[e, 0] != OK and status[e, 0] == OK:
                    status[e] = r.status[e]
            de, da = expansion_errors(plan, r.u, r.sigma)
            for msg in apply_energy_monitor(plan, r, t0, status, de, warned):
                _warn(msg)
            da[~np.isfinite(de)] = np.nan
            theta, amps = _observe(plan, r.u)
            t_s = (t0 + dt * (np.arange(k) + 1)) * plan.t_kappa_s
            done += k
            writer.append(t_s, theta, amps, r.sigma, _segment_index(plan, t_s), r.u, step=done, u=U,
                          rng_states=[g.bit_generator.state for g in streams], status=status,
                          extras={"energy_expansion_error": de, "area_expansion_error": da})
            if bar:
                bar.update(k)
            chunks += 1
            if np.all(status[:, 0] != OK):
                break
            if stop_after_chunks is not None and chunks >= stop_after_chunks and done < plan.n_samples:
                writer.close()
                return writer.partial_path
        records = _read_partial(writer.partial_path)
        summary = analyse(plan, records, status)
        out = writer.finish(summary, drop=() if plan.keep_modes else ("modes",))
    except BaseException:
        writer.close()
        raise
    finally:
        if bar:
            bar.close()
    _raise_if_failed(plan, records, status, out)
    return out


def _warn(msg: str) -> None:
    """A run's notice on stderr (one line)."""
    import sys

    print(f"harmonicvesicle: {msg}", file=sys.stderr)


def _raise_if_failed(plan: RunPlan, records: dict, status: np.ndarray, path: Path) -> None:
    stopped = status[:, 0] != OK
    step = plan.steps[0] if math.isfinite(plan.steps[0]) else plan.sample_dt
    if np.all(stopped):
        why = status_message(status[0], step, plan.scene.run.max_deformation, 0)
        raise RunFailedError(f"every realisation stopped ({why or 'see realization_status'}"
                             f"{'; and others' if len(status) > 1 else ''}); the records up to then are in {path}",
                             path)
    if not np.any(np.isfinite(records["theta"])):
        raise RunFailedError(f"no finite record: the run produced no usable state; see {path}", path)


def _read_partial(part: Path) -> dict:
    """The records of the partial file as (realization, time, ...) arrays."""
    import xarray as xr

    with xr.open_dataset(part, decode_times=False, mask_and_scale=True) as ds:
        out = {"time": ds["time"].values.astype(float),
               "theta": ds["theta"].transpose("realization", "time").values,
               "A": ds["A"].transpose("realization", "time", "q").values,
               "tension": ds["tension"].transpose("realization", "time").values}
        for name, *_ in EXTRA_RECORDS:
            if name in ds:
                out[name] = ds[name].transpose("realization", "time").values
        if "modes" in ds:
            out["u"] = ds["modes"].transpose("realization", "time", "mode").values
    return out


def _tau_s(sc: Scene) -> float:
    """tau = S Lambda/(2 omega) = 7 sqrt(pi) (23 lambda + 32) eta r0^3/(72 sqrt(10) kappa sqrt(Delta)), in s."""
    lam = sc.vesicle.viscosity_contrast
    return 7 * math.sqrt(math.pi) * (23 * lam + 32) * sc.t_kappa_s / (72 * math.sqrt(10) *
                                                                       math.sqrt(sc.vesicle.excess_area))


REGIME_CLASSES = (TT, TR, TU)       # the classes of the ensemble summaries and of the regime fractions


def _flags(names: dict) -> dict:
    return {"flag_values": np.array(sorted(names), dtype=np.int32),
            "flag_meanings": " ".join(names[k] for k in sorted(names))}


def _window(t: np.ndarray, g: dict, skip_fraction: float) -> np.ndarray:
    """The records of a segment that its statistics use: after ``skip_fraction`` of it, to its end (as
    report.analysis_window)."""
    skip = g["start_s"] + skip_fraction * (g["end_s"] - g["start_s"])
    return (t > skip + 1e-9) & (t <= g["end_s"] + 1e-9)


def _nanmean(x, axis=0):
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore"):
        n = np.sum(np.isfinite(x), axis=axis)
        tot = np.nansum(x, axis=axis)
        return np.where(n > 0, tot / np.maximum(n, 1), np.nan)


def _ensemble_summaries(plan, regime, th_mean, th_rms, period, sig_mean, A_mean, A_fluct, fractions, dwells, nq):
    """Per segment and regime class: means over the realisations in that class (never pooled across
    regimes), their number and the spread of their periods; the fractions and dwells over all."""
    from harmonicvesicle.observe import equilibrium_section_spectrum, thermal_spectrum

    sc = plan.scene
    n_real, n_seg = regime.shape
    n_cls = len(REGIME_CLASSES)
    q = np.arange(nq)
    kT_over_kappa = 1.0 / sc.vesicle.bending_rigidity_kT
    r0 = sc.vesicle.radius_um

    def full(shape, value=np.nan, dtype=float):
        return np.full(shape, value, dtype=dtype)

    cs = (n_seg, n_cls)
    e_count = np.zeros(cs, dtype=np.int32)
    e_th_mean, e_th_rms, e_period, e_period_std, e_sig = full(cs), full(cs), full(cs), full(cs), full(cs)
    e_period_n = np.zeros(cs, dtype=np.int32)
    e_A_mean, e_A_fluct, e_eps, e_proj = full(cs + (nq,)), full(cs + (nq,)), full(cs + (nq,)), full(cs + (nq,))
    e_frac = full(cs)
    e_dwell_mean, e_dwell_n = full(cs), np.zeros(cs, dtype=np.int32)
    for j in range(n_seg):
        e_frac[j] = _nanmean(fractions[:, j], axis=0)
        for k, c in enumerate(REGIME_CLASSES):
            mem = regime[:, j] == c
            e_count[j, k] = int(mem.sum())
            d = [dwells[e, j][1][(dwells[e, j][0] == c) & ~dwells[e, j][2]] for e in range(n_real) if (e, j) in dwells]
            d = np.concatenate(d) if d else np.zeros(0)
            e_dwell_n[j, k] = d.size
            if d.size:
                e_dwell_mean[j, k] = float(d.mean())
            if not mem.any():
                continue
            e_th_mean[j, k], e_th_rms[j, k] = th_mean[mem, j].mean(), th_rms[mem, j].mean()
            per = period[mem, j][np.isfinite(period[mem, j])]
            e_period_n[j, k] = per.size
            if per.size:
                e_period[j, k] = float(per.mean())
            if per.size >= 2:
                e_period_std[j, k] = float(per.std(ddof=1))
            e_sig[j, k] = float(sig_mean[mem, j].mean())
            e_A_mean[j, k], e_A_fluct[j, k] = A_mean[mem, j].mean(axis=0), A_fluct[mem, j].mean(axis=0)
            if sc.model.noise and math.isfinite(e_sig[j, k]):
                with np.errstate(invalid="ignore", divide="ignore"):
                    e_eps[j, k, 2:] = thermal_spectrum(q[2:], r0, kT_over_kappa, 1.0, e_sig[j, k])
                    e_proj[j, k] = equilibrium_section_spectrum(plan.problem.modes, r0, kT_over_kappa, 1.0,
                                                                e_sig[j, k], nq - 1)

    return (e_count, e_th_mean, e_th_rms, e_period, e_period_std, e_period_n, e_sig, e_A_mean, e_A_fluct, e_eps,
            e_proj, e_frac, e_dwell_mean, e_dwell_n)


def _mode_summaries(plan, rec, regime, out, per_regime, nq):
    """From the stored modes: the simulated 3D spectrum projected onto the section (per realisation and
    per regime class) and contour snapshots of realisation 0; added to ``out``."""
    sc = plan.scene
    segs = plan.segments
    t = rec["time"]
    n_real, n_seg = regime.shape
    skip = sc.run.analysis_skip_fraction
    r0 = sc.vesicle.radius_um
    rs, cs = (n_real, n_seg), (n_seg, len(REGIME_CLASSES))
    RSQ, SCQ = ("realization", "segment", "q"), ("segment", "regime_class", "q")

    def full(shape, value=np.nan, dtype=float):
        return np.full(shape, value, dtype=dtype)

    from harmonicvesicle.observe import equatorial_radius, projected_section_spectrum

    proj_sim = full(rs + (nq,))
    e_proj_sim = full(cs + (nq,))
    n_snap = 4
    phi = np.linspace(0.0, 2 * math.pi, 128, endpoint=False)
    snaps = np.full((n_seg, n_snap, phi.size), np.nan)
    snap_t = np.full((n_seg, n_snap), np.nan)
    for j, g in enumerate(segs):
        sel = _window(t, g, skip)
        if sel.sum() >= 4:
            for e in range(n_real):
                uu = rec["u"][e, sel, :]
                if np.all(np.isfinite(uu)):
                    var = (uu ** 2).mean(axis=0) - uu.mean(axis=0) ** 2
                    proj_sim[e, j] = projected_section_spectrum(plan.problem.modes, var, r0, nq - 1)
            for k, c in enumerate(REGIME_CLASSES):
                mem = (regime[:, j] == c) & np.all(np.isfinite(proj_sim[:, j]), axis=-1)
                if mem.any():
                    e_proj_sim[j, k] = proj_sim[mem, j].mean(axis=0)
        for k, frac in enumerate((0.25, 0.5, 0.75, 1.0)):
            tk = g["start_s"] + frac * (g["end_s"] - g["start_s"])
            i = int(np.argmin(np.abs(t - tk)))
            if np.all(np.isfinite(rec["u"][0, i])):
                snaps[j, k] = equatorial_radius(plan.problem.modes, rec["u"][0, i], phi, r0)
                snap_t[j, k] = t[i]
    out["eps_projected_simulated"] = (RSQ, proj_sim, {
        "long_name": "the simulated 3D mode variances <u^2> - <u>^2 of the realisation over the segment "
                     "projected exactly onto the section: the fluctuation <|r_q - <r_q>|^2> about the centroid "
                     "(mode covariances left out)", "units": "um2"})
    out["ensemble_eps_projected_simulated"] = (SCQ, e_proj_sim, {
        "long_name": "eps_projected_simulated" + per_regime, "units": "um2"})
    out["contour_radius"] = (("segment", "snapshot", "phi"), snaps,
                             {"long_name": "equatorial radius r(pi/2, phi) from the 3D origin of realisation 0 "
                                           "at 1/4, 1/2, 3/4 and the end of each segment", "units": "um"})
    out["contour_phi"] = (("phi",), phi, {"long_name": "azimuth of the contour samples", "units": "rad"})
    out["contour_time"] = (("segment", "snapshot"), snap_t, {"long_name": "time of the contour snapshot",
                                                             "units": "s"})


def analyse(plan: RunPlan, rec: dict, status: np.ndarray) -> dict:
    """Per-realisation, per-segment statistics of the recorded observables, the intermittency of each
    stretch, and ensemble summaries per regime: (dims, values, attrs) per variable.

    Per realisation and segment (dims (realization, segment[, q]); the segment's analysis window,
    after ``run.analysis_skip_fraction`` of it; a realisation with a non-finite record in the window
    gets NaN and the undetermined regime): the experiments' regime, the steady-negative-inclination
    flag, theta mean and rms, the period with its spread, method and reason
    (:func:`harmonicvesicle.observe.section.stretch_period`), both period estimates, the turns of the axis,
    mean tension, A_q mean and fluctuation, eps(q) with the realisation's tension, the projected
    spectra; the rule on windows of ``run.regime_window_periods`` flow periods: fractions of time in
    TT, TR, TU, switches, dwell times. Ensemble summaries (dims (segment, regime_class[, q])): means over
    the realisations whose segment regime is that class (never pooled across regimes), their number,
    the spread of their periods; the fractions and dwell times over all realisations.
    """
    from harmonicvesicle.observe import (PERIOD_METHODS, PERIOD_REASONS, equilibrium_section_spectrum, summarize_stretch,
                          thermal_spectrum)

    sc = plan.scene
    segs = plan.segments
    t = rec["time"]
    theta = rec["theta"]           # (n_real, n_t)
    A = rec["A"]                   # (n_real, n_t, nq)
    tension = rec["tension"]
    n_real = theta.shape[0]
    nq = A.shape[2]
    q = np.arange(nq)
    n_seg = len(segs)
    n_cls = len(REGIME_CLASSES)
    dt = sc.run.sample_interval_s
    skip = sc.run.analysis_skip_fraction
    alpha = sc.run.period_significance
    kT_over_kappa = 1.0 / sc.vesicle.bending_rigidity_kT
    r0 = sc.vesicle.radius_um
    window_s = np.array([sc.run.regime_window_periods * sc.flow_period_s(j) for j in range(n_seg)])

    def full(shape, value=np.nan, dtype=float):
        return np.full(shape, value, dtype=dtype)

    rs = (n_real, n_seg)
    regime = full(rs, UNDETERMINED, np.int32)
    negative = np.zeros(rs, dtype=bool)
    th_mean, th_rms, period, spread = full(rs), full(rs), full(rs), full(rs)
    method = np.zeros(rs, dtype=np.int32)
    reason = full(rs, 5, np.int32)                    # not_finite until measured
    p_wind, p_spec, p_val, turns = full(rs), full(rs), full(rs), full(rs)
    sig_mean = full(rs)
    A_mean, A_fluct = full(rs + (nq,)), full(rs + (nq,))
    eps, proj = full(rs + (nq,)), full(rs + (nq,))
    fractions = full(rs + (n_cls,))
    frac_neg = full(rs)
    switches = np.zeros(rs, dtype=np.int32)
    win_len = full(n_seg)
    win_count = np.zeros(n_seg, dtype=np.int32)
    win_labels, dwells = {}, {}
    for j, g in enumerate(segs):
        sel = _window(t, g, skip)
        if sel.sum() < 4:
            reason[:, j] = 4                          # too_short
            continue
        for e in range(n_real):
            th, Ae = theta[e, sel], A[e, sel]
            if not (np.all(np.isfinite(th)) and np.all(np.isfinite(Ae))):
                continue
            w = window_s[j] if math.isfinite(window_s[j]) else sel.sum() * dt
            summ = summarize_stretch(th, Ae, dt, window=w, alpha=alpha)
            regime[e, j], negative[e, j] = summ.regime, summ.steady_negative
            th_mean[e, j], th_rms[e, j] = summ.theta_mean, summ.theta_rms
            period[e, j], spread[e, j] = summ.period, summ.period_spread
            method[e, j], reason[e, j] = summ.period_method, summ.period_reason
            p_wind[e, j], p_spec[e, j], p_val[e, j] = summ.period_winding, summ.period_spectral, summ.period_p_value
            turns[e, j] = summ.axis_turns
            A_mean[e, j], A_fluct[e, j] = summ.mean_spectrum, summ.fluctuation_spectrum
            sig_mean[e, j] = float(np.mean(tension[e, sel]))
            iw = summ.windows
            fractions[e, j], frac_neg[e, j], switches[e, j] = iw.fractions, iw.fraction_negative, iw.n_switches
            win_len[j], win_count[j] = iw.window, iw.labels.size
            win_labels[e, j] = iw.labels
            dwells[e, j] = (iw.dwell_regime, iw.dwell_time, iw.dwell_censored)
            if sc.model.noise and math.isfinite(sig_mean[e, j]):
                with np.errstate(invalid="ignore", divide="ignore"):
                    eps[e, j, 2:] = thermal_spectrum(q[2:], r0, kT_over_kappa, 1.0, sig_mean[e, j])
                    proj[e, j] = equilibrium_section_spectrum(plan.problem.modes, r0, kT_over_kappa, 1.0,
                                                              sig_mean[e, j], nq - 1)
    n_win = max([1] + [v.size for v in win_labels.values()])
    n_dwell = max([1] + [v[0].size for v in dwells.values()])
    window_regime = full(rs + (n_win,), UNDETERMINED, np.int32)
    dwell_regime = full(rs + (n_dwell,), UNDETERMINED, np.int32)
    dwell_time = full(rs + (n_dwell,))
    dwell_censored = np.zeros(rs + (n_dwell,), dtype=bool)
    dwell_count = np.zeros(rs, dtype=np.int32)
    dwell_mean = full(rs + (n_cls,))
    for (e, j), lab in win_labels.items():
        window_regime[e, j, :lab.size] = lab
        reg, dur, cen = dwells[e, j]
        dwell_regime[e, j, :reg.size], dwell_time[e, j, :reg.size], dwell_censored[e, j, :reg.size] = reg, dur, cen
        dwell_count[e, j] = reg.size
        for k, c in enumerate(REGIME_CLASSES):
            d = dur[(reg == c) & ~cen]
            if d.size:
                dwell_mean[e, j, k] = float(d.mean())

    (e_count, e_th_mean, e_th_rms, e_period, e_period_std, e_period_n, e_sig, e_A_mean, e_A_fluct, e_eps, e_proj,
     e_frac, e_dwell_mean, e_dwell_n) = _ensemble_summaries(plan, regime, th_mean, th_rms, period, sig_mean, A_mean,
                                                            A_fluct, fractions, dwells, nq)

    flags = flag_attrs()
    reasons, methods = _flags(PERIOD_REASONS), _flags(PERIOD_METHODS)
    rule = (f"after {skip:g} of the segment; rms > pi/5 TU, else mean > rms TT, else TR")
    per_regime = "; mean over the realisations whose segment regime is that class (NaN where none)"
    RE = RS = ("realization", "segment")
    RSQ = ("realization", "segment", "q")
    SC, SCQ = ("segment", "regime_class"), ("segment", "regime_class", "q")
    out = {
        "regime_class": (("regime_class",), np.array(REGIME_CLASSES, dtype=np.int32),
                         {"long_name": "regime class of the ensemble summaries and of the regime fractions",
                          "units": "1", **flags}),
        "regime": (RE, regime, {"long_name": f"regime by the experiments' rule on theta over the segment ({rule})",
                                "units": "1", **flags}),
        "steady_negative_inclination": (RS, negative, {
            "long_name": "steady state with negative inclination: TR by the rule, mean(theta) < -rms(theta) and no "
                         "significant spectral peak of theta or A_2 (the rule has no class for it)", "units": "1"}),
        "theta_mean": (RS, th_mean, {"long_name": "mean inclination theta", "units": "rad"}),
        "theta_rms": (RS, th_rms, {"long_name": "rms deviation of theta from its mean", "units": "rad"}),
        "period": (RS, period, {
            "long_name": "oscillation period as the experiments define it: TU one revolution of the major axis "
                         "(2 pi; the halved A_2 frequency) from the winding of theta, 2 x duration / turns; TR 1/f of "
                         "the significant multitaper spectral peak of theta or A_2 against the local red-noise "
                         f"floor (false-alarm probability {alpha:g}); NaN with period_reason", "units": "s"}),
        "period_spread": (RS, spread, {"long_name": "standard deviation of the individual revolutions (TU)",
                                       "units": "s"}),
        "period_method": (RS, method, {"long_name": "how the period was obtained", "units": "1", **methods}),
        "period_reason": (RS, reason, {"long_name": "why the period is what it is (measured, or why NaN)",
                                       "units": "1", **reasons}),
        "period_winding": (RS, p_wind, {"long_name": "time per revolution from the winding of theta, 2 x duration / "
                                                     "turns (whatever the regime; NaN below one revolution)",
                                        "units": "s"}),
        "period_spectral": (RS, p_spec, {"long_name": "period from the significant spectral peak of theta or A_2 "
                                                      "(frequency halved in TU; whatever the regime; NaN without a "
                                                      "significant peak)", "units": "s"}),
        "period_p_value": (RS, p_val, {"long_name": "false-alarm probability of the spectral peak (the smaller of "
                                                    "theta's and A_2's when neither is significant)", "units": "1"}),
        "axis_turns": (RS, turns, {"long_name": "net turns of the major axis by pi over the analysis window (wraps "
                                                "of theta)", "units": "1"}),
        "tension_mean": (RS, sig_mean, {"long_name": "mean tension sigma r0^2/kappa", "units": "1"}),
        "A_mean": (RSQ, A_mean, {"long_name": "mean contour harmonic <A_q> over the segment", "units": "um"}),
        "A_fluctuation": (RSQ, A_fluct, {"long_name": "fluctuation spectrum <(A_q - <A_q>)^2> over the segment",
                                         "units": "um2"}),
        "eps_thermal": (RSQ, eps, {"long_name": "thermal prediction r0^2 kT/(kappa (q-1)(q+2)[q(q+1) + sigma r0^2/"
                                                "kappa]) with the realisation's mean tension", "units": "um2"}),
        "eps_projected": (RSQ, proj, {"long_name": "the thermal 3D spectrum kT/(kappa (l-1)(l+2)[l(l+1) + sigma "
                                                   "r0^2/kappa]) of the truncation projected exactly onto the section: "
                                                   "<|r_q|^2> about the centroid, with the realisation's mean tension",
                                      "units": "um2"}),
        "regime_window_s": (("segment",), win_len, {
            "long_name": f"length of the windows of the intermittency analysis: about "
                         f"{sc.run.regime_window_periods:g} flow periods 2 pi/omega (2 pi/s without vorticity), "
                         "adjusted to tile the analysis window", "units": "s"}),
        "regime_window_count": (("segment",), win_count, {"long_name": "number of windows", "units": "1"}),
        "window_regime": (("realization", "segment", "window"), window_regime, {
            "long_name": "the experiments' rule on each window (undetermined beyond regime_window_count)",
            "units": "1", **flags}),
        "regime_fraction": (("realization", "segment", "regime_class"), fractions, {
            "long_name": "fraction of the windows (of the time) in each regime class", "units": "1"}),
        "negative_inclination_fraction": (RS, frac_neg, {
            "long_name": "fraction of the windows that the rule calls TR with mean(theta) < -rms(theta) (steady "
                         "negative inclination; part of the TR fraction)", "units": "1"}),
        "regime_switches": (RS, switches, {"long_name": "changes of the window regime between consecutive windows",
                                           "units": "1"}),
        "dwell_count": (RS, dwell_count, {"long_name": "number of dwells (runs of windows in one regime)",
                                          "units": "1"}),
        "dwell_regime": (("realization", "segment", "dwell"), dwell_regime, {
            "long_name": "regime of each dwell, in order (undetermined beyond dwell_count)", "units": "1", **flags}),
        "dwell_time": (("realization", "segment", "dwell"), dwell_time, {
            "long_name": "duration of each dwell, a whole number of windows (NaN beyond dwell_count)", "units": "s"}),
        "dwell_censored": (("realization", "segment", "dwell"), dwell_censored, {
            "long_name": "the dwell touches the start or the end of the analysis window (its true length is "
                         "longer or equal)", "units": "1"}),
        "dwell_mean": (("realization", "segment", "regime_class"), dwell_mean, {
            "long_name": "mean of the uncensored dwell times in each regime class", "units": "s"}),
        "ensemble_count": (SC, e_count, {"long_name": "number of realisations whose segment regime is that class",
                                         "units": "1"}),
        "ensemble_theta_mean": (SC, e_th_mean, {"long_name": "mean inclination" + per_regime, "units": "rad"}),
        "ensemble_theta_rms": (SC, e_th_rms, {"long_name": "rms deviation of theta" + per_regime, "units": "rad"}),
        "ensemble_period": (SC, e_period, {"long_name": "period" + per_regime + " and a finite period",
                                           "units": "s"}),
        "ensemble_period_std": (SC, e_period_std, {"long_name": "standard deviation (ddof 1) of the periods of "
                                                                "those realisations", "units": "s"}),
        "ensemble_period_count": (SC, e_period_n, {"long_name": "realisations in the class with a finite period",
                                                   "units": "1"}),
        "ensemble_tension_mean": (SC, e_sig, {"long_name": "mean tension sigma r0^2/kappa" + per_regime,
                                              "units": "1"}),
        "ensemble_A_mean": (SCQ, e_A_mean, {"long_name": "mean contour harmonic <A_q>" + per_regime, "units": "um"}),
        "ensemble_A_fluctuation": (SCQ, e_A_fluct, {"long_name": "fluctuation spectrum <(A_q - <A_q>)^2>, each "
                                                                 "realisation's own, averaged" + per_regime,
                                                    "units": "um2"}),
        "ensemble_eps_thermal": (SCQ, e_eps, {"long_name": "thermal prediction eps(q) with the class's mean tension",
                                              "units": "um2"}),
        "ensemble_eps_projected": (SCQ, e_proj, {"long_name": "the thermal 3D spectrum projected onto the section, "
                                                              "with the class's mean tension", "units": "um2"}),
        "ensemble_regime_fraction": (SC, e_frac, {"long_name": "fraction of the time in each regime class, mean over "
                                                               "all realisations (the windows' rule)", "units": "1"}),
        "ensemble_dwell_mean": (SC, e_dwell_mean, {"long_name": "mean uncensored dwell time in each regime class, "
                                                                "over the dwells of all realisations", "units": "s"}),
        "ensemble_dwell_count": (SC, e_dwell_n, {"long_name": "number of uncensored dwells in each regime class",
                                                 "units": "1"}),
        "realization_status": (("realization",), status[:, 0].astype(np.int32),
                               {"long_name": "how the realisation's integration ended", "units": "1",
                                "flag_values": np.array([int(c) for c in Status], dtype=np.int32),
                                "flag_meanings": " ".join(c.name.lower() for c in Status)}),
    }
    if "energy_expansion_error" in rec:
        de = np.abs(rec["energy_expansion_error"])
        with np.errstate(invalid="ignore"):
            worst = np.where(np.any(np.isfinite(de), axis=1), np.nanmax(np.where(np.isfinite(de), de, -1.0), axis=1),
                             np.nan)
        out["energy_expansion_error_max"] = (("realization",), worst, {
            "long_name": "largest |energy_expansion_error| over the realisation's samples (energy monitor)",
            "units": "kT"})
    if "u" in rec:
        _mode_summaries(plan, rec, regime, out, per_regime, nq)
    return out
