"""The main job: run a scene, observe it as a microscope would, write netCDF.

Stage: orchestration. ``make_plan`` reads the scene once and decides
everything downstream reads (truncation key and kernel, model, stepper and
step, sampling, observers, output schema and its size); ``run_scene`` then
drives the chosen stepper from the registry (``STEPPERS[plan.stepper]``)
chunk by chunk, reduces the equatorial section of every sampled state to
theta(t) and A_q(t), and appends each chunk to the crash-safe writer with
everything needed to continue (state, status, random-stream states). At the
end the per-segment analysis (empirical regime, mean and rms theta, period by
Burg's method, mean and fluctuation spectra beside the thermal prediction and
the exact projection of the simulated 3D spectrum) is written and the file
appears atomically. A run in which every realisation stopped, or that holds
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

from . import __version__
from .errors import ParameterError
from .regimes import flag_attrs
from .integrators import (OK, STEPPERS, Status, FlowProtocol, choose_stepper, max_stable_step, realization_streams,
                          status_message)
from .scene import Scene
from .spectral import problem_from_kernel, sphere_state
from .writer import RunWriter, record_bytes


class RunFailedError(RuntimeError):
    """The run ended without a usable result (every realisation stopped, or no finite record)."""

    def __init__(self, message: str, path: Path | None = None):
        super().__init__(message)
        self.path = path


def kernel_for(key, cache_dir: str | None = None):
    """The compiled kernel of a truncation key: from the cache, or generated now (needs sympy)."""
    from codegen.runtime_loader import KernelError, find_kernel

    try:
        return find_kernel(key, cache_dir)
    except KernelError:
        from codegen.emit import emit
        from codegen.runtime_loader import load_kernel

        return load_kernel(emit(key, cache_dir), key)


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

    @property
    def bytes_total(self) -> int:
        return self.bytes_partial + self.bytes_final


def make_plan(scene: Scene, *, truncation=None, cache_dir: str | None = None) -> RunPlan:
    """The run plan of a scene: truncation, kernel, stepper (chosen here, recorded from here), step, sizes."""
    key = truncation or scene.truncation()
    kernel = kernel_for(key, cache_dir)
    problem = problem_from_kernel(kernel, viscosity_contrast=scene.vesicle.viscosity_contrast,
                                  thermal=scene.thermal, excess_area=scene.vesicle.excess_area)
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
        picked = [accuracy_step(problem, float(s), float(w), record_dt=dt, stepper=stepper,
                                tol_theta=scene.run.step_tolerance_rad, tol_relative=scene.run.step_tolerance_relative)
                  for s, w in zip(flow.strain_rate, flow.vorticity)]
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
        "source": "harmonicvesicle run",
    }
    n_modes, q_obs = problem.n_modes, scene.output.q_obs
    return RunPlan(scene, key, kernel, problem, flow, stepper, steps, choice, dt, n_samples, n_real, tk, segs, attrs,
                   scene.output.modes, n_samples * record_bytes(n_real, q_obs, n_modes, True),
                   n_samples * record_bytes(n_real, q_obs, n_modes, scene.output.modes))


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
    from .observe import regime_from_inclination, section_observables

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
    from .observe import section_observables

    sc = plan.scene
    ok = np.all(np.isfinite(u), axis=-1)
    theta = np.full(u.shape[:2], np.nan)
    amps = np.full(u.shape[:2] + (sc.output.q_obs + 1,), np.nan)
    if np.any(ok):
        obs = section_observables(plan.problem.modes, u[ok], sc.vesicle.radius_um, sc.output.q_obs)
        theta[ok] = obs.theta
        amps[ok] = obs.amplitudes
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
                                  r0_um=sc.vesicle.radius_um, overwrite=overwrite)
        U = np.repeat(sphere_state(P)[None], n_real, axis=0)
        streams = realization_streams(sc.run.seed, n_real)
        done = 0
        status = np.zeros((n_real, 3))
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=plan.n_samples, initial=done, unit="sample", desc="run")
        except ImportError:
            bar = None
    chunks = 0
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
            theta, amps = _observe(plan, r.u)
            t_s = (t0 + dt * (np.arange(k) + 1)) * plan.t_kappa_s
            done += k
            writer.append(t_s, theta, amps, r.sigma, _segment_index(plan, t_s), r.u, step=done, u=U,
                          rng_states=[g.bit_generator.state for g in streams], status=status)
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
        if "modes" in ds:
            out["u"] = ds["modes"].transpose("realization", "time", "mode").values
    return out


def _tau_s(sc: Scene) -> float:
    """tau = S Lambda/(2 omega) = 7 sqrt(pi) (23 lambda + 32) eta r0^3/(72 sqrt(10) kappa sqrt(Delta)), in s."""
    lam = sc.vesicle.viscosity_contrast
    return 7 * math.sqrt(math.pi) * (23 * lam + 32) * sc.t_kappa_s / (72 * math.sqrt(10) *
                                                                       math.sqrt(sc.vesicle.excess_area))


def analyse(plan: RunPlan, rec: dict, status: np.ndarray) -> dict:
    """Per-segment statistics of the recorded observables: (dims, values, attrs) per variable."""
    from .observe import equilibrium_section_spectrum, summarize_stretch, thermal_spectrum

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
    regime = np.full((n_real, n_seg), -1, dtype=np.int32)
    th_mean = np.full((n_real, n_seg), np.nan)
    th_rms = np.full((n_real, n_seg), np.nan)
    period = np.full((n_real, n_seg), np.nan)
    sig_mean = np.full(n_seg, np.nan)
    A_mean = np.full((n_seg, nq), np.nan)
    A_fluct = np.full((n_seg, nq), np.nan)
    eps = np.full((n_seg, nq), np.nan)
    proj = np.full((n_seg, nq), np.nan)
    dt = sc.run.sample_interval_s
    kT_over_kappa = 1.0 / sc.vesicle.bending_rigidity_kT
    r0 = sc.vesicle.radius_um
    for j, g in enumerate(segs):
        skip = g["start_s"] + sc.run.analysis_skip_fraction * (g["end_s"] - g["start_s"])
        sel = (t > skip + 1e-9) & (t <= g["end_s"] + 1e-9)
        if sel.sum() < 4:
            continue
        for e in range(n_real):
            th = theta[e, sel]
            if not np.all(np.isfinite(th)):
                continue
            summ = summarize_stretch(th, A[e, sel], dt)
            regime[e, j], th_mean[e, j], th_rms[e, j], period[e, j] = (summ.regime, summ.theta_mean, summ.theta_rms,
                                                                        summ.period)
        Aseg = A[:, sel, :]
        good = np.all(np.isfinite(Aseg), axis=(1, 2))
        if not np.any(good):
            continue
        Aseg = Aseg[good]
        A_mean[j] = Aseg.mean(axis=(0, 1))
        A_fluct[j] = ((Aseg - Aseg.mean(axis=1, keepdims=True)) ** 2).mean(axis=(0, 1))
        sig_mean[j] = float(np.nanmean(tension[good][:, sel]))
        if sc.model.noise:
            with np.errstate(invalid="ignore", divide="ignore"):
                eps[j, 2:] = thermal_spectrum(q[2:], r0, kT_over_kappa, 1.0, sig_mean[j])
                proj[j] = equilibrium_section_spectrum(plan.problem.modes, r0, kT_over_kappa, 1.0, sig_mean[j],
                                                       nq - 1)
    flags = flag_attrs()
    out = {
        "regime": (("realization", "segment"), regime,
                   {"long_name": "regime by the experiments' rule on theta over the segment (after "
                                 f"{sc.run.analysis_skip_fraction:g} of it): rms > pi/5 TU, else mean > rms TT, else TR",
                    "units": "1", **flags}),
        "theta_mean": (("realization", "segment"), th_mean, {"long_name": "mean inclination theta", "units": "rad"}),
        "theta_rms": (("realization", "segment"), th_rms,
                      {"long_name": "rms deviation of theta from its mean", "units": "rad"}),
        "period": (("realization", "segment"), period,
                   {"long_name": "oscillation period: Burg spectrum of A_2 (halved frequency in TU); NaN in TT "
                                 "(no motion) and where the spectrum has no peak", "units": "s"}),
        "tension_mean": (("segment",), sig_mean, {"long_name": "mean tension sigma r0^2/kappa", "units": "1"}),
        "A_mean": (("segment", "q"), A_mean, {"long_name": "mean contour harmonic <A_q>", "units": "um"}),
        "A_fluctuation": (("segment", "q"), A_fluct,
                          {"long_name": "fluctuation spectrum <(A_q - <A_q>)^2>", "units": "um2"}),
        "eps_thermal": (("segment", "q"), eps,
                        {"long_name": "thermal prediction r0^2 kT/(kappa (q-1)(q+2)[q(q+1) + sigma r0^2/kappa]) with "
                                      "the segment's mean tension", "units": "um2"}),
        "realization_status": (("realization",), status[:, 0].astype(np.int32),
                               {"long_name": "how the realisation's integration ended", "units": "1",
                                "flag_values": np.array([int(c) for c in Status], dtype=np.int32),
                                "flag_meanings": " ".join(c.name.lower() for c in Status)}),
    }
    if "u" in rec:
        from .observe import equatorial_radius, projected_section_spectrum

        proj_sim = np.full((n_seg, nq), np.nan)
        n_snap = 4
        phi = np.linspace(0.0, 2 * math.pi, 128, endpoint=False)
        snaps = np.full((n_seg, n_snap, phi.size), np.nan)
        snap_t = np.full((n_seg, n_snap), np.nan)
        for j, g in enumerate(segs):
            skip = g["start_s"] + sc.run.analysis_skip_fraction * (g["end_s"] - g["start_s"])
            sel = (t > skip + 1e-9) & (t <= g["end_s"] + 1e-9)
            uu = rec["u"][:, sel, :]
            good = np.all(np.isfinite(uu), axis=(1, 2))
            if sel.sum() >= 4 and np.any(good):
                var = (uu[good] ** 2).mean(axis=(0, 1)) - uu[good].mean(axis=(0, 1)) ** 2
                proj_sim[j] = projected_section_spectrum(plan.problem.modes, var, r0, nq - 1)
            for k, frac in enumerate((0.25, 0.5, 0.75, 1.0)):
                tk = g["start_s"] + frac * (g["end_s"] - g["start_s"])
                i = int(np.argmin(np.abs(t - tk)))
                if np.all(np.isfinite(rec["u"][0, i])):
                    snaps[j, k] = equatorial_radius(plan.problem.modes, rec["u"][0, i], phi, r0)
                    snap_t[j, k] = t[i]
        out["eps_projected_simulated"] = (("segment", "q"), proj_sim,
                                          {"long_name": "the simulated 3D mode variances <u^2> - <u>^2 of the segment "
                                                        "projected exactly onto the section: the fluctuation "
                                                        "<|r_q - <r_q>|^2> about the centroid (mode covariances "
                                                        "left out)", "units": "um2"})
        out["contour_radius"] = (("segment", "snapshot", "phi"), snaps,
                                 {"long_name": "equatorial radius r(pi/2, phi) from the 3D origin of realisation 0 "
                                               "at 1/4, 1/2, 3/4 and the end of each segment", "units": "um"})
        out["contour_phi"] = (("phi",), phi, {"long_name": "azimuth of the contour samples", "units": "rad"})
        out["contour_time"] = (("segment", "snapshot"), snap_t, {"long_name": "time of the contour snapshot",
                                                                 "units": "s"})
    out["eps_projected"] = (("segment", "q"), proj,
                            {"long_name": "the thermal 3D spectrum kT/(kappa (l-1)(l+2)[l(l+1) + sigma r0^2/kappa]) "
                                          "of the truncation projected exactly onto the section: <|r_q|^2> about the "
                                          "centroid, with the segment's mean tension", "units": "um2"})
    return out
