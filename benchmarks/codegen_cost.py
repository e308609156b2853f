"""Benchmark of the code generator: markdown table of derivation, size, load, compile and run times.

Stage: codegen tooling. Each measurement runs in a fresh Python process, so
that in-process caches (lru_cache, imported modules) do not hide costs; the
on-disk Gaunt cache is disabled for the derivation timing by pointing
HARMONICVESICLE_CACHE at an empty directory, and numba's cache by pointing
NUMBA_CACHE_DIR at one ("compile" is then the first call of the
harmonicvesicle.model.spectral functions the kernel uses, the same for every kernel).
"load" is ``load_kernel`` alone: reading, hashing and checking the JSON file and
building the arrays (the kernel is data: nothing is imported or compiled per kernel).

    python -m benchmarks.codegen_cost [--q 2 3 4 6 8 10 12] [--energy-order 3|4] [--hydrodynamics leading|second]

The last columns time the drift with exact geometry (``model.energy = "exact"``: values and gradients by
quadrature on the run-time grid of a Delta = 0.64 shape) against the tables' drift.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

_DERIVE = r"""
import time, json, os, sys
t0 = time.perf_counter()
from codegen.keys import TruncationKey
from codegen.model import build_model
from codegen.emit import emit
key = TruncationKey({q}, energy_order={order}, hydrodynamics={hyd!r})
m = build_model(key)
t1 = time.perf_counter()
p = emit(key, {out!r})
t2 = time.perf_counter()
print(json.dumps(dict(path=p, derive=t1 - t0, emit=t2 - t1, size=os.path.getsize(p), n=len(m.modes),
                      nc=len(m.cubic), nq=len(m.quartic), nh=len(m.shape_force) + len(m.shape_strain))))
"""

_RUN = r"""
import time, json
t0 = time.perf_counter()
import numpy as np
from harmonicvesicle.kernels.loader import load_kernel
from harmonicvesicle.model import spectral
tl = time.perf_counter()
k = load_kernel({path!r})
tl = time.perf_counter() - tl
u = 0.01 * np.cos(np.arange(len(k.modes)))
k.drift(u, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0); k.tension(u, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
k.area(u); k.area_gradient(u); k.energy(u); k.noise_amplitudes(1.0, 1.0, 1.0, 1.0)
t1 = time.perf_counter()
gamma, c = k._coefficients(1.0)
args = (1.0, 1.0, c, gamma, *k.spectral_tables, *k.flow_tables)
out = np.empty(len(k.modes))
n = 2000 if len(k.modes) < 60 else 200
t2 = time.perf_counter()
for _ in range(n):
    spectral.drift(u, *args, out)
t3 = time.perf_counter()
for _ in range(n):
    k.drift(u, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
t4 = time.perf_counter()
hy = k.second_order(1.0)
second = float("nan")
if hy is not None:     # the second-order drift (shape-linear mobility and strain x shape), the integrators' one
    spectral.model_drift(u, *args[:-4], spectral.EMPTY_GEOMETRY, *k.flow_tables, hy, out)
    ts = time.perf_counter()
    for _ in range(n):
        spectral.model_drift(u, *args[:-4], spectral.EMPTY_GEOMETRY, *k.flow_tables, hy, out)
    second = (time.perf_counter() - ts) / n
# the drift with exact geometry (model.energy = "exact") at a Delta = 0.64 shape, on its run-time grid
from harmonicvesicle.model.spectral import model_drift, problem_from_kernel, sphere_state
P = problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.0, excess_area=0.64, energy="exact")
ue = sphere_state(P)
args_e = (1.0, 1.0, P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro)
from harmonicvesicle.model.exact_compiled import single_thread_blas
with single_thread_blas():                  # as the integrators run it
    model_drift(ue, *args_e, out)
    ne = max(20, n // 10)
    t5 = time.perf_counter()
    for _ in range(ne):
        model_drift(ue, *args_e, out)
    t6 = time.perf_counter()
print(json.dumps(dict(first=t1 - t0, load=tl, drift=(t3 - t2) / n, kernel_drift=(t4 - t3) / n, second_drift=second,
                      exact_drift=(t6 - t5) / ne, grid=[int(P.geometry[0].shape[1]), int(P.geometry[1].shape[2])])))
"""


def _py(code: str, env) -> dict:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if r.returncode:
        raise RuntimeError(r.stderr)
    return json.loads(r.stdout.strip().splitlines()[-1])


def measure(q: int, energy_order: int = 3, hydrodynamics: str = "leading") -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, HARMONICVESICLE_CACHE=os.path.join(tmp, "cache"),
                   NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        d = _py(_DERIVE.format(q=q, out=os.path.join(tmp, "k"), order=energy_order, hyd=hydrodynamics), env)
        compile_run = _py(_RUN.format(path=d["path"]), env)     # compiles and writes the numba cache
        cached = _py(_RUN.format(path=d["path"]), env)          # numba code from its cache
        return dict(q_max=q, energy_order=energy_order, hydrodynamics=hydrodynamics, modes=d["n"], cubic=d["nc"],
                    quartic=d["nq"], hydro_couplings=d["nh"], second_drift=cached["second_drift"],
                    derive=d["derive"] + d["emit"], size=d["size"],
                    first_call_cold=compile_run["first"], first_call_cached=cached["first"], load=cached["load"],
                    drift=cached["drift"],
                    kernel_drift=cached["kernel_drift"], exact_drift=cached["exact_drift"], grid=cached["grid"])


def second_order_table(rows) -> str:
    out = ["| q_max | modes | second-order couplings | derive+emit (s) | JSON file (kB) | load_kernel (s) | "
           "first call, empty numba cache (s) | leading-order drift (us) | second-order drift (us) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['q_max']} | {r['modes']} | {r['hydro_couplings']} | {r['derive']:.1f} | "
                   f"{r['size'] / 1024:.0f} | {r['load']:.3f} | {r['first_call_cold']:.1f} | {r['drift'] * 1e6:.1f} | "
                   f"{r['second_drift'] * 1e6:.1f} |")
    return "\n".join(out)


def table(rows) -> str:
    out = ["| q_max | energy order | modes | cubic couplings | quartic couplings | derive+emit (s) | JSON file (kB) | "
           "load_kernel (s) | first call, empty numba cache (s) | imports + load + first call, cached (s) | "
           "spectral.drift (us) | Kernel.drift (us) | exact-geometry drift, Delta 0.64 (us) | its grid |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['q_max']} | {r['energy_order']} | {r['modes']} | {r['cubic']} | {r['quartic']} | "
                   f"{r['derive']:.1f} | {r['size'] / 1024:.0f} | {r['load']:.3f} | {r['first_call_cold']:.1f} | "
                   f"{r['first_call_cached']:.2f} | {r['drift'] * 1e6:.1f} | {r['kernel_drift'] * 1e6:.1f} | "
                   f"{r['exact_drift'] * 1e6:.0f} | {r['grid'][0]} x {r['grid'][1]} |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--q", type=int, nargs="+", default=[2, 3, 4, 6, 8, 10, 12])
    p.add_argument("--energy-order", type=int, choices=(3, 4), default=3)
    p.add_argument("--hydrodynamics", choices=("leading", "second"), default="leading")
    args = p.parse_args(argv)
    rows = []
    for q in args.q:
        rows.append(measure(q, args.energy_order, args.hydrodynamics))
        print(json.dumps(rows[-1]), file=sys.stderr)
    print(second_order_table(rows) if args.hydrodynamics == "second" else table(rows))


if __name__ == "__main__":
    main()
