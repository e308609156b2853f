"""Phase diagrams of the spectral model: sweeps over scenes, resumable, on a local pool or a dask cluster.

Stage: sweeps, the studies front end (``harmonicvesicle sweep`` with ``model = "spectral"``). A sweep file names a
base scene and the axes; every grid point is a scene with one constant flow, built and validated
(:func:`harmonicvesicle.config.scene.scene_from_dict`) before anything is computed. Each point is then either

* noise free (``model.noise = false``): an attractor search like the reduced models' (Poincare
  returns at the maxima of n_z of the l = 2 modes mapped to the reduced models' unit vector, fixed
  points by stationarity or by a spiral contracting into a focus, cycles by repeating returns;
  TT / TT_negative_psi / TR / TU by the sign of psi and the winding of the longitude 2 psi), so that a
  q_max = 2 sweep reads like an LTV sweep; or
* with noise: an ensemble run as ``harmonicvesicle run`` runs it (its plan, stepper, per-segment
  accuracy step, energy monitor, observers and :func:`harmonicvesicle.analysis.analyse`), reduced to the
  fractions of realisations and of time in each regime, mean and rms theta, mean A_2..A_5, the period
  and the most frequent regime.

Every finished point is written at once to ``OUT.nc.part/`` (one ``.npz`` per point, atomically) with
the sweep's identity (``sweep.json``); ``--resume`` computes only the points missing there, and the
finished file (written aside, renamed) is the same whatever the interruptions. Points run through
:func:`harmonicvesicle.runtime.run_tasks`: in a local process pool (``multiprocessing.Pool``: a worker
that dies is replaced by the pool and its point is submitted again) or, with a scheduler address, on a
dask.distributed cluster (``retries`` of ``Client.submit``; the scheduler reschedules the tasks of a
worker that died).

This module computes one point (:func:`compute_point`) and runs the sweep (:func:`run_spectral_sweep`);
the rest is the sweeps package's: the sweep file (``spectral_spec``, ``spectral_parse``), the points'
scenes (``spectral_points``), the two kinds of point (``search_point``, ``noisy_point``), the partial
store (``point_store``) and the file (``spectral_dataset``); the phase diagram is
:func:`harmonicvesicle.plots.plot_spectral_sweep`. May import: numpy, errors, config, kernels, io and
runtime through their packages, and those modules of the sweeps.

Sweep file::

    model = "spectral"
    flow = "shear"                  # optional: omega_over_s = 1 (a Lambda axis then moves the vesicle)
    [scene.vesicle]                 # the scene format without [[flow]] and [output]
    excess_area = 0.64              # radius_um defaults to 10 (it sets the seconds, not the regimes)
    [scene.model]
    q_max = 6
    [scene.run]
    ensemble = 8
    seed = 1
    [fixed]                         # flow groups and vesicle/medium inputs, or dotted scene fields
    "model.energy" = "auto"
    [axes]                          # one or two
    S = { start = 2.0, stop = 40.0, num = 12, spacing = "log" }
    Lambda = { start = 0.6, stop = 3.0, num = 16 }
    [duration]                      # run length of each noisy point: the longest of those given
    flow_periods = 20               # 2 pi/omega (2 pi/s without vorticity); also tau = ..., strain_times = ...
    [initial]                       # noise free only: the reduced models' initial state (radians)
    [numerics]                      # noise free only: rtol, atol, t_max_factor, fp_tol, cycle_tol, ...
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.runtime import connect_scheduler, run_tasks
from harmonicvesicle.sweeps.common import check_writable, write_atomic
from harmonicvesicle.sweeps.noisy_point import noisy_point
from harmonicvesicle.sweeps.point_store import PointStore, failed_record
from harmonicvesicle.sweeps.search_point import _search_point
from harmonicvesicle.sweeps.spectral_dataset import assemble
from harmonicvesicle.sweeps.spectral_points import point_scene
from harmonicvesicle.sweeps.spectral_spec import DEFAULT_RETRIES, SearchOptions, SpectralSweep, options_dict


def compute_point(task: dict) -> dict:
    """Compute one grid point (a task: the sweep's point dict, k, the search options); returns its record."""
    t0 = time.perf_counter()
    fault = task.get("fault")
    if fault:
        _inject_fault(fault)
    from harmonicvesicle.config import scene_from_dict

    d = json.loads(json.dumps(task["point"]["scene"]))
    d["run"]["seed"] = int(d["run"].get("seed", 0)) + int(task["k"])
    scene = scene_from_dict(d)
    from harmonicvesicle.runtime import make_plan

    plan = make_plan(scene)
    if scene.model.noise:
        rec = noisy_point(plan)
    else:
        rec = _search_point(plan, SearchOptions(**task["search"]), task["point"]["groups"])
    rec["point_wall_s"] = np.float64(time.perf_counter() - t0)
    rec["point_failed"] = np.int8(0)
    return rec


def _inject_fault(fault: dict):
    """Tests of the retries: the first attempt of a point dies (or raises); the marker file makes the next one run."""
    marker = Path(fault["marker"])
    if marker.exists():
        return
    marker.write_text(str(os.getpid()))
    if fault.get("kind") == "raise":
        raise RuntimeError("injected failure (test)")
    os._exit(3)


def ensure_kernels(sw: SpectralSweep):
    """Every truncation the sweep needs, generated once (here, before any worker starts)."""
    from harmonicvesicle.kernels import kernel_for

    keys = {}
    for k in range(len(sw.points)):
        sc = point_scene(sw, k)
        keys[repr(sc.truncation())] = sc.truncation()
    for key in keys.values():
        kernel_for(key)
    return list(keys)


def run_spectral_sweep(sw: SpectralSweep, out, *, resume: bool = False, overwrite: bool = False,
                       workers: int | None = None, scheduler: str | None = None, retries: int = DEFAULT_RETRIES,
                       progress: bool = False, stop_after_points: int | None = None, faults: dict | None = None,
                       log=None):
    """Compute the sweep into ``out`` (netCDF, atomically), through the partial store ``out.part/``.

    Returns the finished dataset, or None when ``stop_after_points`` stopped it (the store is kept).
    ``faults``: {k: {"marker": path[, "kind": "raise"]}} makes the first attempt of point k fail (tests)."""
    from harmonicvesicle.io import PathLock, PathBusyError

    out = Path(out)
    check_writable(out, "-o", overwrite=True)
    store = PointStore(out, sw)
    if resume and overwrite:
        raise ParameterError("--resume", None, None, "--resume and --overwrite exclude each other")
    lock = PathLock(out)
    try:
        lock.acquire()
    except PathBusyError as e:
        raise ParameterError("-o", str(out), None, str(e)) from None
    client = None
    try:
        if store.exists():
            if resume:
                store.check()
            elif overwrite:
                store.remove()
            else:
                raise ParameterError("-o", str(out), None,
                                     f"an interrupted sweep's partial store {store.dir} exists; pass --resume to "
                                     "continue "
                                     "it, or --overwrite to discard it and start afresh")
        elif resume:
            if out.exists():
                raise ParameterError("--resume", str(out), None, f"{out} is finished; nothing to resume")
            raise ParameterError("--resume", str(out), None, f"nothing to resume: no partial store {store.dir}")
        if out.exists() and not overwrite:
            raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
        client = connect_scheduler(scheduler) if scheduler else None    # before any work: a failed start leaves none
        ensure_kernels(sw)
        if not store.exists():
            store.create()
        done = store.done()
        t0 = time.perf_counter()
        token = sw.identity[:12]
        tasks = [{"point": sw.points[k], "k": k, "search": options_dict(sw.search), "token": token, "attempt": 0,
                  **({"fault": faults[k]} if faults and k in faults else {})}
                 for k in range(len(sw.points)) if k not in done]
        failed = {}

        def on_result(k, rec, msg):
            if rec is None:
                rec = failed_record(sw, msg)
                failed[k] = msg
            store.save(k, rec)
            done[k] = rec

        if log:
            log(f"{len(sw.points) - len(tasks)} of {len(sw.points)} points already in {store.dir}; "
                f"computing {len(tasks)}")
        keys = [t["k"] for t in tasks]
        run_tasks(compute_point, tasks, lambda i, rec, msg: on_result(keys[i], rec, msg),
                  workers=workers or os.cpu_count() or 1, scheduler=client, retries=retries, progress=progress,
                  unit="point", desc="sweep", stop_after=stop_after_points,
                  dask_key=lambda i, t: f"hv-point-{t['k']}-{t['token']}")
        if len(done) < len(sw.points):
            return None
        ds = assemble(sw, done, compute_time_s=time.perf_counter() - t0)
        write_atomic(ds, out)
        store.remove()
        return ds
    finally:
        if client is not None:
            client.close()          # closed by run_tasks already, unless something failed before it
        lock.release()
