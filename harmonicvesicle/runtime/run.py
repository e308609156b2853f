"""The main job: run a scene, observe it as a microscope would, write netCDF.

Stage: runtime (the top of it). :func:`run_scene` makes the plan (:mod:`.plan`: the only read of
the scene), then drives the one loop (:mod:`.loop`) with two consumers, the crash-safe writer and
the in-memory records, and at the end writes the analysis (:mod:`harmonicvesicle.analysis`) into
the file, which appears atomically. A resumed run continues from the partial file's state and
records. A run in which every realisation stopped, or that holds no finite record, raises
:class:`RunFailedError` after its file is written. May import every stage below the runtime.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from harmonicvesicle.analysis import analyse, as_variables
from harmonicvesicle.config import Scene
from harmonicvesicle.io import RunWriter
from harmonicvesicle.runtime.loop import Chunk, LoopState, RecordBuffer, run_loop
from harmonicvesicle.runtime.monitors import EXTRA_RECORDS
from harmonicvesicle.runtime.plan import RunPlan, make_plan
from harmonicvesicle.runtime.progress import progress_bar
from harmonicvesicle.solvers import OK, status_message


class RunFailedError(RuntimeError):
    """The run ended without a usable result (every realisation stopped, or no finite record)."""

    exit_status = 1

    def __init__(self, message: str, path: Path | None = None):
        super().__init__(message)
        self.path = path


class PartialEnsembleError(RunFailedError):
    """Some realisations were lost (they stopped before the end even at the smallest retried step): the file
    is complete and its statistics rest on the others, but the run does not pass as a success unless partial
    ensembles are accepted (``accept_partial``; ``harmonicvesicle run --accept-partial``). Exit status 3."""

    exit_status = 3


def failure_summary(plan: RunPlan, status: np.ndarray) -> list[str]:
    """One line per kind of failure: how many realisations, and the first of them with its time and reason."""
    from harmonicvesicle.solvers import STATUS_NAMES

    lines = []
    stopped = np.nonzero(status[:, 0] != OK)[0]
    for code in sorted({int(status[e, 0]) for e in stopped}):
        members = [e for e in stopped if int(status[e, 0]) == code]
        first = min(members, key=lambda e: status[e, 1])
        why = status_message(status[first], plan.sample_dt, plan.max_deformation, int(first), absolute=True,
                             t_unit_s=plan.t_kappa_s, energy_order=plan.monitor.energy_order)
        lines.append(f"{len(members)} of {plan.n_realizations} realisation(s) {STATUS_NAMES.get(code, code)}; "
                     f"the first: {why}")
    return lines


def _open(plan: RunPlan, *, resume: bool, overwrite: bool):
    """The writer, the loop state and the in-memory records: fresh, or continued from the partial file."""
    records = RecordBuffer(plan, keep_modes=True)
    if resume:
        writer, saved = RunWriter.resume(plan.output_path, attrs=plan.attrs)
        streams = [np.random.default_rng() for _ in range(plan.n_realizations)]
        for g, st in zip(streams, saved.rng_states):
            g.bit_generator.state = st
        state = LoopState(np.array(saved.u, dtype=np.float64), streams, np.array(saved.status, dtype=float),
                          saved.n_records)
        rec = read_partial(writer.partial_path)
        records.load(rec)
        if rec["time"].size and "step_halvings" in rec:        # each realisation continues at its own step
            state.halvings = np.nan_to_num(rec["step_halvings"][:, -1]).astype(np.int64)
        return writer, state, records
    seg_table = [{k: g[k] for k in ("start_s", "end_s", "strain_rate_per_s", "vorticity_per_s", "S", "Lambda")}
                 for g in plan.segments]
    # the modes are always kept in the partial file (analysis: contour snapshots, simulated 3D
    # spectrum); the final file has them only when output.modes asks for them
    writer = RunWriter.create(plan.output_path, n_realizations=plan.n_realizations, mode_lm=plan.problem.modes,
                              q_obs=plan.q_obs, write_modes=True, segments=seg_table, attrs=plan.attrs,
                              r0_um=plan.radius_um, overwrite=overwrite, extra_records=EXTRA_RECORDS)
    return writer, LoopState.fresh(plan), records


def _append_to(writer: RunWriter):
    """The writer as a consumer of the loop's chunks: records and the state to resume from."""

    def consume(chunk: Chunk, state: LoopState) -> None:
        writer.append(chunk.time_s, chunk.theta, chunk.amplitudes, chunk.tension, chunk.segment, chunk.modes,
                      step=state.done, u=state.u, rng_states=[g.bit_generator.state for g in state.streams],
                      status=state.status, extras=chunk.extras)

    return consume


def _notices(chunk: Chunk, state: LoopState) -> None:
    for msg in chunk.messages:
        _warn(msg)


def run_scene(scene: Scene, *, resume: bool = False, overwrite: bool = False, progress: bool = False,
              cache_dir: str | None = None, truncation=None, stop_after_chunks: int | None = None,
              accept_partial: bool = False) -> Path:
    """Run a scene to its netCDF file; returns the path of the finished file.

    ``resume`` continues an interrupted run from its partial file (refused if the file belongs to
    another scene); ``overwrite`` replaces an existing output or an interrupted run's partial file
    (without it both are refused). ``stop_after_chunks`` stops (leaving the partial file) after that
    many chunks, for tests of interruption. Raises :class:`RunFailedError` (after writing the file)
    when every realisation stopped or no record is finite, and :class:`PartialEnsembleError` (after writing
    it) when some were lost, unless ``accept_partial``; a failed realisation is first retried at smaller
    steps (:mod:`.loop`), and every loss is reported on stderr, one line per kind of failure.
    """
    out_dir = Path(scene.output.path).parent
    plan = make_plan(scene, truncation=truncation, cache_dir=cache_dir,
                     check_size_in=None if resume else (out_dir if str(out_dir) else Path(".")))
    writer, state, records = _open(plan, resume=resume, overwrite=overwrite)
    bar = progress_bar(progress, plan.n_samples, "sample", "run", initial=state.done)
    consumers = [records, _append_to(writer), _notices] + ([lambda chunk, _: bar.update(chunk.size)] if bar else [])
    try:
        if not run_loop(plan, state, consumers, stop_after_chunks=stop_after_chunks):
            writer.close()
            return writer.partial_path
        rec = records.records(made_only=True)
        summary = analyse(plan.analysis, rec, state.status)
        out = writer.finish(as_variables(summary), drop=() if plan.keep_modes else ("modes",))
    except BaseException:
        writer.close()
        raise
    finally:
        if bar:
            bar.close()
    _raise_if_failed(plan, rec, state.status, out, accept_partial)
    return out


def _warn(msg: str) -> None:
    """A run's notice on stderr (one line)."""
    print(f"harmonicvesicle: {msg}", file=sys.stderr)


def _raise_if_failed(plan: RunPlan, records: dict, status: np.ndarray, path: Path, accept_partial: bool) -> None:
    stopped = status[:, 0] != OK
    lines = failure_summary(plan, status)
    for line in lines:
        _warn(line)
    if np.all(stopped):
        raise RunFailedError(f"every realisation stopped ({'; '.join(lines)}); the records up to then are in {path}",
                             path)
    if not np.any(np.isfinite(records["theta"])):
        raise RunFailedError(f"no finite record: the run produced no usable state; see {path}", path)
    if np.any(stopped) and not accept_partial:
        raise PartialEnsembleError(f"{int(stopped.sum())} of {plan.n_realizations} realisations lost; the file "
                                   f"{path} is complete and its statistics rest on the other "
                                   f"{int((~stopped).sum())} (realization_status); pass --accept-partial to accept "
                                   "a partial ensemble", path)


def read_partial(part: Path) -> dict:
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
