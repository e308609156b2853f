"""Benchmark of the stochastic integrator against jitcsde (run on demand, not a test).

REQUIRES ``pip install jitcsde`` (and a C compiler); it is deliberately not a dependency
of the project. Without it the script stops with a message saying so.

Measures, side by side in one run (issue 4, "a benchmark side by side"):

1. steps per second per core of ``simulate_ensemble`` (stepper ``exp_euler``): one
   realisation with ``numba.set_num_threads(1)``, and the 2-core ensemble throughput (two
   realisations, two numba threads), for q_max = 2, 3, 4, 6, 8, 10, 12; excess area 0.64,
   lambda = 1, kT/kappa = 1/25, strain rate = vorticity = 1 (1/t_kappa), step 1e-3 t_kappa,
   recording every 100th step; compilation excluded (a warm-up run first);
2. jitcsde integrating the SAME SDE: the drift is written symbolically (symengine) from the
   SpectralProblem tables, generically (every quadratic, cubic, quartic, rotation and strain
   entry, nothing special-cased):

       f_i = omega (R u)_i + s c(lambda) e_i - Gamma_i (dF/du_i + sigma dA/du_i),
       sigma = gA . (rates - Gamma gE) / (gA . Gamma gA),

   with gE, gA, the rates and sigma as jitcsde helpers (evaluated once per drift call, as a
   jitcsde user would write it); the additive noise amplitudes sqrt(2 (kT/kappa) Gamma_i).
   jitcsde (SRA scheme for additive noise: two drift evaluations per step) is adaptive; it is
   made fixed-step by first_step = min_step = max_step = h and atol = 1e30 (no step is ever
   rejected or changed). Its integrate() loop is driven to (N + 1/2) h, i.e. N full steps and
   one half step; the number of steps is counted (a counting wrapper in a verification run)
   and the throughput is (steps) / (wall time). Compilation (compile_C) is timed apart from
   the integration. The drift is verified: one noise-free jitcsde step is compared with the
   same two-stage Runge-Kutta step built on our compiled ``drift``.

jitcsde has no constraint projection: its area drifts off A0 (reported), while our step
also does the exact OU factors, the Ito tension, the correction drift (an area-Hessian
product) and the Newton projection onto A = A0 every step: more work per step.

Usage:  python benchmarks/stochastic_throughput.py [--q ...] [--jitcsde-q ...] [--seconds S]
Writes benchmarks/results/stochastic_throughput.md (and prints it).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import jitcsde  # noqa: F401
    import symengine
except ImportError:  # pragma: no cover
    sys.exit("benchmarks/stochastic_throughput.py needs jitcsde (and symengine): pip install jitcsde")

import numba
import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]

from codegen.emit import emit  # noqa: E402
from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.kernels.loader import load_kernel  # noqa: E402
from harmonicvesicle.solvers import FlowProtocol, simulate_ensemble  # noqa: E402
from harmonicvesicle.solvers.exponential import _exp_euler_step  # noqa: E402
from harmonicvesicle.model.spectral import (area_along, area_hessian_times, drift, functional, gradients,  # noqa: E402
                                      problem_from_kernel, sphere_state)

STEP = 1e-3
STRAIN_RATE = 1.0
VORTICITY = 1.0
THERMAL = 1.0 / 25.0
EXCESS_AREA = 0.64
VISCOSITY_CONTRAST = 1.0
RECORD_EVERY = 100
MAX_DEFORMATION = 0.8  # validity bound of our runs (default 0.5): noise at q_max >= 10 briefly crosses 0.5
SEGMENT = 500          # jitcsde steps per restart from the initial state


def make_problem(q):
    k = load_kernel(emit(TruncationKey(q)))
    return problem_from_kernel(k, viscosity_contrast=VISCOSITY_CONTRAST, thermal=THERMAL,
                               excess_area=EXCESS_AREA)


def n_couplings(P):
    return int(P.cubic_index.shape[0] + P.quartic_index.shape[0])


# ------------------------------------------------------------------ ours
def our_run(P, U0, n_steps, seed):
    flow = FlowProtocol.constant(STRAIN_RATE, VORTICITY)
    t0 = time.perf_counter()
    r = simulate_ensemble(P, U0, t_end=n_steps * STEP, step=STEP, record_every=RECORD_EVERY, flow=flow,
                          seed=seed, max_deformation=MAX_DEFORMATION)
    wall = time.perf_counter() - t0
    if not r.ok:
        raise RuntimeError(f"q_max run stopped: {r.messages}")
    return wall, r


def our_throughput(P, n_real, threads, seconds, repeats):
    """Best of ``repeats`` runs of about ``seconds`` each: total steps (all realisations) per second."""
    numba.set_num_threads(threads)
    U0 = np.stack([sphere_state(P)] * n_real)
    our_run(P, U0, 2 * RECORD_EVERY, 0)                   # compile / load from cache, warm up
    wall, _ = our_run(P, U0, 10 * RECORD_EVERY, 1)        # calibrate
    per_step = wall / (10 * RECORD_EVERY)
    n_steps = max(RECORD_EVERY, int(seconds / per_step) // RECORD_EVERY * RECORD_EVERY)
    best = math.inf
    for rep in range(repeats):
        wall, _ = our_run(P, U0, n_steps, 2 + rep)
        best = min(best, wall)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return n_real * n_steps / best, n_steps


# ------------------------------------------------------------------ jitcsde
def jitcsde_system(P):
    """Symbolic drift, helpers and noise of the same SDE, written from the tables."""
    from jitcsde import y

    n = P.n_modes
    Y = [y(i) for i in range(n)]
    R = symengine.RealDouble
    gE_terms = [[R(2.0 * P.quad[i, 0]) * Y[i]] if P.quad[i, 0] != 0 else [] for i in range(n)]
    gA_terms = [[R(2.0 * P.quad[i, 1]) * Y[i]] if P.quad[i, 1] != 0 else [] for i in range(n)]
    for idx, coef in ((P.cubic_index, P.cubic_coef), (P.quartic_index, P.quartic_coef)):
        for t in range(idx.shape[0]):
            ind = [int(a) for a in idx[t]]
            for pos, i in enumerate(ind):
                others = ind[:pos] + ind[pos + 1:]
                prod = Y[others[0]]
                for o in others[1:]:
                    prod = prod * Y[o]
                if coef[t, 0] != 0.0:
                    gE_terms[i].append(R(float(coef[t, 0])) * prod)
                if coef[t, 1] != 0.0:
                    gA_terms[i].append(R(float(coef[t, 1])) * prod)
    rate_terms = [[] for _ in range(n)]
    for t in range(P.rot_index.shape[0]):
        rate_terms[int(P.rot_index[t, 0])].append(R(VORTICITY * float(P.rot_coef[t])) * Y[int(P.rot_index[t, 1])])
    for t in range(P.strain_index.shape[0]):
        rate_terms[int(P.strain_index[t])].append(R(STRAIN_RATE * P.strain_coefficient * float(P.strain_value[t])))
    gE = [symengine.Symbol(f"gE_{i}") for i in range(n)]
    gA = [symengine.Symbol(f"gA_{i}") for i in range(n)]
    rt = [symengine.Symbol(f"rate_{i}") for i in range(n)]
    num, den, sig = symengine.symbols("tension_num tension_den sigma_bar")
    helpers = []
    for i in range(n):
        helpers.append((gE[i], symengine.Add(*gE_terms[i]) if gE_terms[i] else symengine.Integer(0)))
        helpers.append((gA[i], symengine.Add(*gA_terms[i]) if gA_terms[i] else symengine.Integer(0)))
        helpers.append((rt[i], symengine.Add(*rate_terms[i]) if rate_terms[i] else symengine.Integer(0)))
    G = [R(float(g)) for g in P.gamma]
    helpers.append((num, symengine.Add(*[gA[i] * (rt[i] - G[i] * gE[i]) for i in range(n)])))
    helpers.append((den, symengine.Add(*[G[i] * gA[i] * gA[i] for i in range(n)])))
    helpers.append((sig, num / den))
    f = [rt[i] - G[i] * (gE[i] + sig * gA[i]) for i in range(n)]
    noise_scale = symengine.Symbol("noise_scale")
    amp = np.sqrt(2.0 * P.thermal * P.gamma)
    g = [noise_scale * R(float(a)) for a in amp]
    return f, g, helpers, noise_scale


def jitcsde_build(P):
    from jitcsde import jitcsde as JiTCSDE

    t0 = time.perf_counter()
    f, g, helpers, noise_scale = jitcsde_system(P)
    sde = JiTCSDE(f, g, helpers=helpers, n=P.n_modes, additive=True, control_pars=[noise_scale], verbose=False,
                  module_location=None)
    t1 = time.perf_counter()
    tmp = tempfile.mkdtemp(prefix="jitcsde_bench_")
    cwd = os.getcwd()
    try:
        os.chdir(tmp)
        # chunk_size=0: jitcsde 1.6.2's chunked helper code does not compile (gcc: 'f' undeclared in
        # f_helpers.c, definitions_f_helpers implicit) once there are more helpers than chunk_size
        sde.compile_C(simplify=False, chunk_size=0)
    finally:
        os.chdir(cwd)
    t2 = time.perf_counter()
    if not sde.compile_attempt:
        raise RuntimeError("jitcsde did not compile C code (it would fall back to its Python core)")
    return sde, t1 - t0, t2 - t1


def jitcsde_fixed_step(sde, u0, noise, seed):
    sde.set_seed(seed)
    sde.set_initial_value(u0, 0.0)       # resets the C integrator; the next call re-initiates it
    sde.set_integration_parameters(atol=1e30, rtol=0.0, first_step=STEP, min_step=STEP, max_step=STEP)
    sde.set_parameters(float(noise))


def jitcsde_integrate_counted(sde, n_steps):
    """Integrate to (n + 1/2) h counting every step attempt and its size (verification run)."""
    sizes = []
    orig = sde._adjust_step_size

    def counting(actual_dt):
        ok = orig(actual_dt)
        sizes.append((actual_dt, ok))
        return ok

    sde._adjust_step_size = counting
    try:
        sde.integrate((n_steps + 0.5) * STEP)
    finally:
        del sde._adjust_step_size
    return sizes


def verify_jitcsde(sde, P, u0):
    """One noise-free step against the same two-stage RK (jitcsde's SRA drift part) on our drift;
    and the step control: n full steps of exactly h, one half step, nothing rejected."""
    jitcsde_fixed_step(sde, u0, 0.0, 1)
    got = sde.integrate(STEP)
    args = (STRAIN_RATE, VORTICITY, P.strain_coefficient, P.gamma, *P.tables, *P.flow_tables)
    k1 = np.empty_like(u0)
    k2 = np.empty_like(u0)
    drift(u0, *args, k1)
    drift(u0 + 0.75 * STEP * k1, *args, k2)
    ref = u0 + STEP * (k1 + 2.0 * k2) / 3.0
    drift_err = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref - u0)))
    jitcsde_fixed_step(sde, u0, 1.0, 1)
    sizes = jitcsde_integrate_counted(sde, 500)
    full = sum(1 for d, ok in sizes if ok and d == STEP)
    rejected = sum(1 for _, ok in sizes if not ok)
    if full != 500 or rejected or len(sizes) != 501:
        raise RuntimeError(f"jitcsde step control not fixed: {len(sizes)} attempts, {full} full, {rejected} rejected")
    return drift_err, len(sizes)


def jitcsde_throughput(sde, P, u0, seconds, repeats, segment=SEGMENT):
    """Steps per second of jitcsde's integrate(), in segments of ``segment`` steps restarted from u0
    (without the projection its area drifts off A0 and, over long runs, the state diverges); only the
    integrate() calls are timed, the restarts (re-initialisation of its C integrator) are not."""
    def timed(n_total, seed):
        wall = 0.0
        steps = 0
        worst = 0.0
        finite = True
        for k in range(max(1, n_total // segment)):
            jitcsde_fixed_step(sde, u0, 1.0, seed * 100003 + k)
            t0 = time.perf_counter()
            final = sde.integrate((segment + 0.5) * STEP)
            wall += time.perf_counter() - t0
            steps += segment + 1           # segment full steps and the half step (verified)
            area = functional(np.ascontiguousarray(final), *P.tables, 1, P.area_constant)
            dev = (area - P.area0) / (P.area0 - P.area_constant)
            worst = dev if abs(dev) > abs(worst) else worst
            finite = finite and bool(np.all(np.isfinite(final)))
        return wall, steps, worst, finite

    timed(segment, 0)
    wall, steps, _, _ = timed(2 * segment, 1)
    n = max(segment, int(seconds / (wall / steps)))
    best = None
    for rep in range(repeats):
        run = timed(n, 2 + rep)
        if best is None or run[1] / run[0] > best[1] / best[0]:
            best = run
    wall, steps, worst, finite = best
    return steps / wall, steps, float(worst), finite


# ------------------------------------------------------------------ cost breakdown of our step
@njit
def _time_step(u, h, s, w, sc, gamma, amp, thermal, quad, ci, cc, qi, qc, geo, ri, rc, si, sv, ac, a0, xi, work):
    for k in range(xi.shape[0]):   # exp_euler with the correction drift and the full Ito tension, constrained
        _exp_euler_step(u, h, s, w, sc, gamma, amp, thermal, True, True, False, True, quad, ci, cc, qi, qc, geo, ri,
                        rc, si, sv, ac, a0, xi[k], work)


@njit
def _time_gradients(u, quad, ci, cc, qi, qc, ge, ga, reps):
    for _ in range(reps):
        gradients(u, quad, ci, cc, qi, qc, ge, ga)


@njit
def _time_functional(u, quad, ci, cc, qi, qc, reps):
    s = 0.0
    for _ in range(reps):
        s += functional(u, quad, ci, cc, qi, qc, 1, 0.0)
    return s


@njit
def _time_hessian(u, v, quad, ci, cc, qi, qc, out, reps):
    for _ in range(reps):
        area_hessian_times(u, v, quad, ci, cc, qi, qc, out)


@njit
def _time_area_line(u, v, quad, ci, cc, qi, qc, area_constant, coef, reps):
    """The projection's one sweep: coefficients of the polynomial A(u + mu v) (spectral.area_along)."""
    for _ in range(reps):
        area_along(u, v, quad, ci, cc, qi, qc, area_constant, coef)


def cost_breakdown(P, reps_target=0.3):
    """Wall time of one exp_euler step and of its table sweeps (one thread), microseconds."""
    numba.set_num_threads(1)
    n = P.n_modes
    U0 = sphere_state(P)[None, :]
    _, r = our_run(P, U0, 1000, 7)
    u = np.ascontiguousarray(r.u[0, -1])
    tabs = P.tables
    amp = np.sqrt(2.0 * P.thermal * P.gamma)
    work = np.empty((5, n))
    rng = np.random.default_rng(3)

    def per_call(fn, *a, reps):
        fn(*a, 1)                                  # compile
        best = math.inf
        for _ in range(3):                         # best of 3 (the machine may be shared)
            t0 = time.perf_counter()
            fn(*a, reps)
            best = min(best, time.perf_counter() - t0)
        return best / reps * 1e6

    ge = np.empty(n)
    ga = np.empty(n)
    out = np.empty(n)
    _time_gradients(u, *tabs, ge, ga, 1)
    t0 = time.perf_counter()
    _time_gradients(u, *tabs, ge, ga, 50)
    est = max((time.perf_counter() - t0) / 50, 1e-8)
    reps = max(50, int(reps_target / est / 4))
    t_grad = per_call(_time_gradients, u, *tabs, ge, ga, reps=reps)
    t_fun = per_call(_time_functional, u, *tabs, reps=reps)
    t_hess = per_call(_time_hessian, u, ge, *tabs, out, reps=reps)
    t_line = per_call(_time_area_line, u, ge, *tabs, P.area_constant, np.empty(5), reps=reps)
    xi = rng.standard_normal((max(50, reps // 4), n))
    uu = u.copy()
    _time_step(uu, STEP, STRAIN_RATE, VORTICITY, P.strain_coefficient, P.gamma, amp, P.thermal, *tabs, P.geometry,
               *P.flow_tables, P.area_constant, P.area0, xi[:2], work)
    t_step = math.inf
    for _ in range(3):
        uu = u.copy()
        t0 = time.perf_counter()
        _time_step(uu, STEP, STRAIN_RATE, VORTICITY, P.strain_coefficient, P.gamma, amp, P.thermal, *tabs, P.geometry,
                   *P.flow_tables, P.area_constant, P.area0, xi, work)
        t_step = min(t_step, (time.perf_counter() - t0) / xi.shape[0] * 1e6)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return dict(step=t_step, grad=t_grad, fun=t_fun, hess=t_hess, line=t_line)


# ------------------------------------------------------------------ report
def machine_note():
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    except Exception:  # pragma: no cover
        gcc = "unknown"
    import jitcsde as J
    return (f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}; Python "
            f"{platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, jitcsde "
            f"{getattr(J, '__version__', '?')}, symengine {symengine.__version__}, {gcc} (jitcsde's default flags "
            f"-O3 -ffast-math -march=native)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", type=int, nargs="+", default=[2, 3, 4, 6, 8, 10, 12])
    ap.add_argument("--jitcsde-q", type=int, nargs="+", default=[2, 3, 4, 6, 8])
    ap.add_argument("--seconds", type=float, default=1.5, help="wall time of one timed run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per measurement (best is kept)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    a = ap.parse_args(argv)
    load0 = os.getloadavg()
    rows = []
    breakdown = {}
    for q in a.q:
        P = make_problem(q)
        row = dict(q=q, n=P.n_modes, nc=n_couplings(P))
        row["ours1"], row["our_steps"] = our_throughput(P, 1, 1, a.seconds, a.repeats)
        row["ours2"], _ = our_throughput(P, 2, 2, a.seconds, a.repeats)
        breakdown[q] = cost_breakdown(P)
        if q in a.jitcsde_q:
            sde, t_sym, t_comp = jitcsde_build(P)
            u0 = sphere_state(P)
            drift_err, attempts = verify_jitcsde(sde, P, u0)
            rate, steps, area_dev, finite = jitcsde_throughput(sde, P, u0, a.seconds, a.repeats)
            # ours once more right after jitcsde, so both see the same machine load; keep the better
            again, _ = our_throughput(P, 1, 1, a.seconds, a.repeats)
            row["ours1"] = max(row["ours1"], again)
            row.update(jit=rate, jit_steps=steps, jit_sym=t_sym, jit_comp=t_comp, drift_err=drift_err,
                       area_dev=area_dev, finite=finite)
        rows.append(row)
        print(row, breakdown[q], flush=True)
    load1 = os.getloadavg()
    text = report(rows, breakdown, a, load0, load1)
    print(text)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "stochastic_throughput.md").write_text(text)


def report(rows, breakdown, a, load0, load1):
    L = ["# Stochastic throughput: exp_euler against jitcsde", "",
         f"Scene: excess area {EXCESS_AREA}, lambda = {VISCOSITY_CONTRAST:g}, kT/kappa = 1/25, strain rate = "
         f"vorticity = {STRAIN_RATE:g} / t_kappa, step {STEP:g} t_kappa, initial prolate l = 2 shape on the "
         f"constraint, recording every {RECORD_EVERY}th step and validity bound max_deformation = {MAX_DEFORMATION} (ours; the default 0.5 was crossed by a noisy realisation at q_max = 10 within 0.3 t_kappa; the bound only decides when to stop, the check costs the same). Best of {a.repeats} timed runs of about "
         f"{a.seconds:g} s each, compilation excluded (warm-up first).", "",
         "| q_max | modes | couplings | our steps/s/core | our 2-core steps/s | jitcsde steps/s | ratio | "
         "jitcsde compile s |",
         "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if "jit" in r:
            jit = f"{r['jit']:,.0f}"
            ratio = f"{r['ours1'] / r['jit']:.2f}"
            comp = f"{r['jit_comp']:.1f}"
        else:
            jit = ratio = comp = "-"
        L.append(f"| {r['q']} | {r['n']} | {r['nc']:,} | {r['ours1']:,.0f} | {r['ours2']:,.0f} | {jit} | {ratio} | "
                 f"{comp} |")
    L += ["", "couplings: entries of the cubic (and quartic) tables. ratio: our steps/s/core over jitcsde's "
          "steps/s (one core each). '-': jitcsde not run at that q_max.", "",
          "## How the comparison was made fair", "",
          "* Same SDE: jitcsde's drift is built with symengine from the same SpectralProblem tables, generically "
          "(gradients of F and A from the quadratic and cubic tables, rotation and strain rates, tension "
          "sigma = gA.(rates - Gamma gE)/(gA.Gamma gA) as Lagrange multiplier), with gE, gA, rates and sigma as "
          "helpers evaluated once per drift call; additive noise sqrt(2 (kT/kappa) Gamma_i). Checked: one "
          "noise-free jitcsde step equals the same two-stage Runge-Kutta step built on our compiled drift "
          "(relative difference below).",
          "* Same step: jitcsde is adaptive; it was pinned with first_step = min_step = max_step = 1e-3 and "
          "atol = 1e30, rtol = 0 (the error estimate never rejects or changes a step). A counting run (500 "
          "steps) verified 500 full steps of exactly 1e-3, one half step to (N + 1/2) h, no rejection; "
          "timed runs use the same driving, throughput = (N + 1) / wall time.",
          "* Same cost accounting: both include drawing the normal variates (ours: numpy per realisation "
          "stream, outside the compiled loop; jitcsde: its C generator) and both run on one thread. "
          "jitcsde's step loop and step-size control are Python (integrate() calls get_next_step, get_p, "
          "accept_step per step); that is its design and is counted.",
          "* Not the same work per step: jitcsde's SRA step evaluates the drift twice and has no constraint; "
          "our exp_euler step evaluates the gradients once, the area-Hessian product once (Ito tension and "
          "the correction drift of the fixed-area law), the exact OU factors (expm1 per mode), and projects "
          "onto A = A0 with a Newton solve (functional and gradient sweeps). jitcsde's area drifts off A0 "
          "(column 'area drift' below: the largest (A - A0)/(A0 - 4 pi) at the end of its 500-step segments; "
          "without the projection it diverges over long runs, so its timed runs restart from the initial "
          "state every 500 steps, and only the integrate() calls are timed).",
          "* jitcsde compile s: compile_C (C generation and gcc), apart from the symbolic build and from the "
          "integration.", "",
          "| q_max | jitcsde steps timed | symbolic build s | compile s | drift check (rel.) | area drift | "
          "finite |", "|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        if "jit" in r:
            L.append(f"| {r['q']} | {r['jit_steps']:,} | {r['jit_sym']:.2f} | {r['jit_comp']:.1f} | "
                     f"{r['drift_err']:.1e} | {r['area_dev']:+.2f} | {r['finite']} |")
    L += ["", "## Where our step's time goes (one thread, microseconds)", "",
          "Sweeps over the coupling tables, timed alone on a state of the run. A step makes three: the "
          "gradients of F and A, the area-Hessian product (Ito tension, correction drift) and the projection "
          "(the coefficients of the polynomial A(u + mu v), after which the scalar root costs nothing).", "",
          "| q_max | step | gradients | area Hessian x v | projection sweep | three sweeps / step |",
          "|---:|---:|---:|---:|---:|---:|"]
    for q, b in breakdown.items():
        est = b["grad"] + b["hess"] + b["line"]
        L.append(f"| {q} | {b['step']:.2f} | {b['grad']:.2f} | {b['hess']:.2f} | {b['line']:.2f} | "
                 f"{min(est / b['step'], 9.99):.0%} |")
    r6 = next((r for r in rows if r["q"] == 6 and "jit" in r), None)
    if r6 is not None and 6 in breakdown:
        b = breakdown[6]
        met = r6["ours1"] / r6["jit"] >= 10.0
        L += ["", "## Verdict at q_max = 6", "",
              f"Target: 10 x jitcsde's throughput. Measured ratio {r6['ours1'] / r6['jit']:.2f}: "
              f"{'met' if met else 'NOT met'}. Our step costs {b['step']:.1f} us: one gradient sweep "
              f"({b['grad']:.1f} us), one area-Hessian sweep ({b['hess']:.1f} us) and one projection sweep "
              f"({b['line']:.1f} us). jitcsde's SRA step at this size is {1e6 / r6['jit']:.1f} us (two drift "
              f"evaluations of generated C, no projection, its area drifting off the constraint). 10 x would "
              f"need a whole step in {0.1e6 / r6['jit']:.1f} us, less than one sweep over the coupling table "
              f"costs: per coupling, the compiled table loop and jitcsde's generated C cost about the same, so "
              f"the target cannot be reached by per-step efficiency at the same step; it would need a cheaper "
              f"coupling sum (e.g. products formed once and reused, a transform to physical space at large "
              f"q_max) or fewer sweeps (a fused gradient/Hessian pass)."]
    L += ["", "## Machine", "", machine_note(),
          f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load0)}, at end "
          f"{tuple(round(x, 2) for x in load1)}: the machine was shared with other processes, so absolute rates "
          "are noisy; ours and jitcsde's were measured back to back at each q_max (ours again after jitcsde, "
          "best kept).", ""]
    return "\n".join(L)


if __name__ == "__main__":
    main()
