"""Command line of the code generator: ``python -m codegen --q-max N [...]`` (stage: codegen).

Derives the model of a truncation key, emits its kernel (a JSON data file) into the cache
directory ($HARMONICVESICLE_CACHE, default ~/.cache/harmonicvesicle) or --out
DIR, and prints the path and the cost. ``harmonicvesicle codegen ...`` should
forward to :func:`main`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from .keys import Q_MAX_MAX, Q_MAX_MIN


def _q_max(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--q-max = {text!r} is not an integer; allowed: an integer >= 2") from None
    if value < Q_MAX_MIN:
        raise argparse.ArgumentTypeError(f"--q-max = {value} is not allowed; allowed: an integer >= 2 "
                                         "(l = 0 is the volume, l = 1 the centroid)")
    if value > Q_MAX_MAX:
        raise argparse.ArgumentTypeError(f"--q-max = {value} is not allowed; allowed: an integer in "
                                         f"[{Q_MAX_MIN}, {Q_MAX_MAX}]")
    return value


def _check_out(out: str | None) -> None:
    """Make the output directory (as emit would) and probe it with a file, before any derivation: a
    directory that cannot be created or written is refused (TruncationError naming --out) at once."""
    import tempfile

    from .keys import TruncationError

    if out is None:
        from .emit import default_cache_dir

        out = default_cache_dir()
    try:
        os.makedirs(out, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise TruncationError("--out", out, "a writable directory", f"{exc.strerror or exc}") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m codegen", description="Derive and emit a spectral vesicle kernel.")
    p.add_argument("--q-max", type=_q_max, required=True, help=f"highest degree l ({Q_MAX_MIN} to {Q_MAX_MAX})")
    odd = p.add_mutually_exclusive_group()
    odd.add_argument("--odd", dest="odd", action="store_true", default=True, help="keep odd degrees (default)")
    odd.add_argument("--no-odd", dest="odd", action="store_false", help="drop odd degrees")
    p.add_argument("--symmetric-only", action="store_true", help="keep only modes even under z -> -z (l+m even)")
    p.add_argument("--hydrodynamics", choices=("leading", "second"), default="leading")
    p.add_argument("--energy-order", type=int, choices=(3, 4), default=3)
    p.add_argument("--out", default=None, help="output directory (default: $HARMONICVESICLE_CACHE or "
                                                "~/.cache/harmonicvesicle)")
    return p


def _repeated_q_max(argv) -> set:
    vals = set()
    for i, a in enumerate(argv):
        if a == "--q-max" and i + 1 < len(argv):
            vals.add(argv[i + 1])
        elif a.startswith("--q-max="):
            vals.add(a.split("=", 1)[1])
    return vals


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if len(_repeated_q_max(argv)) > 1:
        parser.error(f"--q-max given with conflicting values {sorted(_repeated_q_max(argv))}; give it once")
    args = parser.parse_args(argv)
    from .keys import TruncationError, TruncationKey
    key = TruncationKey(args.q_max, args.odd, args.symmetric_only, args.hydrodynamics, args.energy_order)
    try:
        key.validate()
        _check_out(args.out)
        t0 = time.perf_counter()
        from .emit import emit
        from .model import build_model
        model = build_model(key)
        t1 = time.perf_counter()
        path = emit(key, args.out)
        t2 = time.perf_counter()
    except TruncationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    quartic = f"{len(model.quartic)} quartic couplings, " if key.energy_order == 4 else ""
    print(f"cost: derivation {t1 - t0:.2f} s, emission {t2 - t1:.2f} s, {len(model.modes)} modes, "
          f"{len(model.cubic)} cubic couplings, {quartic}{os.path.getsize(path)} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
