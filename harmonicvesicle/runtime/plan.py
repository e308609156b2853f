"""The run plan: everything a run does, decided once from the scene.

Stage: runtime. :func:`make_plan` is the only function of the run that reads a scene; the loop,
the monitors, the writer and the analysis read the :class:`RunPlan` (and the analysis only its
:class:`~harmonicvesicle.analysis.AnalysisSpec`). Decided here: the truncation key and kernel, the
bound model, the stepper (from the solvers' registry) and its step per flow segment (chosen by
accuracy, :mod:`harmonicvesicle.runtime.step_choice`), sampling and chunks, the energy monitor,
the output schema and its size. May import config, kernels, model, solvers, stokes, analysis, io.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from harmonicvesicle import __version__
from harmonicvesicle.analysis import AnalysisSpec
from harmonicvesicle.config import Scene, SceneQuantities
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io import record_bytes
from harmonicvesicle.kernels import announce_compilation, kernel_for
from harmonicvesicle.model import (functional, geometry_tables, model_drift, noisy_grid_tolerance, problem_from_kernel,
                                  sphere_state)
from harmonicvesicle.model.spectral import exact_grid
from harmonicvesicle.runtime.monitors import EXTRA_RECORDS, EnergyMonitor
from harmonicvesicle.runtime.step_choice import cached_accuracy_step
from harmonicvesicle.solvers import STEPPERS, FlowProtocol, Status, choose_stepper
from harmonicvesicle.stokes import stepper as boundary_integral   # registers the exact-hydrodynamics stepper


@dataclass(frozen=True)
class RunPlan:
    """Everything a run does, decided once from the scene; every later stage reads this, not the scene."""

    key: object                 # the truncation key (codegen.keys.TruncationKey)
    kernel: object
    problem: object             # model.SpectralProblem bound to the vesicle
    flow: FlowProtocol          # in units of 1/t_kappa, times in t_kappa
    stepper: str                # a name in solvers.STEPPERS
    steps: tuple                # per flow segment, t_kappa (NaN for the adaptive steppers: they choose their own)
    step_choice: tuple          # per flow segment: how its step was chosen (pilot measurements)
    sample_dt: float            # t_kappa between records
    sample_interval_s: float    # the same in s
    n_samples: int
    chunk_samples: int          # records per chunk (a chunk never crosses a change of the flow)
    n_realizations: int
    seed: int
    max_deformation: float      # validity bound on max |r/r0 - 1|
    t_kappa_s: float
    tau_s: float
    radius_um: float
    excess_area: float
    noise: bool
    segments: tuple             # per flow segment: start_s, end_s, rates, S, Lambda (NaN without strain), label
    monitor: EnergyMonitor
    analysis: AnalysisSpec
    output_path: Path
    q_obs: int
    keep_modes: bool            # the final file keeps the mode amplitudes
    max_size_gb: float
    attrs: dict                 # global attributes of the output file
    bytes_partial: int          # size of the record file while running
    bytes_final: int            # upper bound of the final file (uncompressed)

    @property
    def bytes_total(self) -> int:
        return self.bytes_partial + self.bytes_final

    def segment_ends(self) -> list:
        """The record index at which each flow segment ends."""
        return [int(round(g["end_s"] / self.sample_interval_s)) for g in self.segments]


def _bind_model(scene: Scene, q: SceneQuantities, kernel):
    """The problem bound to the vesicle and the exact-geometry tables of its energy monitor."""
    grid_tol = noisy_grid_tolerance(scene.run.step_tolerance_relative) if q.thermal > 0 else None
    try:
        problem = problem_from_kernel(kernel, viscosity_contrast=scene.vesicle.viscosity_contrast,
                                      thermal=q.thermal, excess_area=scene.vesicle.excess_area,
                                      energy=q.energy_model, membrane_viscosity=scene.membrane_viscosity_group,
                                      grid_tolerance=grid_tol)
        if problem.exact:
            return problem, problem.geometry
        try:
            grid = exact_grid(problem, grid_tol)
        except ValueError:         # the monitor of a run far beyond its validity: the default rule
            grid = None            # (the exact values of shapes that are not radial graphs are NaN)
        return problem, geometry_tables(problem.modes, *(grid or (None, None)))
    except ValueError as exc:
        raise ParameterError("vesicle.excess_area", scene.vesicle.excess_area, None,
                             f"vesicle.excess_area = {scene.vesicle.excess_area:g}: {exc}; the shape is beyond a "
                             "radial graph r(theta, phi) of this model") from None


def _bind_boundary_integrals(scene: Scene, problem):
    """The boundary-integral problem of model.hydrodynamics = "exact": the grid degree given, or chosen by
    model.stokes_tolerance at the start shape in the first segment's flow (stokes.stepper.choose_degree)."""
    m, tk = scene.model, scene.t_kappa_s
    p, err = m.stokes_degree, math.nan
    if not p:
        seg = next((f for f in scene.flow if f.strain_rate_per_s > 0 or f.vorticity_per_s > 0), scene.flow[0])
        p, err = boundary_integral.choose_degree(problem, sphere_state(problem), seg.strain_rate_per_s * tk,
                                                 seg.vorticity_per_s * tk, scene.vesicle.viscosity_contrast,
                                                 m.stokes_tolerance)
    return boundary_integral.bind(problem, p=p, viscosity_contrast=scene.vesicle.viscosity_contrast,
                                  degree_error=err, time_order=m.stokes_time_order,
                                  time_tolerance=m.stokes_time_tolerance)


def _choose_steps(scene: Scene, tk: float, problem, flow: FlowProtocol, stepper: str, dt: float,
                  cache_dir: str | None = None):
    """Per flow segment the step (t_kappa) and how it was chosen (the pilots' choice read from their cache
    where the same pilot ran before: step_choice.cached_accuracy_step)."""
    if stepper == boundary_integral.NAME:
        if scene.run.step_s is not None:
            return tuple(scene.run.step_s / tk for _ in scene.flow), tuple({"rule": "run.step_s"} for _ in scene.flow)
        rule = {"rule": f"stability: min({boundary_integral.MAX_STEP:g}, Delta/2, {boundary_integral.FLOW_STEP:g}/(s + "
                        "|omega|)) t_kappa, dividing the sample interval"}
        return (tuple(boundary_integral.stable_step(scene.vesicle.excess_area, s, w, dt)
                      for s, w in zip(flow.strain_rate, flow.vorticity)), tuple(dict(rule) for _ in scene.flow))
    if not STEPPERS[stepper].stochastic:
        return tuple(math.nan for _ in scene.flow), tuple({"rule": "adaptive"} for _ in scene.flow)
    if scene.run.step_s is not None:
        return tuple(scene.run.step_s / tk for _ in scene.flow), tuple({"rule": "run.step_s"} for _ in scene.flow)
    pilots = {}             # one pilot per distinct flow (a protocol may return to an earlier flow)
    spent = {}              # the run's time in each distinct flow (t_kappa): the noisy pilot is never longer
    for seg, s, w in zip(scene.flow, flow.strain_rate, flow.vorticity):
        spent[s, w] = spent.get((s, w), 0.0) + seg.duration_s / tk
    for s, w in zip(flow.strain_rate, flow.vorticity):
        if (s, w) not in pilots:
            pilots[s, w] = cached_accuracy_step(problem, float(s), float(w), cache_dir=cache_dir, record_dt=dt,
                                                stepper=stepper, tol_theta=scene.run.step_tolerance_rad,
                                                tol_relative=scene.run.step_tolerance_relative,
                                                ensemble=scene.run.ensemble, duration=spent[s, w])[:2]
    picked = [pilots[s, w] for s, w in zip(flow.strain_rate, flow.vorticity)]
    return tuple(p[0] for p in picked), tuple(p[1] for p in picked)


def _analysis_spec(scene: Scene, q: SceneQuantities, problem) -> AnalysisSpec:
    segments = q.segments
    return AnalysisSpec(
        segments=segments, sample_interval_s=scene.run.sample_interval_s,
        skip_fraction=scene.run.analysis_skip_fraction, period_significance=scene.run.period_significance,
        window_s=tuple(scene.run.regime_window_periods * p for p in q.flow_periods_s),
        window_periods=scene.run.regime_window_periods, thermal=scene.model.noise,
        kT_over_kappa=1.0 / scene.vesicle.bending_rigidity_kT, radius_um=scene.vesicle.radius_um,
        modes=problem.modes, status_codes=tuple((int(c), c.name.lower()) for c in Status))


def _file_attrs(scene: Scene, q: SceneQuantities, kernel, problem, stepper, steps, choice, monitor_geometry) -> dict:
    tk = q.t_kappa_s
    grid = f"{monitor_geometry[0].shape[1]} x {monitor_geometry[1].shape[2]}"
    return {
        "title": f"harmonicvesicle run: {scene.name or Path(scene.output.path).stem}",
        "scene": q.stored_json,
        "harmonicvesicle_version": __version__,
        "kernel": os.path.basename(kernel.path),
        "kernel_inputs": json.dumps(kernel.inputs, sort_keys=True),
        "integrator": stepper,
        "integrator_description": STEPPERS[stepper].description,
        "step_s": json.dumps([h * tk if math.isfinite(h) else "adaptive" for h in steps]),
        "step_choice": json.dumps(choice),
        "t_kappa_s": tk,
        "tau_s": q.tau_s,
        "segment_labels": json.dumps([g["label"] for g in q.segments]),
        "n_modes": problem.n_modes,
        "energy_model": (f"exact geometry (quadrature on a {grid} Gauss-Legendre x Fourier grid)" if problem.exact
                         else f"expanded to order {scene.model.energy_order} in the modes"),
        "energy_monitor": (f"exact geometry on a {grid} grid; bound {scene.run.max_energy_error_kT:g} kT, action "
                           f"{scene.run.energy_error_action if not problem.exact else 'none (exact energy)'}"),
        "hydrodynamics": _hydrodynamics_attr(scene, problem),
        "source": "harmonicvesicle run",
        **({"membrane_viscosity_Pa_s_m": scene.vesicle.membrane_viscosity_Pa_s_m,       # eta_m and eta_m/(eta r0)
            "membrane_viscosity_group": scene.membrane_viscosity_group}
           if scene.vesicle.membrane_viscosity_Pa_s_m else {}),
    }


def _hydrodynamics_attr(scene: Scene, problem) -> str:
    h = scene.model.hydrodynamics
    if h != "exact":
        return f"{h} order (spectral model)"
    err = getattr(problem, "degree_error", math.nan)
    how = (f"chosen by model.stokes_tolerance = {scene.model.stokes_tolerance:g}: the modes' rates differ from "
           f"those at p + 2 by {err:.2g} relative" if math.isfinite(err) else "model.stokes_degree")
    order = ("second order in time (Richardson, steps h and h/2)" if problem.time_order == 2
             else "first order in time")
    tol = getattr(problem, "time_tolerance", 0.0)
    if tol > 0:
        order += (f", the step of each record interval halved from the stability step until h and h/2 agree within "
                  f"model.stokes_time_tolerance = {tol:g}")
    return (f"exact: boundary integrals on a grid of degree p = {problem.p} ({how}), {order}, the modes read back "
            "at every record")


def make_plan(scene: Scene, *, truncation=None, cache_dir: str | None = None,
              check_size_in: Path | None = None) -> RunPlan:
    """The run plan of a scene: truncation, kernel, stepper (chosen here, recorded from here), step, sizes.
    With ``check_size_in`` (the output's directory) a run whose files would exceed output.max_size_gb or the
    free space there is refused before any pilot runs."""
    q = scene.quantities()               # everything the scene implies, computed once
    key = truncation or q.truncation
    kernel = kernel_for(key, cache_dir)
    announce_compilation([model_drift, functional])   # numba's first compilation in a fresh install: say so
    problem, monitor_geometry = _bind_model(scene, q, kernel)
    if scene.model.hydrodynamics == "exact":
        problem = _bind_boundary_integrals(scene, problem)
    tk = q.t_kappa_s
    flow = FlowProtocol.segments([s.duration_s / tk for s in scene.flow],
                                 [s.strain_rate_per_s * tk for s in scene.flow],
                                 [s.vorticity_per_s * tk for s in scene.flow])
    dt = scene.run.sample_interval_s / tk
    stepper = choose_stepper(scene.model.noise, scene.model.q_max, scene.model.hydrodynamics)
    n_real = scene.run.ensemble if scene.model.noise else 1
    n_samples = int(round(q.duration_s / scene.run.sample_interval_s))
    n_extra = len(EXTRA_RECORDS)
    sizes = (n_samples * record_bytes(n_real, scene.output.q_obs, problem.n_modes, True, n_extra),
             n_samples * record_bytes(n_real, scene.output.q_obs, problem.n_modes, scene.output.modes, n_extra))
    if check_size_in is not None:           # before the pilots: a run too large is refused at once
        _refuse_oversized(*sizes, n_samples, n_real, scene.output.max_size_gb, Path(scene.output.path),
                          check_size_in)
    steps, choice = _choose_steps(scene, tk, problem, flow, stepper, dt, cache_dir)
    segs = q.segments
    monitor = EnergyMonitor(geometry=monitor_geometry, kappa_kT=scene.vesicle.bending_rigidity_kT,
                            bound_kT=scene.run.max_energy_error_kT,
                            action="none" if problem.exact else scene.run.energy_error_action,
                            energy_order=scene.model.energy_order, t_kappa_s=tk)
    q_obs = scene.output.q_obs
    return RunPlan(
        key=key, kernel=kernel, problem=problem, flow=flow, stepper=stepper, steps=steps, step_choice=choice,
        sample_dt=dt, sample_interval_s=scene.run.sample_interval_s, n_samples=n_samples,
        chunk_samples=scene.run.chunk_samples, n_realizations=n_real, seed=scene.run.seed,
        max_deformation=scene.run.max_deformation, t_kappa_s=tk, tau_s=q.tau_s,
        radius_um=scene.vesicle.radius_um, excess_area=scene.vesicle.excess_area, noise=scene.model.noise,
        segments=segs, monitor=monitor, analysis=_analysis_spec(scene, q, problem),
        output_path=Path(scene.output.path), q_obs=q_obs, keep_modes=scene.output.modes,
        max_size_gb=scene.output.max_size_gb,
        attrs=_file_attrs(scene, q, kernel, problem, stepper, steps, choice, monitor_geometry),
        bytes_partial=sizes[0], bytes_final=sizes[1])


def _refuse_oversized(bytes_partial: int, bytes_final: int, n_samples: int, n_real: int, limit: float, path: Path,
                      directory: Path) -> None:
    gb = 1e9
    need = bytes_partial + bytes_final
    what = (f"about {need / gb:.3g} GB ({bytes_partial / gb:.3g} GB of records while running, up to "
            f"{bytes_final / gb:.3g} GB final; {n_samples} samples x {n_real} realisation(s))")
    advice = "shorten the run, raise run.sample_interval_s, or lower run.ensemble or output.q_obs"
    if need > limit * gb:
        raise ParameterError("output.max_size_gb", limit, None,
                             f"the run would write {what}, more than output.max_size_gb = {limit:g}; {advice} "
                             "(or raise output.max_size_gb)")
    free = shutil.disk_usage(directory).free
    if need > free:
        raise ParameterError("output.path", str(path), None,
                             f"the run would write {what}, but only {free / gb:.3g} GB are free in {directory}; "
                             f"{advice}")
