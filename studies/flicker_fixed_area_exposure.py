"""The camera's integration time in the fixed-area law: frames of the project's run at rest averaged over an
exposure, fitted with and without the law's exposure correction (docs/flicker.md).

A zero-flow run (kappa 25 kT, R 10 um, q_max 6, the exact area held, the step 2/500 s, recorded every 0.02 s) is
cut into frames every 2 s, each the trapezoid average of the section over ``--exposure`` (recorded every 0.02 s:
the fastest mode, l = 6, relaxes in 0.13 s at Delta 0.03). The instantaneous sections at the frames' starts are the
reference of the same run. Fitted by fit_flicker_fixed_area (q 2..6, l_max 6): instantaneous; exposed without the
correction; exposed with it (fixed_area_moments with the camera: each Gaussian law's exposure factor inside the
tension integral). Per q the measured ratio exposed/instantaneous is compared with the law's, and with the
simpler factor at the law's mean tension.

    python studies/flicker_fixed_area_exposure.py [--delta 0.03] [--exposure 0.24] [--duration 1500] [--ensemble 2]
        [--seed 5]

writes studies/results/flicker_fixed_area_exposure/flicker_fixed_area_exposure.md and .csv (the command first).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))
import flicker_rendered as frs  # noqa: E402
from harmonicvesicle.measured.flicker import (Camera, exposure_factor, fluctuation_spectrum,  # noqa: E402
                                              relaxation_time)
from harmonicvesicle.measured.flicker_fixed_area import (fit_flicker_fixed_area, fixed_area_moments,  # noqa: E402
                                                         fixed_area_spectrum)

RECORD_S = 0.02
FRAME_S = 2.0
STEP_S = 2.0 / 500
CAMERA = dict(viscosity_mPa_s=1.0, viscosity_contrast=1.0, temperature_K=295.0)


def exposed_sections(run_path: Path, exposure_s: float, spinup_s: float):
    """(instantaneous radius rows, exposed radius rows, both about their centroid at 256 angles, NaN rows between
    realisations): a frame every FRAME_S s from ``spinup_s`` on, the exposed one the trapezoid average over
    [t, t + exposure_s] of the section about the 3-D origin (the camera averages the image; the contour of the
    average is the average contour to first order)."""
    import xarray as xr

    from harmonicvesicle.observe import contour_observables, equatorial_radius

    per = int(round(FRAME_S / RECORD_S))
    k = int(round(exposure_s / RECORD_S))
    skip = int(round(spinup_s / RECORD_S))
    w = np.ones(k + 1)
    w[0] = w[-1] = 0.5
    w /= w.sum()
    phi = 2 * np.pi * np.arange(256) / 256
    with xr.open_dataset(run_path) as ds:
        lm = np.stack([ds.mode_l.values, ds.mode_m.values], 1)
        modes = ds.modes.transpose("realization", "time", "mode").values
        r0 = float(ds.attrs["r0_um"])
    inst, expo = [], []
    for u in modes:
        starts = np.arange(skip, u.shape[0] - k, per)
        idx = starts[:, None] + np.arange(k + 1)[None, :]
        r = equatorial_radius(lm, u[idx.ravel()], phi, r0).reshape(starts.size, k + 1, phi.size)
        inst.append(contour_observables(r[:, 0], 8).radius)
        expo.append(contour_observables(np.einsum("fkp,k->fp", r, w), 8).radius)
    gap = np.full((1, phi.size), np.nan)
    join = lambda rows: np.concatenate([np.vstack([x, gap]) for x in rows])   # noqa: E731
    return join(inst), join(expo)


def options(argv=None) -> argparse.Namespace:
    ap = frs._Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--delta", type=float, default=0.03)
    ap.add_argument("--exposure", type=float, default=0.24, help="s, a multiple of 0.02 below 2")
    ap.add_argument("--duration", type=float, default=1500.0, help="s per realisation after the spin-up")
    ap.add_argument("--spinup", type=float, default=50.0)
    ap.add_argument("--ensemble", type=int, default=2)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--work", default=None, help="folder for the run (default: a temporary one)")
    ap.add_argument("--out", default=str(ROOT / "studies" / "results" / "flicker_fixed_area_exposure"))
    a = ap.parse_args(argv)
    if not 0 < a.delta < 1:
        ap.error(f"--delta: must lie in 0 .. 1 (got {a.delta})")
    k = a.exposure / RECORD_S
    if not (0 < a.exposure < FRAME_S and abs(k - round(k)) < 1e-9):
        ap.error(f"--exposure: a multiple of {RECORD_S} s in 0 .. {FRAME_S} s (got {a.exposure})")
    for name, v in (("--duration", a.duration), ("--ensemble", a.ensemble)):
        if not v > 0:
            ap.error(f"{name}: must be > 0 (got {v})")
    if not a.spinup >= 0:
        ap.error(f"--spinup: must be >= 0 (got {a.spinup})")
    return a


def exposure_run(work: Path, delta: float, duration_s: float, spinup_s: float, ensemble: int, seed: int) -> Path:
    """The study's zero-flow run (frs.rest_scene recorded every RECORD_S s at the step STEP_S, ``ensemble``
    realisations of spinup_s + duration_s + FRAME_S s) in ``work``; its path."""
    from harmonicvesicle.cli import main as cli_main

    run = work / "rest_exposure.nc"
    scene = frs.rest_scene(work / "rest_exposure.toml", delta, duration_s + spinup_s + FRAME_S, seed, run)
    text = scene.read_text().replace(f"sample_interval_s = {frs.SAMPLE_S}", f"sample_interval_s = {RECORD_S}")
    text = text.replace(f"step_s = {frs.SAMPLE_S / frs.STEPS_PER_SAMPLE!r}", f"step_s = {STEP_S!r}")
    scene.write_text(text.replace("ensemble = 1", f"ensemble = {ensemble}"))
    if cli_main(["run", str(scene), "-o", str(run), "-q", "--overwrite"]) != 0:
        raise SystemExit("harmonicvesicle run failed")
    return run


def study(a, work: Path) -> tuple[list[dict], list[dict]]:
    """(fit rows, per-q rows) of the study (module docstring)."""
    run = exposure_run(work, a.delta, a.duration, a.spinup, a.ensemble, a.seed)
    inst, expo = exposed_sections(run, a.exposure, a.spinup)
    cam = Camera(exposure_s=a.exposure, **CAMERA)
    s_inst, s_expo = fluctuation_spectrum(inst, FRAME_S, q_hi=8), fluctuation_spectrum(expo, FRAME_S, q_hi=8)
    fits = []
    for name, spec, camera in (("instantaneous", s_inst, None), ("exposed, not corrected", s_expo, None),
                               ("exposed, corrected", s_expo, cam)):
        f = fit_flicker_fixed_area(spec, l_max=6, camera=camera)
        fits.append(dict(input=name, frames=spec.frames, kappa=f.kappa_kT, kappa_error=f.kappa_error,
                         kappa_z=(f.kappa_kT - frs.KAPPA_KT) / f.kappa_error, delta_fit=f.excess_area,
                         delta_error=f.excess_area_error, delta_z=(f.excess_area - a.delta) / f.excess_area_error,
                         mean_tension=f.mean_tension, mean_tension_error=f.mean_tension_error,
                         chi2_dof=f.reduced_chi_square))
    R = s_expo.mean_radius_um
    q = np.arange(2, 7)
    law = fixed_area_spectrum(q, frs.KAPPA_KT, a.delta, 6, camera=cam, radius_um=R) / fixed_area_spectrum(
        q, frs.KAPPA_KT, a.delta, 6)
    mom = fixed_area_moments(frs.KAPPA_KT, a.delta, 6)
    E_mean = exposure_factor(a.exposure, relaxation_time(mom.degrees, frs.KAPPA_KT, mom.mean_tension, R, cam))
    from harmonicvesicle.measured.flicker import equatorial_weights
    at_mean = []
    for k in q:
        l, wq = equatorial_weights(int(k), 6)
        at_mean.append(np.sum(wq * mom.variance[l - 2] * E_mean[l - 2]) / np.sum(wq * mom.variance[l - 2]))
    per_q = []
    for i, k in enumerate(q):
        ratio = s_expo.variance[k] / s_inst.variance[k]
        err = ratio * math.hypot(s_expo.variance_error[k] / s_expo.variance[k],
                                 s_inst.variance_error[k] / s_inst.variance[k])
        per_q.append(dict(q=int(k), ratio=ratio, ratio_error=err, law=float(law[i]), z_law=(ratio - law[i]) / err,
                          at_mean_tension=float(at_mean[i]), z_at_mean=(ratio - at_mean[i]) / err))
    return fits, per_q


def main(argv=None) -> int:
    a = options(argv)
    command = frs.recorded_command("flicker_fixed_area_exposure.py", argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(a.work) if a.work else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        fits, per_q = study(a, work)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    frs.write_csv(out / "flicker_fixed_area_exposure.csv", command, fits, per_q)
    lines = [f"`{command}`", "",
             f"A zero-flow run (kappa {frs.KAPPA_KT:g} kT, R {frs.RADIUS_UM:g} um, q_max 6, Delta {a.delta:g}, "
             f"{a.ensemble} realisation(s) x {a.duration:g} s after {a.spinup:g} s, step {STEP_S:g} s, recorded every "
             f"{RECORD_S:g} s, seed {a.seed}); frames every {FRAME_S:g} s, each averaged over {a.exposure:g} s; "
             f"fit_flicker_fixed_area, q 2..6, l_max 6. z = (fit - truth)/stated error. "
             f"{time.perf_counter() - t0:.0f} s in all.", "",
             "| input | frames | kappa [kT] | z | Delta fitted | z | mean tension | chi2/dof |", "|---|---|---|---|---|---|---|---|"]
    for r in fits:
        lines.append(f"| {r['input']} | {r['frames']} | {frs.fit_cells(r)} | {r['chi2_dof']:.2f} |")
    lines += ["", "| q | <|c_q|^2> exposed / instantaneous | the law's | z | at the law's mean tension | z |",
              "|---|---|---|---|---|---|"]
    for r in per_q:
        lines.append(f"| {r['q']} | {r['ratio']:.4f} +- {r['ratio_error']:.4f} | {r['law']:.4f} | {r['z_law']:+.2f} | "
                     f"{r['at_mean_tension']:.4f} | {r['z_at_mean']:+.2f} |")
    return frs.write_md(out / "flicker_fixed_area_exposure.md", lines)


if __name__ == "__main__":
    raise SystemExit(main())
