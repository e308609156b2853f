"""What the generated batched passes cost to compile: the first compilation at a truncation and a later load.

Usage: python benchmarks/block_kernels_compile.py [--cases 4:3 6:3 4:4 8:3]

For each truncation q_max (and energy order) the three passes of solvers.block_kernels are generated and
compiled into an empty cache folder (the first compilation), then loaded again as a new process would (numba's
cache), and the estimate the "auto" choice uses is printed beside them. Writes
benchmarks/results/block_kernels_compile.md.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import problem_from_kernel
from harmonicvesicle.solvers import block_kernels
from harmonicvesicle.solvers.batched import output_ordered_tables

RESULT = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "block_kernels_compile.md"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["4:3", "6:3", "4:4", "8:3"], help="q_max:energy_order")
    args = ap.parse_args(argv)
    os.environ["HARMONICVESICLE_QUIET"] = "1"
    lines = ["# The generated batched passes: compile time\n",
             "`python benchmarks/block_kernels_compile.py` (module docstring): seconds of the first compilation "
             "of the three passes into an empty folder, of a later load from numba's cache, and the estimate "
             f"of the \"auto\" choice ({block_kernels.COMPILE_S_PER_ENTRY * 1e3:.1f} ms per gradient and Hessian "
             f"entry; auto compiles where it is at most {block_kernels.AUTO_MAX_COMPILE_S:.0f} s).\n",
             "| q_max | energy order | modes | gradient + Hessian entries | first compilation (s) | later load (s) "
             "| estimate (s) |", "|---|---|---|---|---|---|---|"]
    for case in args.cases:
        q, order = (int(x) for x in case.split(":"))
        P = problem_from_kernel(kernel_for(TruncationKey(q, energy_order=order), notify=None), viscosity_contrast=1.0,
                                thermal=0.04, excess_area=0.64)
        ordered = output_ordered_tables(P)
        (gp3, _, _, gp4, _, _), (hp3, _, _, hp4, _, _) = ordered
        entries = int(gp3[-1] + gp4[-1] + hp3[-1] + hp4[-1])
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            block_kernels.generated_passes(P, ordered, cache_dir=d)
            first = time.perf_counter() - t0
            block_kernels._LOADED.clear()           # as a new process: numba loads the cached machine code
            t0 = time.perf_counter()
            block_kernels.generated_passes(P, ordered, cache_dir=d)
            later = time.perf_counter() - t0
        lines.append(f"| {q} | {order} | {P.n_modes} | {entries} | {first:.1f} | {later:.2f} "
                     f"| {block_kernels.compile_estimate(ordered):.1f} |")
        print(lines[-1], flush=True)
    load = os.getloadavg()[0]
    RESULT.write_text("\n".join([*lines, "", f"Load average {load:.2f} (1 min) at the end, {os.cpu_count()} cores.", ""]))
    print(f"wrote {RESULT}")


if __name__ == "__main__":
    main()
