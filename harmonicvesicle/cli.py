"""Command line: ``harmonicvesicle run | report | sweep | analyse | compare | render | flicker | codegen``.

Stage: front end. Parses arguments, validates everything before computing,
and reports errors as one line naming the field (exit status 2).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.observe import regime_name


def _cmd_sweep(args) -> int:
    from harmonicvesicle import sweeps as sw

    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", args.workers, "integer >= 1")
    if args.retries is not None and args.retries < 0:
        raise ParameterError("--retries", args.retries, "integer >= 0")
    spec = sw.load_sweep(args.sweep_file)
    if spec.model == "spectral":
        return _cmd_spectral_sweep(args, spec)
    for flag, given in (("--resume", args.resume), ("--dividers", args.dividers), ("--retries", args.retries)):
        if given not in (False, None):
            raise ParameterError(flag, None, None, f"{flag} applies to spectral sweeps (model = 'spectral'); a "
                                 f"{spec.model.upper()} sweep is computed and written in one go")
    out = sw.check_writable(args.output, "-o", overwrite=args.overwrite)
    if args.plot:
        sw.check_writable(args.plot, "--plot", overwrite=args.overwrite)
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ParameterError("--plot", args.plot, None,
                                 "--plot needs matplotlib: pip install 'harmonicvesicle[plot]'") from None
    n = 1
    for a in spec.axes:
        n *= a.values.size
    print(f"sweep: {spec.model.upper()} over {' x '.join(f'{a.name}[{a.values.size}]' for a in spec.axes)} "
          f"= {n} points", flush=True)
    t0 = time.perf_counter()
    ds = sw.run_sweep(spec, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    sw.write_atomic(ds, out)
    elapsed = time.perf_counter() - t0
    counts = {}
    for code in ds["regime"].values.ravel():
        counts[regime_name(code)] = counts.get(regime_name(code), 0) + 1
    print(f"wrote {out} in {elapsed:.1f} s; regimes: "
          + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if args.plot:
        from harmonicvesicle.plots import plot_sweep

        plot_sweep(ds, args.plot, empirical=args.empirical_plot)
        print(f"wrote {args.plot}")
    return 0


def _cmd_spectral_sweep(args, spec) -> int:
    from harmonicvesicle import sweeps as ss
    from harmonicvesicle import sweeps as sw

    out = sw.check_writable(args.output, "-o", overwrite=True)       # existing files: run_spectral_sweep decides
    if args.plot:
        sw.check_writable(args.plot, "--plot", overwrite=args.overwrite or args.resume)
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ParameterError("--plot", args.plot, None,
                                 "--plot needs matplotlib: pip install 'harmonicvesicle[plot]'") from None
    print(f"sweep: spectral model ({'with noise' if spec.noise else 'noise free'}) over "
          f"{' x '.join(f'{a.name}[{a.values.size}]' for a in spec.axes)} = {len(spec.points)} points; "
          f"{ss.flow_kind(spec)}", flush=True)
    t0 = time.perf_counter()
    try:
        ds = ss.run_spectral_sweep(spec, out, resume=args.resume, overwrite=args.overwrite, workers=args.workers,
                                   scheduler=args.scheduler, progress=not args.quiet,
                                   retries=ss.DEFAULT_RETRIES if args.retries is None else args.retries,
                                   log=lambda m: print(m, flush=True))
    except KeyboardInterrupt:
        if not ss.partial_dir(out).exists():
            raise
        again = " ".join(shlex.quote(str(a)) for a in ["harmonicvesicle", "sweep", args.sweep_file, "-o", out,
                                                       "--resume"])
        print(f"harmonicvesicle sweep: interrupted; the partial store {ss.partial_dir(out)} is kept (the finished "
              f"points): continue it with {again}", file=sys.stderr)
        return 130
    elapsed = time.perf_counter() - t0
    counts = ss.summary_counts(ds)
    failed = int(ds["point_failed"].values.sum())
    print(f"wrote {out} in {elapsed:.1f} s; regimes: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if args.plot:
        from harmonicvesicle.plots import plot_spectral_sweep

        plot_spectral_sweep(ds, args.plot, dividers=args.dividers)
        print(f"wrote {args.plot}")
    if failed:
        print(f"harmonicvesicle sweep: failed: {failed} point(s) failed after every retry (point_failed, "
              f"attribute failed_points in {out})", file=sys.stderr)
        return 1
    return _lost_realisations(ds, out, args.accept_partial)


def _lost_realisations(ds, out, accept_partial: bool) -> int:
    """A noisy sweep's points that lost realisations: one line each (up to 5, then a count) and exit status 3,
    or 0 with --accept-partial."""
    if "n_stopped" not in ds:
        return 0
    stopped = ds["n_stopped"].values.ravel()
    lost = np.nonzero(stopped > 0)[0]
    if lost.size == 0:
        return 0
    n_real = ds["n_realizations"].values.ravel()
    for k in lost[:5]:
        print(f"harmonicvesicle sweep: point {int(k)} lost {int(stopped[k])} of {int(n_real[k])} realisation(s) "
              "(n_stopped)", file=sys.stderr)
    if lost.size > 5:
        print(f"harmonicvesicle sweep: and {lost.size - 5} more point(s)", file=sys.stderr)
    print(f"harmonicvesicle sweep: {lost.size} point(s) rest on partial ensembles (n_stopped in {out})"
          + ("" if accept_partial else "; pass --accept-partial to accept them"), file=sys.stderr)
    return 0 if accept_partial else 3


def _check_not_busy(out) -> None:
    """Refuse (one line, status 2) an output path that another live process is writing (its lock is held)."""
    from harmonicvesicle.io import PathBusyError, PathLock

    lock = PathLock(out)
    try:
        lock.acquire()
    except PathBusyError as e:
        raise ParameterError("-o", str(out), None, f"busy: {e}") from None
    lock.release()


def _cmd_run(args) -> int:
    from harmonicvesicle.runtime import RunFailedError, run_scene
    from harmonicvesicle.config import default_scene, load_scene, with_output
    from harmonicvesicle.sweeps import check_writable
    from harmonicvesicle.io import can_resume, partial_path, state_path

    if args.resume and args.overwrite:
        raise ParameterError("--resume", None, None, "--resume and --overwrite exclude each other: continue the "
                             "interrupted run, or discard it and start afresh")
    scene = load_scene(args.scene) if args.scene else default_scene()
    scene = with_output(scene, args.output)
    out = check_writable(scene.output.path, "-o" if args.output else "output.path")
    _check_not_busy(out)            # first: a live run's partial file is not an interrupted one
    interrupted = partial_path(out).exists() or state_path(out).exists()
    if not args.resume and not args.overwrite:
        if interrupted:
            raise ParameterError("-o", str(out), None,
                                 f"an interrupted run's partial file {partial_path(out)} exists; pass --resume to "
                                 "continue it, or --overwrite to discard it and start afresh")
        if out.exists():
            raise ParameterError("-o", str(out), None, f"{out} exists; pass --overwrite to replace it")
    print(f"run: {scene.name or (args.scene or 'scene')}: {len(scene.flow)} flow segment(s), "
          f"{scene.duration_s:g} s, q_max = {scene.model.q_max}, noise = {scene.model.noise}, "
          f"{scene.run.ensemble if scene.model.noise else 1} realisation(s) -> {out}", flush=True)
    t0 = time.perf_counter()
    try:
        path = run_scene(scene, resume=args.resume, overwrite=args.overwrite, progress=not args.quiet,
                         accept_partial=args.accept_partial)
    except KeyboardInterrupt:
        if not partial_path(out).exists():
            raise
        if not can_resume(out):
            print(f"harmonicvesicle run: interrupted before the first chunk was stored; the partial file "
                  f"{partial_path(out)} holds nothing to resume: start afresh with --overwrite", file=sys.stderr)
            return 130
        again = " ".join(shlex.quote(str(a)) for a in ["harmonicvesicle", "run", *([args.scene] if args.scene else []),
                                                       "-o", out, "--resume"])
        print(f"harmonicvesicle run: interrupted; the partial file {partial_path(out)} is kept: continue it with "
              f"{again}", file=sys.stderr)
        return 130
    except RunFailedError as e:
        print(f"harmonicvesicle run: failed: {e}", file=sys.stderr)
        return e.exit_status
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_report(args) -> int:
    from pathlib import Path

    from harmonicvesicle.plots import write_report

    p = Path(args.run_file)
    if not p.exists():
        raise ParameterError("run_file", str(p), None, f"no such file: {p}")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ParameterError("report", None, None,
                             "the report needs matplotlib: pip install 'harmonicvesicle[plot]'") from None
    files = write_report(p, args.out)
    for f in files:
        print(f"wrote {f}")
    print(files[-1].read_text(), end="")
    return 0


def _cmd_analyse(args) -> int:
    if args.workers < 1:                # before the input is read (analyse_frames checks only after opening it)
        raise ParameterError("--workers", args.workers, "an integer >= 1")
    from harmonicvesicle.measured import DetectionSettings, FRAME_STATUS, analyse_input

    seed = tuple(args.seed_point) if args.seed_point else None
    settings = DetectionSettings(smoothing_px=args.smoothing, polarity=args.polarity, seed_px=seed,
                                 psf_sigma_px=args.psf_sigma_px, psf_sigma_error_px=args.psf_sigma_error_px,
                                 track_max_shift=args.track_max_shift, track_radius_fraction=args.track_radius_fraction)
    segments = None
    if args.segments:
        try:
            segments = [float(x) for x in args.segments.split(",") if x.strip()]
        except ValueError:
            raise ParameterError("--segments", args.segments, "comma-separated times in s") from None
    t0 = time.perf_counter()
    path, rec = analyse_input(args.input, args.output, pixel_size_um=args.pixel_size,
                              frame_interval_s=args.frame_interval, settings=settings, y_down=args.y_down,
                              ignore_metadata=args.ignore_metadata, start_time_s=args.start_time, q_obs=args.q_obs,
                              segments_at=segments, skip_fraction=args.skip_fraction, window_s=args.window,
                              overwrite=args.overwrite, workers=args.workers,
                              warn=lambda m: print(f"harmonicvesicle analyse: warning: {m}", file=sys.stderr))
    n, miss = rec.time.size, int(rec.missing.sum())
    why = {}
    for code in rec.status[rec.missing]:
        why[FRAME_STATUS[int(code)]] = why.get(FRAME_STATUS[int(code)], 0) + 1
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s: {n} frame(s), {miss} missing"
          + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(why.items())) + ")" if miss else ""))
    return 0


def _cmd_compare(args) -> int:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ParameterError("compare", None, None,
                             "compare needs matplotlib: pip install 'harmonicvesicle[plot]'") from None
    from harmonicvesicle.plots import compare_files

    files, _ = compare_files(args.run_file, args.measured_file, args.out, run_segment=args.run_segment,
                             measured_segment=args.measured_segment)
    for f in files:
        print(f"wrote {f}")
    print(files[-1].read_text(), end="")
    return 0


def _cmd_render(args) -> int:
    from harmonicvesicle.plots import RenderSettings, render_run

    st = RenderSettings(pixel_size_um=args.pixel_size, size_px=args.size, noise=args.noise, blur_px=args.blur,
                        contrast=args.contrast, halo=args.halo, illumination=args.illumination, seed=args.seed)
    t0 = time.perf_counter()
    path, n, dt, first = render_run(args.run_file, args.output, st, realization=args.realization, every=args.every,
                                    max_frames=args.max_frames, overwrite=args.overwrite)
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s: {n} frame(s) of {args.size} x {args.size} pixels, "
          f"{args.pixel_size:g} um per pixel, every {dt:g} s from t = {first:g} s (analyse it with "
          f"--start-time {first:g})")
    return 0


def _cmd_flicker(args) -> int:
    from harmonicvesicle.measured.flicker import flicker_input

    t0 = time.perf_counter()
    fitter = None
    if args.modes_l_max is not None:
        from harmonicvesicle.measured.flicker_fixed_area import fixed_area_fitter
        fitter = fixed_area_fitter(args.modes_l_max)
    path, spec, fit = flicker_input(args.input, args.output, pixel_size_um=args.pixel_size,
                                    frame_interval_s=args.frame_interval, exposure_s=args.exposure,
                                    temperature_K=args.temperature, viscosity_mPa_s=args.viscosity,
                                    viscosity_contrast=args.viscosity_contrast, q_min=args.q_min, q_max=args.q_max,
                                    l_max=args.l_max, overwrite=args.overwrite, fit_function=fitter,
                                    radius=args.radius)
    print(f"kappa = {fit.kappa_kT:.4g} +- {fit.kappa_error:.2g} kT, sigma_bar = {fit.sigma_bar:.4g} +- "
          f"{fit.sigma_bar_error:.2g} (q {fit.q[0]}..{fit.q[-1]}, {spec.frames} frames, chi2/dof "
          f"{fit.reduced_chi_square:.2f}); wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_codegen(argv) -> int:
    try:
        from codegen.__main__ import main as codegen_main
    except ImportError as e:
        print(f"harmonicvesicle codegen: the codegen package is not available ({e})", file=sys.stderr)
        return 2
    return int(codegen_main(argv) or 0)


_FLICKER_OPTIONS = (       # (flag, type, default, help)
    ("--pixel-size", float, None, "um per pixel (default: from the file's metadata)"),
    ("--frame-interval", float, None, "s between frames (default: from metadata)"),
    ("--exposure", float, 0.0, "camera exposure [s]: the model's variances averaged over it, also the fixed-area "
                               "law's with --modes-l-max (default 0: none)"),
    ("--temperature", float, 295.0, "temperature [K] (default 295)"),
    ("--viscosity", float, None, "outer viscosity [mPa s] (needed with --exposure: the modes' relaxation times)"),
    ("--viscosity-contrast", float, 1.0, "inner/outer viscosity (default 1)"),
    ("--q-min", int, 5, "lowest contour harmonic fitted (default 5)"),
    ("--q-max", int, 20, "highest contour harmonic fitted (default 20; lower where the noise floor reaches 0.1 of "
                         "the signal)"),
    ("--l-max", int, 100, "highest degree of the 3-D spectrum summed onto the equator (default 100)"),
    ("--modes-l-max", int, None, "fit the fixed-area law of the modes l = 2..N, all m (a simulation's truncation; "
                                 "sigma_bar is then the law's mean tension, Delta in the notes) instead of the "
                                 "Gaussian law of one tension"),
)


def _add_analyse_parser(sub) -> None:
    an = sub.add_parser("analyse", help="measured vesicle: frames (TIFF, folder) or contour file (CSV, netCDF) -> "
                                        "a file in the run layout")
    an.add_argument("input", help="multi-page TIFF, folder of frames, or contour file (.csv, .nc)")
    an.add_argument("-o", "--output", required=True, help="output netCDF file (the layout of a run)")
    an.add_argument("--pixel-size", type=float, default=None, help="um per pixel (default: from the file's metadata)")
    an.add_argument("--frame-interval", type=float, default=None, help="s between frames (default: from metadata)")
    an.add_argument("--start-time", type=float, default=0.0, help="time of the first frame [s] (default 0)")
    an.add_argument("--ignore-metadata", action="store_true",
                    help="use --pixel-size/--frame-interval even where the file says otherwise")
    an.add_argument("--seed-point", type=float, nargs=2, metavar=("COLUMN", "ROW"),
                    help="a pixel inside the vesicle: take the contour that encloses it (default: the largest "
                         "closed contour near the frame centre)")
    an.add_argument("--polarity", default="auto", choices=("auto", "dark", "bright"),
                    help="vesicle interior darker or brighter than the background (default: auto)")
    an.add_argument("--smoothing", type=float, default=1.0, help="Gaussian smoothing before the contour [px]")
    an.add_argument("--psf-sigma-px", type=float, default=None,
                    help="the optics' point-spread function, Gaussian sd [px], for the blur correction of <A_q^2> "
                         "(default: fitted to the edge profile)")
    an.add_argument("--psf-sigma-error-px", type=float, default=0.0,
                    help="standard error of --psf-sigma-px [px] (default 0)")
    an.add_argument("--track-max-shift", type=float, default=0.5,
                    help="tracking: largest centroid shift between frames, in equivalent radii (default 0.5)")
    an.add_argument("--track-radius-fraction", type=float, default=0.2,
                    help="tracking: largest relative change of the equivalent radius between frames (default 0.2)")
    an.add_argument("--y-down", action="store_true", help="y along the rows (default: y up, against the rows)")
    an.add_argument("--q-obs", type=int, default=16, help="highest contour harmonic (default 16)")
    an.add_argument("--segments", default=None, help="times [s] that cut the recording into segments, e.g. 30,60")
    an.add_argument("--skip-fraction", type=float, default=0.0,
                    help="part of each segment left out of its statistics (default 0)")
    an.add_argument("--window", type=float, default=None,
                    help="window of the intermittency analysis [s] (default: the whole segment)")
    an.add_argument("--workers", type=int, default=1, help="processes sharing the frames (default 1)")
    an.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    an.set_defaults(func=_cmd_analyse)


def _add_flicker_parser(sub) -> None:
    fl = sub.add_parser("flicker", help="flicker spectroscopy: bending rigidity and tension from the equatorial "
                                        "fluctuations of a vesicle at rest (frames or contour file)")
    fl.add_argument("input", help="multi-page TIFF, folder of frames, or contour file (.csv, .nc), as for analyse")
    fl.add_argument("-o", "--output", required=True, help="output netCDF file (spectrum, fit, inputs)")
    for flag, kind, default, text in _FLICKER_OPTIONS:
        fl.add_argument(flag, type=kind, default=default, help=text)
    fl.add_argument("--radius", default="contour", choices=("contour", "membrane"),
                    help="the R of c_q = r_q/R: the contour's mean (default) or, for frames, the membrane's (the "
                         "contour's plus the edge fit's step offset; right where the membrane is the fitted step)")
    fl.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    fl.set_defaults(func=_cmd_flicker)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="harmonicvesicle",
                                description="Vesicles in shear and planar linear flows.")
    p.add_argument("--version", action="version", version=f"harmonicvesicle {__import__('harmonicvesicle').__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sweep", help="phase sweep of a reduced model or of the spectral model over one or two axes")
    s.add_argument("sweep_file", help="sweep description (TOML)")
    s.add_argument("-o", "--output", required=True, help="output netCDF file")
    s.add_argument("--plot", help="also write a phase diagram (PNG)")
    s.add_argument("--empirical-plot", action="store_true",
                   help="colour the plot by the empirical rule instead of the dynamical regime")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    s.add_argument("--scheduler", default=None,
                   help="dask.distributed scheduler address (e.g. tcp://host:8786); default: local pool")
    s.add_argument("--overwrite", action="store_true", help="replace an existing output file (and plot)")
    s.add_argument("--resume", action="store_true",
                   help="spectral sweeps: continue from the partial store OUT.part, computing only the missing points")
    s.add_argument("--retries", type=int, default=None,
                   help="spectral sweeps: attempts after a point's first failure (worker died or raised); default 2")
    s.add_argument("--dividers", action="store_true",
                   help="spectral sweeps: draw the experiments' TT/TR and TR/TU lines on an (S, Lambda) plot")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    s.add_argument("--accept-partial", action="store_true",
                   help="exit 0 although points lost realisations (without it: exit status 3; n_stopped says which)")
    s.set_defaults(func=_cmd_sweep)
    r = sub.add_parser("run", help="run a scene (default: TT -> TR -> TU with noise) and write netCDF")
    r.add_argument("scene", nargs="?", help="scene file (TOML); without it the documented default scene runs")
    r.add_argument("-o", "--output", help="output netCDF file (overrides output.path of the scene)")
    r.add_argument("--resume", action="store_true", help="continue an interrupted run from its partial file")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    r.add_argument("--accept-partial", action="store_true",
                   help="exit 0 although some realisations were lost (without it: exit status 3; the file is "
                        "written either way and says which realisations stopped, and why)")
    r.set_defaults(func=_cmd_run)
    rp = sub.add_parser("report", help="figures and a text summary of a run file")
    rp.add_argument("run_file")
    rp.add_argument("--out", help="output directory (default: RUNFILE_report next to the file)")
    rp.set_defaults(func=_cmd_report)
    _add_analyse_parser(sub)
    cp = sub.add_parser("compare", help="a run and a measured file side by side (figure and text)")
    cp.add_argument("run_file")
    cp.add_argument("measured_file")
    cp.add_argument("--out", help="output directory (default: MEASURED_compare next to the measured file)")
    cp.add_argument("--run-segment", type=int, default=0, help="segment of the run (default 0)")
    cp.add_argument("--measured-segment", type=int, default=0, help="segment of the measurement (default 0)")
    cp.set_defaults(func=_cmd_compare)
    rn = sub.add_parser("render", help="a run's equatorial sections as microscope-like frames (TIFF stack)")
    rn.add_argument("run_file", help="run file with modes (output.modes = true)")
    rn.add_argument("-o", "--output", required=True, help="output TIFF stack")
    rn.add_argument("--pixel-size", type=float, default=0.2, help="um per pixel (default 0.2)")
    rn.add_argument("--size", type=int, default=512, help="frame width and height in pixels (default 512)")
    rn.add_argument("--noise", type=float, default=0.02,
                    help="pixel noise: standard deviation / background (default 0.02)")
    rn.add_argument("--blur", type=float, default=1.5, help="point-spread function, Gaussian sd [px] (default 1.5)")
    rn.add_argument("--contrast", type=float, default=0.4, help="interior darker by this fraction (default 0.4)")
    rn.add_argument("--halo", type=float, default=0.3, help="height of the bright halo outside (default 0.3)")
    rn.add_argument("--illumination", type=float, default=0.2,
                    help="linear change of the illumination across the frame (default 0.2)")
    rn.add_argument("--realization", type=int, default=0, help="which realisation (default 0)")
    rn.add_argument("--every", type=int, default=1, help="draw every k-th record (default 1)")
    rn.add_argument("--max-frames", type=int, default=None, help="at most this many frames")
    rn.add_argument("--seed", type=int, default=0, help="seed of the pixel noise")
    rn.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    rn.set_defaults(func=_cmd_render)
    _add_flicker_parser(sub)
    sub.add_parser("codegen", help="generate a spectral-model truncation (see: harmonicvesicle codegen --help)",
                   add_help=False)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "codegen":
        return _cmd_codegen(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    quiet = getattr(args, "quiet", False)      # -q also silences the notices of a cold start (kernels, workers)
    before = os.environ.get("HARMONICVESICLE_QUIET")
    if quiet:
        os.environ["HARMONICVESICLE_QUIET"] = "1"
    try:
        return args.func(args)
    except _user_errors() as e:
        print(f"harmonicvesicle {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"harmonicvesicle {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:          # a defect, not a user error: still one line, the traceback on request
        if os.environ.get("HARMONICVESICLE_TRACEBACK") == "1":
            raise
        print(f"harmonicvesicle {args.command}: internal error: {type(e).__name__}: {_one_line(e)} "
              "(set HARMONICVESICLE_TRACEBACK=1 to see where)", file=sys.stderr)
        return 1
    finally:
        if quiet and before is None:
            os.environ.pop("HARMONICVESICLE_QUIET", None)


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _user_errors() -> tuple:
    """The errors a user can cause (bad input, busy or damaged files, missing kernels): one line, status 2."""
    from codegen.keys import TruncationError
    from harmonicvesicle.kernels import KernelError

    from harmonicvesicle.io import WriterError

    return (ParameterError, WriterError, KernelError, TruncationError, OSError)


if __name__ == "__main__":
    sys.exit(main())
