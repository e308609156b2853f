"""Size of the house: lines per module and the longest functions (for the maintainers' notes).

Usage: python benchmarks/code_size.py [--ref GIT_REF] [--top N]

Counts physical lines of every module of ``harmonicvesicle`` and ``codegen``
(from the working tree, or from a git revision with --ref) and lists the N
longest functions or methods (lines from ``def`` to the end of the body).
"""

from __future__ import annotations

import argparse
import ast
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harmonicvesicle", "codegen")


def sources(ref: str | None) -> dict[str, str]:
    if ref is None:
        return {str(p.relative_to(ROOT)): p.read_text() for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}
    names = subprocess.run(["git", "ls-tree", "-r", "--name-only", ref, *PACKAGES], cwd=ROOT, check=True,
                           capture_output=True, text=True).stdout.split()
    return {n: subprocess.run(["git", "show", f"{ref}:{n}"], cwd=ROOT, check=True, capture_output=True,
                              text=True).stdout for n in names if n.endswith(".py")}


def functions(name: str, text: str):
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.end_lineno - node.lineno + 1, f"{name}:{node.name}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", default=None, help="a git revision instead of the working tree")
    ap.add_argument("--top", type=int, default=10)
    args = ap.parse_args(argv)
    src = sources(args.ref)
    total = 0
    for name, text in sorted(src.items()):
        n = text.count("\n")
        total += n
        print(f"{n:6d}  {name}")
    print(f"{total:6d}  total")
    print(f"\nlongest functions ({args.ref or 'working tree'}):")
    for n, where in sorted((f for name, text in src.items() for f in functions(name, text)), reverse=True)[:args.top]:
        print(f"{n:6d}  {where}")


if __name__ == "__main__":
    main()
