"""The walk of a scene through the code: from ``run_scene`` to the writer's first append.

Runs a short scene (the default scene, its three segments shortened to 20 s each) under a profiler hook
and records every *entry*: a call into a module of the package (``harmonicvesicle`` or ``codegen``) from
another module (a function calling its own module's functions stays where it is; coming back from a call
is not an entry). The walk is the sequence of modules entered; an entry into a module entered before is a
*return*. A loop walks the same modules again and again (the pilots of the step choice, the chunks), so
adjacent repeats of the same sub-walk are counted once (``A B C B C D`` is ``A B C D``). Printed, by module
and by stage (package): entries, distinct modules, returns, and how often each is entered.

    python benchmarks/code_walk.py [--json OUT.json]

The walk ends when the writer has appended the first chunk (the scene's values have then reached the
file). Kernels come from the cache (a first run derives them).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

PACKAGES = ("harmonicvesicle", "codegen")


def _collapse_repeats(seq: list) -> list:
    """Remove adjacent repeats of any sub-sequence until none is left (a loop is walked once)."""
    changed = True
    while changed:
        changed = False
        n = len(seq)
        for width in range(1, n // 2 + 1):
            i = 0
            out = []
            while i < len(seq):
                if i + 2 * width <= len(seq) and seq[i:i + width] == seq[i + width:i + 2 * width]:
                    j = i + width
                    while j + width <= len(seq) and seq[j:j + width] == seq[i:i + width]:
                        j += width
                    out.extend(seq[i:i + width])
                    i = j
                    changed = True
                else:
                    out.append(seq[i])
                    i += 1
            seq = out
            if changed:
                break
    return seq


def walk(run_scene, scene, append_owner: str) -> list:
    """The modules of the package entered while ``run_scene(scene)`` runs up to the first append."""
    stays = []
    done = [False]

    def hook(frame, event, arg):
        if done[0]:
            return
        mod = frame.f_globals.get("__name__", "")
        if event == "call" and mod.split(".")[0] in PACKAGES:
            caller = frame.f_back.f_globals.get("__name__", "") if frame.f_back is not None else ""
            if caller != mod:
                stays.append(mod)
        elif event == "return" and frame.f_code.co_name == "append" and mod.startswith(append_owner):
            done[0] = True

    sys.setprofile(hook)
    try:
        run_scene(scene, overwrite=True)
    finally:
        sys.setprofile(None)
    return stays


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", help="also write the walk to this JSON file")
    args = ap.parse_args(argv)
    try:                                   # the package by stage
        from harmonicvesicle.config import default_scene, scene_from_dict  # noqa: F401
        from harmonicvesicle.runtime import run_scene
        owner = "harmonicvesicle.io"
    except ImportError:                    # the flat layout before the packages by stage
        from harmonicvesicle.run import run_scene
        from harmonicvesicle.scene import default_scene  # noqa: F401
        owner = "harmonicvesicle.writer"
    from dataclasses import replace

    sc = default_scene()
    with tempfile.TemporaryDirectory() as d:
        sc = replace(sc, flow=tuple(replace(f, duration_s=20.0) for f in sc.flow),
                     output=replace(sc.output, path=str(Path(d) / "walk.nc")))
        stays = walk(run_scene, sc, owner)
    walked = _collapse_repeats(stays)
    report = {"modules": _summary(walked)}
    # the same walk by stage: harmonicvesicle.<package> (a flat module is its own stage) and codegen
    by_stage = []
    for m in stays:
        p = m.split(".")
        by_stage.append("codegen" if p[0] == "codegen" else ".".join(p[:2]))
    report["stages"] = _summary(_collapse_repeats(by_stage))
    for what, r in report.items():
        print(f"by {what[:-1]}: entries {r['stays']}, {what} {len(r['entries'])}, returns {r['returns']}, most entries "
              f"{max(r['entries'].values())}")
        for m, k in sorted(r["entries"].items(), key=lambda kv: -kv[1]):
            print(f"  {k:3d}  {m}")
    if args.json:
        Path(args.json).write_text(json.dumps({"walk": walked, "raw_stays": len(stays), **report}, indent=1))
    return 0


def _summary(walked: list) -> dict:
    seen, returns = set(), 0
    for m in walked:
        returns += m in seen
        seen.add(m)
    return {"stays": len(walked), "returns": returns, "entries": dict(Counter(walked))}


if __name__ == "__main__":
    sys.exit(main())
