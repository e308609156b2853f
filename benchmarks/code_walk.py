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

Also printed: the entries *against the layering*, a call from a stage into a stage that it may not import
(docs/architecture.md's table, transitively): a callback up the stages. A module entered many times by
calls from above (the model's functions, called by every stepper, monitor and observer) is a library in
use; an entry against the layering is a stage reaching back up.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

PACKAGES = ("harmonicvesicle", "codegen")

#: what each stage may import (docs/architecture.md); "all" = every stage listed before it
MAY_IMPORT = {
    "errors": (), "codegen": (), "config": ("errors", "codegen"), "model": ("errors",),
    "kernels": ("model", "codegen"), "solvers": ("model",), "observe": ("model",), "analysis": ("observe",),
    "io": ("errors",), "runtime": ("errors", "config", "model", "kernels", "solvers", "observe", "analysis", "io"),
    "reduced": ("solvers", "observe"), "sweeps": ("runtime", "reduced"),
    "measured": ("analysis", "observe", "io", "solvers"), "plots": ("analysis", "observe", "io", "config"),
}


def _below(stage: str) -> set:
    """The stages ``stage`` may import, transitively."""
    out, todo = set(), list(MAY_IMPORT.get(stage, ()))
    while todo:
        s = todo.pop()
        if s not in out:
            out.add(s)
            todo.extend(MAY_IMPORT.get(s, ()))
    return out


def _stage(module: str) -> str:
    p = module.split(".")
    return "codegen" if p[0] == "codegen" else p[1] if len(p) > 1 else p[0]


def against_layering(edges: list) -> list:
    """The (caller, callee) module pairs of ``edges`` that go from a stage into one it may not import."""
    bad = []
    for a, b in edges:
        if a.split(".")[0] not in PACKAGES or _stage(a) == _stage(b):
            continue
        if _stage(b) not in _below(_stage(a)):
            bad.append((a, b))
    return bad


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


def walk(run_scene, scene, append_owner: str, edges: list | None = None) -> list:
    """The modules of the package entered while ``run_scene(scene)`` runs up to the first append (and, into
    ``edges``, every (caller module, entered module) pair)."""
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
                if edges is not None:
                    edges.append((caller, mod))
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
        edges = []
        stays = walk(run_scene, sc, owner, edges)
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
    bad = sorted(set(against_layering(edges)))
    print(f"entries against the layering: {len(bad)}")
    for a, b in bad:
        print(f"  {a} -> {b}")
    report["against_layering"] = [list(x) for x in bad]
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
