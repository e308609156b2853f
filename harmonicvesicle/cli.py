"""Command line: ``harmonicvesicle run | report | sweep | codegen``.

Stage: front end. Parses arguments, validates everything before computing,
and reports errors as one line naming the field (exit status 2).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from .errors import ParameterError
from .regimes import regime_name


def _cmd_sweep(args) -> int:
    from . import sweep as sw

    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", args.workers, "integer >= 1")
    spec = sw.load_sweep(args.sweep_file)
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
        sw.plot_sweep(ds, args.plot, empirical=args.empirical_plot)
        print(f"wrote {args.plot}")
    return 0


def _cmd_run(args) -> int:
    from .run import RunFailedError, run_scene
    from .scene import default_scene, load_scene, with_output
    from .sweep import check_writable
    from .writer import partial_path, state_path

    if args.resume and args.overwrite:
        raise ParameterError("--resume", None, None, "--resume and --overwrite exclude each other: continue the "
                             "interrupted run, or discard it and start afresh")
    scene = load_scene(args.scene) if args.scene else default_scene()
    scene = with_output(scene, args.output)
    out = check_writable(scene.output.path, "-o" if args.output else "output.path")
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
        path = run_scene(scene, resume=args.resume, overwrite=args.overwrite, progress=not args.quiet)
    except RunFailedError as e:
        print(f"harmonicvesicle run: failed: {e}", file=sys.stderr)
        return 1
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_report(args) -> int:
    from pathlib import Path

    from .report import write_report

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


def _cmd_codegen(argv) -> int:
    try:
        from codegen.__main__ import main as codegen_main
    except ImportError as e:
        print(f"harmonicvesicle codegen: the codegen package is not available ({e})", file=sys.stderr)
        return 2
    return int(codegen_main(argv) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="harmonicvesicle",
                                description="Vesicles in shear and planar linear flows.")
    p.add_argument("--version", action="version", version=f"harmonicvesicle {__import__('harmonicvesicle').__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sweep", help="phase sweep of a reduced model over one or two parameter axes")
    s.add_argument("sweep_file", help="sweep description (TOML)")
    s.add_argument("-o", "--output", required=True, help="output netCDF file")
    s.add_argument("--plot", help="also write a phase diagram (PNG)")
    s.add_argument("--empirical-plot", action="store_true",
                   help="colour the plot by the empirical rule instead of the dynamical regime")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    s.add_argument("--scheduler", default=None,
                   help="dask.distributed scheduler address (e.g. tcp://host:8786); default: local pool")
    s.add_argument("--overwrite", action="store_true", help="replace an existing output file (and plot)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_sweep)
    r = sub.add_parser("run", help="run a scene (default: TT -> TR -> TU with noise) and write netCDF")
    r.add_argument("scene", nargs="?", help="scene file (TOML); without it the documented default scene runs")
    r.add_argument("-o", "--output", help="output netCDF file (overrides output.path of the scene)")
    r.add_argument("--resume", action="store_true", help="continue an interrupted run from its partial file")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)
    rp = sub.add_parser("report", help="figures and a text summary of a run file")
    rp.add_argument("run_file")
    rp.add_argument("--out", help="output directory (default: RUNFILE_report next to the file)")
    rp.set_defaults(func=_cmd_report)
    sub.add_parser("codegen", help="generate a spectral-model truncation (see: harmonicvesicle codegen --help)",
                   add_help=False)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "codegen":
        return _cmd_codegen(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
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


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _user_errors() -> tuple:
    """The errors a user can cause (bad input, busy or damaged files, missing kernels): one line, status 2."""
    from codegen.keys import TruncationError
    from codegen.runtime_loader import KernelError

    from .writer import WriterError

    return (ParameterError, WriterError, KernelError, TruncationError, OSError)


if __name__ == "__main__":
    sys.exit(main())
