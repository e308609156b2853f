"""Realisation-steps per second per core of exp_euler: batched ensembles against the single path.

Usage: python benchmarks/ensemble_throughput.py [--q 4 6 8 10] [--ensembles 1 8 32 128] [--seconds 1.5]
                                                [--pieces-block 32] [--repeat 5]

For every truncation q_max and ensemble size, both paths integrate the same ensemble (strain
rate = vorticity = 1/t_kappa, excess area 0.64, lambda = 1, kT/kappa = 1/25, the largest stable
step, a record every 10 steps) with all numba threads, compilation excluded (a
warm-up first); the throughput is realisation-steps per wall second divided by the number of
threads, the best of --repeat runs, the three paths timed in turn within each repeat. The batched path is timed with the table-driven passes and with the
generated ones (solvers.block_kernels), and the one-thread FMA peak is measured (independent vector chains of
fused multiply-adds) for the passes' fraction of it. Then, per q_max, the pieces of one batched block step at a block of --pieces-block realisations
(each compiled piece called in a compiled loop, best of 5, at the ensemble's states after a short run): the
three passes over the coupling tables (gradients of energy and area, the area-Hessian product, the area
polynomial along the projection line) and the exponential factors with the noise, against the single path's
cost per realisation-step: what bounds the batched path's speed-up. Writes
benchmarks/results/ensemble_throughput.md.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np

from codegen.keys import TruncationKey
from numba import njit

from harmonicvesicle.solvers import FlowProtocol, batch_block, max_stable_step, simulate_ensemble
from harmonicvesicle.solvers.block_kernels import data_pointer, generated_passes
from harmonicvesicle.solvers.batched import (_area_along_b, _area_hessian_times_b, _block_exponential, _gradients_b,
                                             output_ordered_tables)
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import problem_from_kernel, sphere_state

ROOT = Path(__file__).resolve().parents[1]


PATHS = (("single", False, "tables"), ("tables", True, "tables"), ("generated", True, "generated"))


def measure(P, n_real, seconds, repeat=5):
    """Realisation-steps per second per thread of the three paths (single, batched with the table-driven
    passes, batched with the generated ones), each the best of `repeat` runs of at least `seconds`, the paths
    run in turn within every repeat so that all see the same machine; and each path's 20-step warm-up result
    (for the bit-for-bit comparison)."""
    h = max_stable_step(P, 1.0, 1.0)
    flow = FlowProtocol.constant(1.0, 1.0)
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    kws = {name: dict(step=h, record_every=10, flow=flow, seed=1, batched=batched if n_real >= 8 else None,
                      block_kernels=kernels) for name, batched, kernels in PATHS}
    warm = {name: simulate_ensemble(P, u0, t_end=20 * h, **kw) for name, kw in kws.items()}
    n_steps = 100
    while True:
        t0 = time.perf_counter()
        simulate_ensemble(P, u0, t_end=n_steps * h, **kws["single"])
        wall = time.perf_counter() - t0
        if wall > seconds or n_steps > 10 ** 7:
            break
        n_steps = int(n_steps * max(2.0, 1.2 * seconds / max(wall, 1e-3)) // 10 * 10)
    best = {name: math.inf for name in kws}
    for _ in range(repeat):
        for name, kw in kws.items():
            t0 = time.perf_counter()
            simulate_ensemble(P, u0, t_end=n_steps * h, **kw)
            best[name] = min(best[name], time.perf_counter() - t0)
    return {name: n_real * n_steps / wall / numba.get_num_threads() for name, wall in best.items()}, warm


@njit(cache=False)
def _loop_gradients(reps, u, quad, t, ge, ga, nb, a1, a2):
    for _ in range(reps):
        _gradients_b(u, quad, t[0], t[1], t[2], t[3], t[4], t[5], ge, ga, nb, a1, a2)


@njit(cache=False)
def _loop_hessian(reps, u, v, quad, t, out, nb, a1):
    for _ in range(reps):
        _area_hessian_times_b(u, v, quad, t[0], t[1], t[2], t[3], t[4], t[5], out, nb, a1)


@njit(cache=False)
def _loop_area(reps, u, v, quad, ci, cc, qi, qc, ac, coef, nb):
    for _ in range(reps):
        _area_along_b(u, v, quad, ci, cc, qi, qc, ac, coef, nb)


@njit(cache=False)
def _loop_pass3(f, reps, a, b, c, nb):
    for _ in range(reps):
        f(data_pointer(a), data_pointer(b), data_pointer(c), nb)


@njit(cache=False)
def _loop_pass4(f, reps, a, b, c, nb, x):
    for _ in range(reps):
        f(data_pointer(a), data_pointer(b), data_pointer(c), nb, x)


@njit(cache=False)
def _loop_exponential(reps, u, f, gamma, quad, amp, sig, h, XI, nb, u0, Lk, phi2):
    for _ in range(reps):
        _block_exponential(u, f, gamma, quad, amp, sig, sig, h, XI, 0, 0, False, u0, Lk, phi2, nb)


def _fma_chains_intrinsic(width, chains):
    """An intrinsic: `chains` independent chains of width-wide llvm.fma, n times; stores their sum."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    def codegen(context, builder, signature, args):
        n, out = args
        V = ir.VectorType(ir.DoubleType(), width)
        name = f"llvm.fma.v{width}f64"
        fma = builder.module.globals.get(name) or ir.Function(builder.module, ir.FunctionType(V, [V, V, V]), name)
        a = ir.Constant(V, [0.999999] * width)
        b = ir.Constant(V, [1e-6] * width)
        pre = builder.block
        loop = builder.append_basic_block("loop")
        done = builder.append_basic_block("done")
        builder.branch(loop)
        builder.position_at_end(loop)
        i = builder.phi(n.type)
        i.add_incoming(ir.Constant(n.type, 0), pre)
        accs = []
        for k in range(chains):
            acc = builder.phi(V)
            acc.add_incoming(ir.Constant(V, [1.0 + k] * width), pre)
            accs.append(acc)
        new = [builder.call(fma, [acc, a, b]) for acc in accs]
        for acc, x in zip(accs, new):
            acc.add_incoming(x, loop)
        i1 = builder.add(i, ir.Constant(n.type, 1))
        i.add_incoming(i1, loop)
        builder.cbranch(builder.icmp_signed("<", i1, n), loop, done)
        builder.position_at_end(done)
        total = new[0]
        for x in new[1:]:
            total = builder.fadd(total, x)
        builder.store(builder.extract_element(total, ir.Constant(ir.IntType(32), 0)), out)
        return context.get_dummy_value()

    @intrinsic
    def chains_(typingctx, n, out):
        return types.void(n, out), codegen
    return chains_


def fma_peak(width=8, chains=16, n=20_000_000, repeat=5) -> float:
    """The single-thread FMA peak (G fused multiply-adds per second): independent vector chains of
    llvm.fma in registers (8 lanes: one AVX-512 register or two AVX2 ones), best of `repeat`."""
    k = _fma_chains_intrinsic(width, chains)

    @njit(cache=False)
    def run(n, out):
        k(n, data_pointer(out))
    out = np.zeros(1)
    run(1000, out)
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(n, out)
        best = min(best, time.perf_counter() - t0)
    return width * chains * n / best * 1e-9


def pass_flops(P) -> dict:
    """Floating-point operations per realisation of each pass, counted from the tables as the passes do them
    (a cubic gradient entry: its product, two multiplies and two adds; quartic: one product more)."""
    (gp3, _, _, gp4, _, _), (hp3, _, _, hp4, _, _) = output_ordered_tables(P)
    n3, n4, h3, h4 = int(gp3[-1]), int(gp4[-1]), int(hp3[-1]), int(hp4[-1])
    a3 = int(np.count_nonzero(P.cubic_coef[:, 1])) if len(P.cubic_coef) else 0
    a4 = int(np.count_nonzero(P.quartic_coef[:, 1])) if len(P.quartic_coef) else 0
    n = P.n_modes
    return {"gradients": 2 * n + 5 * n3 + 6 * n4, "area-Hessian product": n + 5 * h3 + 10 * h4,
            "area polynomial": 9 * n + 28 * a3 + 33 * a4}


def pieces(P, nb, reps=200, repeat=5) -> dict:
    """us per call of each piece of a batched block step at a block of nb realisations (module docstring)."""
    h = max_stable_step(P, 1.0, 1.0)
    u0 = np.repeat(sphere_state(P)[None], nb, axis=0)
    r = simulate_ensemble(P, u0, t_end=200 * h, step=h, record_every=200, flow=FlowProtocol.constant(1.0, 1.0),
                          seed=3, batched=True)
    u = np.ascontiguousarray(r.u[:, -1, :].T)               # (mode, realisation): the block's layout
    n = P.n_modes
    grad_t, hess_t = output_ordered_tables(P)
    gen = generated_passes(P, (grad_t, hess_t))
    ge, ga, v, hv, f = (np.empty((n, nb)) for _ in range(5))
    a1, a2, sig = np.empty(nb), np.empty(nb), np.zeros(nb)
    coef = np.empty((5, nb))
    XI = np.random.default_rng(0).standard_normal((nb, 1, n))
    u0b, Lk, phi2 = (np.empty((n, nb)) for _ in range(3))
    _loop_gradients(1, u, P.quad, grad_t, ge, ga, nb, a1, a2)
    v[:] = P.gamma[:, None] * ga
    f[:] = -P.gamma[:, None] * ge
    amp = np.sqrt(2.0 * P.thermal * P.gamma)
    calls = {"gradients": lambda k: _loop_gradients(k, u, P.quad, grad_t, ge, ga, nb, a1, a2),
             "area-Hessian product": lambda k: _loop_hessian(k, u, v, P.quad, hess_t, hv, nb, a1),
             "area polynomial": lambda k: _loop_area(k, u, v, P.quad, P.cubic_index, P.cubic_coef, P.quartic_index,
                                                     P.quartic_coef, P.area_constant, coef, nb),
             "generated gradients": lambda k: _loop_pass3(gen[0], k, u, ge, ga, nb),
             "generated area-Hessian product": lambda k: _loop_pass3(gen[1], k, u, v, hv, nb),
             "generated area polynomial": lambda k: _loop_pass4(gen[2], k, u, v, coef, nb, P.area_constant),
             "exponential and noise": lambda k: _loop_exponential(k, u.copy(), f, P.gamma, P.quad, amp, sig, h, XI,
                                                                   nb, u0b, Lk, phi2)}
    out = {}
    for name, call in calls.items():
        call(1)
        best = min(_timed(call, reps) for _ in range(repeat))
        out[name] = best / reps * 1e6
    return out


def _timed(call, reps):
    t0 = time.perf_counter()
    call(reps)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, nargs="+", default=[4, 6, 8, 10])
    ap.add_argument("--ensembles", type=int, nargs="+", default=[1, 8, 32, 128])
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--pieces-block", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per path, in turn (the best is kept)")
    args = ap.parse_args(argv)
    threads = numba.get_num_threads()
    rows = []
    problems = {q: problem_from_kernel(kernel_for(TruncationKey(q_max=q)), viscosity_contrast=1.0, thermal=0.04,
                                       excess_area=0.64) for q in args.q}
    for q, P in problems.items():
        for n in args.ensembles:
            rate, warm = measure(P, n, args.seconds, args.repeat)
            old, new, gen = rate["single"], rate["tables"], rate["generated"]
            for name in ("tables", "generated"):
                assert np.array_equal(warm[name].u, warm["single"].u, equal_nan=True), f"{name}: the bits changed"
            rows.append((q, P.n_modes, n, batch_block(n, threads) if n >= 8 else "-", old, new, new / old, gen,
                         gen / old))
            print(rows[-1], flush=True)
    lines = ["# exp_euler throughput: batched ensembles against the single path\n",
             f"`python benchmarks/ensemble_throughput.py` on {platform.processor() or platform.machine()}, "
             f"{os.cpu_count()} cores, {threads} numba threads; realisation-steps per second per thread "
             "(strain rate = vorticity = 1/t_kappa, excess area 0.64, lambda = 1, kT/kappa = 1/25, the largest "
             "stable step, a record every 10 steps), the batched path with the table-driven passes and with the "
             "generated ones (solvers.block_kernels; compilation excluded); every batched run's records equal the "
             "single path's bit for bit (asserted). Ensembles below 8 take the single path (ratio 1 by "
             "construction).\n",
             "| q_max | modes | ensemble | block | single path [1/s/core] | batched, tables [1/s/core] | ratio "
             "| batched, generated [1/s/core] | ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for q, nm, n, blk, old, new, ratio, gen, gratio in rows:
        lines.append(f"| {q} | {nm} | {n} | {blk} | {old:.3g} | {new:.3g} | {ratio:.2f} | {gen:.3g} | {gratio:.2f} |")
    single = {r[0]: r[4] for r in rows if r[2] == args.pieces_block}
    lines += ["", f"Pieces of one batched block step at a block of {args.pieces_block} realisations (us per call, best "
              "of 5; the module docstring), against the single path's cost per realisation-step at the same "
              "ensemble (1/throughput). A speed-up of 4 needs the whole block step within "
              f"{args.pieces_block}/4 single steps; the table passes alone take the fraction shown of that budget:",
              "", "| q_max | passes | gradients | area-Hessian product | area polynomial | exponential and noise "
              "| table passes | single step (us) | budget for 4x (us) | table passes / budget | table passes, GFLOP/s "
              "| fraction of the FMA peak |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    peak = fma_peak()
    for q, P in problems.items():
        pc = pieces(P, args.pieces_block)
        one = 1e6 / single[q] if q in single else math.nan
        budget = args.pieces_block * one / 4.0
        flops = sum(pass_flops(P).values()) * args.pieces_block
        for kind, pre in (("tables", ""), ("generated", "generated ")):
            g, hp, ap = (pc[pre + k] for k in ("gradients", "area-Hessian product", "area polynomial"))
            rate = flops / (g + hp + ap) * 1e-3
            lines.append(f"| {q} | {kind} | {g:.1f} | {hp:.1f} | {ap:.1f} | {pc['exponential and noise']:.1f} "
                         f"| {g + hp + ap:.1f} | {one:.2f} | {budget:.1f} | {(g + hp + ap) / budget:.2f} | {rate:.1f} "
                         f"| {rate / (2 * peak):.2f} |")
            print(lines[-1], flush=True)
    lines += ["", "The FMA peak of one thread, measured (`fma_peak`: 16 independent chains of 8-lane llvm.fma in "
              f"registers, best of 5): {peak:.1f} "
              f"G fused multiply-adds/s = {2 * peak:.1f} GFLOP/s; the passes' operations are counted from the tables "
              "(`pass_flops`: the multiplies and adds each pass does per realisation; the passes use no fused "
              "multiply-adds, which would change their bits against the single path)."]
    lines += ["", f"Load average {os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f} (1 / 5 min) at the end."]
    out = ROOT / "benchmarks" / "results" / "ensemble_throughput.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
