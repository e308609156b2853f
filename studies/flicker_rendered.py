"""Flicker spectroscopy of rendered frames of the project's own runs at rest (docs/flicker.md).

For each excess area Delta (so each equilibrium tension) a zero-flow run (kappa 25 kT, R 10 um, q_max 6, 45
modes, the exact area held, one realisation, the step fixed at 2/448 s as in
tests/integration/test_flicker_fixed_area_runs.py) is drawn by ``harmonicvesicle render`` (a Gaussian PSF, a
halo, an illumination gradient, pixel noise), the first ``--spinup`` seconds of frames are left out (the run
starts from the l = 2 ellipsoid), and the stack goes through ``harmonicvesicle flicker --modes-l-max 6 --q-min 2
--q-max 6`` (the fixed-area law of the run's truncation, the blur correction applied with the PSF fitted to the
edge profile; render's PSF is a 2-D Gaussian, so that correction is the one its frames need), and again with
``--radius membrane`` (c_q normalised by the membrane's radius from the edge fit instead of the half-contrast
contour's). Both spectra without the blur correction (the command's flicker_variance and noise floor times
blur_transfer^2) are fitted again, and the first with c_q normalised by the sections' mean radius (the membrane's, the
oracle of --radius membrane), and so is the spectrum of the run's own sections at the same records (the exact
contours: the rendering and the contour analysis left out). Two more oracle rows replace, with the sections'
radius, the command's T_q (the fitted PSF) by T_q of the drawn PSF (``--blur`` and the 1 px smoothing), by the
same with the step at the sections' radius R (z = R_contour R/s^2 instead of (R_contour/s)^2 + 1/2), and by the
first-order transfer of the drawn object (the step at the sections' radius and the halo's ring through the 2-D
Gaussian, tests/integration/test_render_blur.py), so that the PSF's fit and T_q's own model are told apart. So

* fit - truth is the whole measurement's error (statistical + bias), to be compared with the stated error, and
* frames - sections is the rendering's and the analysis's own bias, nearly free of the run's statistics (the same
  samples).

The truth: kappa 25 kT and the scene's Delta; the law's mean tension at (25, Delta) (fixed_area_moments); the run's
mean recorded tension beside the law's prediction of it (recorded_tension).

    python studies/flicker_rendered.py [--deltas 0.01,0.03,0.05] [--duration 4000] [--size 128]
        [--pixel-size 0.2] [--noise 0.02] [--blur 1.5] [--seed 3] [--name flicker_rendered] [--work DIR]

writes studies/results/flicker_rendered/NAME.md and .csv (the command on the first line of each). A wider PSF on
a smaller vesicle, where the blur correction matters (T_6^2 about 0.6):

    python studies/flicker_rendered.py --pixel-size 0.36 --size 96 --blur 3 --name flicker_rendered_blur3
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from harmonicvesicle.measured.blur import blur_transfer  # noqa: E402
from harmonicvesicle.measured.flicker import FlickerSpectrum, fluctuation_spectrum  # noqa: E402
from harmonicvesicle.measured.flicker_fixed_area import (fit_flicker_fixed_area, fixed_area_moments,  # noqa: E402
                                                         recorded_tension)

KAPPA_KT = 25.0
RADIUS_UM = 10.0
Q_MAX = 6
SAMPLE_S = 2.0
STEPS_PER_SAMPLE = 448     # the step 2/448 s: its sampled law's bias below 1 % (docs/flicker.md)


def rest_scene(path: Path, delta: float, duration_s: float, seed: int, run_path: Path) -> Path:
    path.write_text(f"""name = "rest"
[vesicle]
radius_um = {RADIUS_UM}
excess_area = {delta!r}
viscosity_contrast = 1.0
bending_rigidity_kT = {KAPPA_KT}
[medium]
viscosity_mPa_s = 1.0
temperature_K = 295.0
[[flow]]
duration_s = {duration_s!r}
strain_rate_per_s = 0.0
[model]
q_max = {Q_MAX}
odd_modes = true
noise = true
[run]
ensemble = 1
seed = {seed}
sample_interval_s = {SAMPLE_S}
step_s = {SAMPLE_S / STEPS_PER_SAMPLE!r}
[output]
path = "{run_path}"
modes = true
q_obs = 8
""")
    return path


def cli(*args) -> str:
    p = subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", *map(str, args)], capture_output=True,
                       text=True, cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(f"harmonicvesicle {args[0]} failed: {p.stderr.strip()}")
    return p.stdout.strip()


def drop_first_frames(stack: Path, out: Path, skip: int) -> None:
    """The render's stack without its first ``skip`` frames (the same pixels, pixel size and interval)."""
    import tifffile

    from harmonicvesicle.plots.render import write_stack

    with tifffile.TiffFile(stack) as tf:
        frames = tf.asarray()
        meta = tf.imagej_metadata or {}
        xres = tf.pages[0].tags["XResolution"].value
    write_stack(frames[skip:], out, pixel_size_um=xres[1] / xres[0], frame_interval_s=float(meta["finterval"]),
                description=f"frames {skip}.. of {stack.name}", overwrite=True)


def section_radius(run_path: Path, skip: int) -> tuple[np.ndarray, np.ndarray]:
    """(the run's own sections from record ``skip`` on: radius rows about their centroid at 256 angles [um], the
    recorded tension at the same records)."""
    import xarray as xr

    from harmonicvesicle.observe import contour_observables, equatorial_radius

    with xr.open_dataset(run_path) as ds:
        lm = np.stack([ds.mode_l.values, ds.mode_m.values], 1)
        u = ds.modes.transpose("realization", "time", "mode").values[0, skip:]
        t = ds.tension.values[0, skip:]
        r0 = float(ds.attrs["r0_um"])
    phi = 2 * np.pi * np.arange(256) / 256
    return contour_observables(equatorial_radius(lm, u, phi, r0), 8).radius, t


def section_spectrum(run_path: Path, skip: int) -> tuple[FlickerSpectrum, float, float, float]:
    """(spectrum of the run's own sections from record ``skip`` on, their mean radius [um], the run's mean recorded
    tension, its standard error from the integrated autocorrelation time)."""
    from harmonicvesicle.measured.flicker import integrated_autocorrelation

    radius, t = section_radius(run_path, skip)
    tau = integrated_autocorrelation(t)
    return (fluctuation_spectrum(radius, SAMPLE_S, q_hi=8), float(np.mean(radius)), float(np.mean(t)),
            float(np.std(t) * math.sqrt(tau / t.size)))


def file_spectrum(path: Path, corrected: bool) -> FlickerSpectrum:
    """The spectrum ``flicker`` wrote, as corrected for the blur or with the correction undone."""
    import xarray as xr

    with xr.open_dataset(path) as ds:
        T2 = 1.0 if corrected else ds.blur_transfer.values ** 2
        return FlickerSpectrum(q=ds.q.values, variance=ds.flicker_variance.values * T2,
                               variance_error=ds.flicker_variance_error.values * T2,
                               autocorrelation_frames=ds.autocorrelation_time.values,
                               independent_samples=ds.independent_samples.values,
                               mean_radius_um=float(ds.mean_radius), frames=int(ds.attrs["frames"]),
                               frame_interval_s=float(ds.attrs["frame_interval_s"]),
                               noise_floor=ds.noise_floor.values * T2, noise_floor_error=ds.noise_floor_error.values * T2,
                               noise_floor_kind=str(ds.attrs["noise_floor_kind"]))


def blur_width_px(t_q: float, radius_px: float) -> float:
    """The PSF sd [px] behind the command's T_q at q = Q_MAX (T_q of s = hypot(PSF, the 1 px smoothing))."""
    from scipy.optimize import brentq

    if not t_q < 1.0:
        return math.nan
    s = brentq(lambda s: float(blur_transfer(np.array([Q_MAX]), radius_px, s)[0]) - t_q, 0.5, radius_px / 4)
    return math.sqrt(max(s * s - 1.0, 0.0))


def sections_normalised(path: Path, radius_um: float, T=None) -> FlickerSpectrum:
    """The spectrum of the default ``flicker`` file ``path`` with c_q normalised by ``radius_um`` (the sections'
    mean radius) instead of the contour's, divided by T^2 instead of the file's blur_transfer^2 where T is given."""
    spec = file_spectrum(path, T is None)
    scale = (spec.mean_radius_um / radius_um) ** 2 / (1.0 if T is None else np.asarray(T, dtype=float) ** 2)
    spec.variance, spec.variance_error = spec.variance * scale, spec.variance_error * scale
    spec.noise_floor, spec.noise_floor_error = spec.noise_floor * scale, spec.noise_floor_error * scale
    spec.mean_radius_um = radius_um
    return spec


def drawn_transfers(q, contour_radius_um: float, step_radius_um: float, a) -> tuple[np.ndarray, ...]:
    """(T_q of the drawn PSF, the same with the step at ``step_radius_um``, the drawn object's first-order
    transfer) at q: s = hypot(--blur, the 1 px smoothing), the level set at the contour's mean radius, the object's
    step at ``step_radius_um`` (render's halo and contrast: the defaults)."""
    from scipy.special import ive

    sys.path.insert(0, str(ROOT / "tests" / "integration"))
    from test_render_blur import _first_order_transfer

    from harmonicvesicle.plots.render import RenderSettings

    r_star, R = contour_radius_um / a.pixel_size, step_radius_um / a.pixel_size
    s = math.hypot(a.blur, 1.0)
    st = RenderSettings(pixel_size_um=a.pixel_size, blur_px=a.blur)
    first = np.array([1.0 if k <= 1 else _first_order_transfer(int(k), R, r_star, s, st) for k in q])
    z = r_star * R / s ** 2
    at_step = np.where(np.asarray(q) <= 1, 1.0, ive(q, z) / ive(1, z))
    return blur_transfer(q, r_star, s), at_step, first


def one_delta(delta: float, a, work: Path) -> list[dict]:
    run = work / f"rest_{delta}.nc"
    t0 = time.perf_counter()
    scene = work / f"rest_{delta}.toml"
    before = scene.read_text() if scene.exists() else None
    rest_scene(scene, delta, a.duration + a.spinup, a.seed, run)
    if not (run.exists() and before == scene.read_text()):     # a run of the same scene in --work is reused
        cli("run", scene, "-o", run, "-q", "--overwrite")
    t_run = time.perf_counter() - t0
    skip = int(round(a.spinup / SAMPLE_S))
    cli("render", run, "-o", work / f"all_{delta}.tif", "--pixel-size", a.pixel_size, "--size", a.size,
        "--noise", a.noise, "--blur", a.blur, "--seed", a.seed, "--overwrite")
    frames = work / f"frames_{delta}.tif"
    drop_first_frames(work / f"all_{delta}.tif", frames, skip)
    out = work / f"flicker_{delta}.nc"
    t1 = time.perf_counter()
    line = cli("flicker", frames, "-o", out, "--modes-l-max", Q_MAX, "--q-min", 2, "--q-max", Q_MAX, "--overwrite")
    t_flicker = time.perf_counter() - t1
    out_membrane = work / f"flicker_membrane_{delta}.nc"
    cli("flicker", frames, "-o", out_membrane, "--modes-l-max", Q_MAX, "--q-min", 2, "--q-max", Q_MAX, "--radius",
        "membrane", "--overwrite")
    import xarray as xr

    with xr.open_dataset(out) as ds:
        T = ds.blur_transfer.values
        psf = blur_width_px(T[Q_MAX], float(ds.mean_radius) / a.pixel_size)
        floor_ratio = float(np.max(ds.noise_floor.values[2:Q_MAX + 1] / ds.flicker_variance.values[2:Q_MAX + 1]))
    sec, R_sec, tension, tension_se = section_spectrum(run, skip)
    law = fixed_area_moments(KAPPA_KT, delta, Q_MAX).mean_tension
    rec_scene, _ = recorded_tension(KAPPA_KT, delta, Q_MAX)
    rows = []
    default = file_spectrum(out, True)
    T_drawn, T_step, T_first = drawn_transfers(default.q, default.mean_radius_um, R_sec, a)
    for name, spec in (("frames, blur corrected", file_spectrum(out, True)),
                       ("frames, not corrected", file_spectrum(out, False)),
                       ("frames, blur corrected, --radius membrane", file_spectrum(out_membrane, True)),
                       ("frames, blur corrected, R of the sections", sections_normalised(out, R_sec)),
                       ("frames, not corrected, --radius membrane", file_spectrum(out_membrane, False)),
                       ("frames, R of the sections, T_q of the drawn PSF", sections_normalised(out, R_sec, T_drawn)),
                       ("frames, R of the sections, T_q of the drawn PSF, the step at R",
                        sections_normalised(out, R_sec, T_step)),
                       ("frames, R of the sections, the drawn object's first-order transfer",
                        sections_normalised(out, R_sec, T_first)),
                       ("run's sections", sec)):
        fit = fit_flicker_fixed_area(spec, l_max=Q_MAX)
        rows.append(dict(delta=delta, input=name, frames=spec.frames, mean_radius_um=spec.mean_radius_um,
                         kappa=fit.kappa_kT, kappa_error=fit.kappa_error,
                         kappa_z=(fit.kappa_kT - KAPPA_KT) / fit.kappa_error,
                         delta_fit=fit.excess_area, delta_error=fit.excess_area_error,
                         delta_z=(fit.excess_area - delta) / fit.excess_area_error,
                         mean_tension=fit.mean_tension, mean_tension_error=fit.mean_tension_error,
                         law_tension=law, tension_z=(fit.mean_tension - law) / fit.mean_tension_error,
                         chi2_dof=fit.reduced_chi_square, run_tension=tension, run_tension_error=tension_se,
                         recorded_at_scene=rec_scene, psf_px=psf, T2_q6=float(T[Q_MAX] ** 2),
                         floor_over_signal=floor_ratio, radius_sections_um=R_sec))
    print(f"Delta {delta}: run {t_run:.0f} s, flicker {t_flicker:.0f} s: {line}", flush=True)
    return rows


class _Parser(argparse.ArgumentParser):
    def error(self, message):                   # one line naming the option, exit status 2
        self.exit(2, f"{self.prog}: {message}\n")


def options(argv=None) -> argparse.Namespace:
    """The study's options (the module docstring), checked."""
    ap = _Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--deltas", default="0.01,0.03,0.05")
    ap.add_argument("--duration", type=float, default=4000.0, help="s of frames after the spin-up")
    ap.add_argument("--spinup", type=float, default=50.0, help="s of the run left out (default 50)")
    ap.add_argument("--size", type=int, default=128, help="frame side [px]")
    ap.add_argument("--pixel-size", type=float, default=0.2, help="um per pixel")
    ap.add_argument("--noise", type=float, default=0.02)
    ap.add_argument("--blur", type=float, default=1.5, help="PSF sd [px]")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--name", default="flicker_rendered", help="the results' file name, less .md and .csv")
    ap.add_argument("--work", default=None, help="folder for the runs and frames (default: a temporary one)")
    ap.add_argument("--out", default=str(ROOT / "studies" / "results" / "flicker_rendered"))
    a = ap.parse_args(argv)
    if not a.name or "/" in a.name or a.name.startswith("."):
        ap.error(f"--name: a file name without a folder (got {a.name!r})")
    try:
        a.delta_list = [float(x) for x in a.deltas.split(",")]
    except ValueError:
        ap.error(f"--deltas: {a.deltas!r} is not a comma-separated list of numbers")
    if not all(0 < d < 1 for d in a.delta_list):
        ap.error(f"--deltas: each excess area must lie in 0 .. 1 (got {a.deltas})")
    for name, v in (("--duration", a.duration), ("--size", a.size), ("--pixel-size", a.pixel_size),
                    ("--blur", a.blur)):
        if not v > 0:
            ap.error(f"{name}: must be > 0 (got {v})")
    if not a.spinup >= 0:
        ap.error(f"--spinup: must be >= 0 (got {a.spinup})")
    return a


def recorded_command(script: str, argv=None) -> str:
    """The command line that reproduces the results: ``python studies/SCRIPT`` and its options, less --work and
    --out (where the files go does not change the results)."""
    args = list(argv if argv is not None else sys.argv[1:])
    for opt in ("--work", "--out"):
        while opt in args:
            i = args.index(opt)
            del args[i:i + 2]
    return " ".join([f"python studies/{script}", *args])


def write_csv(path: Path, command: str, *tables: list[dict]) -> None:
    """The command on the first line (after '# '), then each table with its header."""
    with open(path, "w", newline="") as f:
        f.write(f"# {command}\n")
        for rows in tables:
            w = csv.DictWriter(f, list(rows[0]))
            w.writeheader()
            for r in rows:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def write_md(path: Path, lines: list[str]) -> int:
    """The markdown file of the lines, printed too; 0 (the exit status)."""
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def fit_cells(r: dict) -> str:
    """'kappa +- error | z | Delta +- error | z | mean tension +- error' of a fit row, for a markdown table."""
    return (f"{r['kappa']:.2f} +- {r['kappa_error']:.2f} | {r['kappa_z']:+.2f} | {r['delta_fit']:.5f} +- "
            f"{r['delta_error']:.5f} | {r['delta_z']:+.2f} | {r['mean_tension']:.2f} +- {r['mean_tension_error']:.2f}")


def main(argv=None) -> int:
    a = options(argv)
    deltas = a.delta_list
    command = recorded_command("flicker_rendered.py", argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(a.work) if a.work else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        rows = [r for d in deltas for r in one_delta(d, a, work)]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / f"{a.name}.csv", command, rows)
    lines = [f"`{command}`", "",
             f"Rendered frames of zero-flow runs (kappa {KAPPA_KT:g} kT, R {RADIUS_UM:g} um, q_max {Q_MAX}, one "
             f"realisation of {a.duration:g} s sampled every {SAMPLE_S:g} s after {a.spinup:g} s left out, step "
             f"{SAMPLE_S:g}/{STEPS_PER_SAMPLE} s, seed {a.seed}); render --size {a.size} --pixel-size {a.pixel_size:g} "
             f"--noise {a.noise:g} --blur {a.blur:g} (other options default); flicker --modes-l-max {Q_MAX} --q-min 2 "
             f"--q-max {Q_MAX}. z = (fit - truth)/stated error; the truth is kappa {KAPPA_KT:g}, the scene's Delta and "
             f"the law's mean tension at them. {time.perf_counter() - t0:.0f} s in all.", "",
             "| Delta | input | R [um] | kappa [kT] | z | Delta fitted | z | mean tension (law) | z | chi2/dof |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['delta']:g} | {r['input']} | {r['mean_radius_um']:.4f} | {fit_cells(r)} "
                     f"({r['law_tension']:.2f}) | {r['tension_z']:+.2f} | {r['chi2_dof']:.2f} |")
    lines += ["", "| Delta | PSF fitted [px] | T_6^2 | floor/signal (q 2..6, max) | run's recorded tension | "
              "predicted at the scene |", "|---|---|---|---|---|---|"]
    for r in [r for r in rows if r["input"] == "run's sections"]:
        lines.append(f"| {r['delta']:g} | {r['psf_px']:.3f} | {r['T2_q6']:.4f} | {r['floor_over_signal']:.2e} | "
                     f"{r['run_tension']:.2f} +- {r['run_tension_error']:.2f} | {r['recorded_at_scene']:.2f} |")
    return write_md(out / f"{a.name}.md", lines)


if __name__ == "__main__":
    raise SystemExit(main())
