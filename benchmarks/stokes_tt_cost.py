"""Cost per unit of dimensionless time of the boundary-integral vesicle in shear against the spectral model at the
same shape resolution, printed as a markdown table (benchmarks/results/stokes_tt_cost.md).

    python benchmarks/stokes_tt_cost.py [--p 8 [10 ...]] [--q-max 8 [4 ...]] [--delta 0.1] [--chi 1] [--dt 0.1] [--time 2]

The same vesicle (excess area Delta, lambda 1, r0 = kappa = eta = 1, the time in t_kappa = eta r0^3/kappa) in
simple shear chi = eta r0^3 gammadot/kappa, from its quasi-spherical start (r proportional to 1 + a Y_22):
* boundary integrals (stokes.relax_in_flow): the semi-implicit step at grid degree p, dt, GMRES at 1e-10,
  preconditioned; after 5 warm-up steps, wall seconds over --time;
* the spectral model, noise free, all modes up to q_max (TruncationKey(q_max)), exact geometry, leading and
  second-order hydrodynamics: integrate_deterministic with the noise-free stepper a scene runs with
  (solvers.choose_stepper: radau from q_max 8 on; rtol 1e-8) over --time after a compiled warm-up run, wall
  seconds over --time.
A grid of degree p holds the radial shapes of degree <= p - 1 exactly (X = r r_hat has degree l + 1), the spectral
model those of degree <= q_max. One BLAS thread for the boundary integrals (inside the potentials); the load
average is printed (the machine may be shared).
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np


def boundary_integral_cost(p, delta, chi, dt, span):
    from harmonicvesicle.stokes import SphereGrid
    from harmonicvesicle.stokes.tank_treading import quasi_spherical, relax_in_flow

    r = relax_in_flow(quasi_spherical(SphereGrid(p), delta), chi / 2, chi / 2, dt, max_steps=5, tol=0.0)
    t0 = time.perf_counter()
    steps = max(1, round(span / dt))
    r = relax_in_flow(r.surface, chi / 2, chi / 2, dt, max_steps=steps, tol=0.0)
    return (time.perf_counter() - t0) / (steps * dt), float(np.mean(r.iterations))


def spectral_cost(q_max, hydrodynamics, delta, chi, span):
    from codegen.keys import TruncationKey
    from harmonicvesicle.kernels.cache import kernel_for
    from harmonicvesicle.model.spectral import onto_area, problem_from_kernel
    from harmonicvesicle.solvers import FlowProtocol, integrate_deterministic
    from harmonicvesicle.solvers.registry import choose_stepper

    P = problem_from_kernel(kernel_for(TruncationKey(q_max, hydrodynamics=hydrodynamics)), viscosity_contrast=1.0,
                            thermal=0.0, excess_area=delta, energy="exact")
    u0 = np.zeros(P.n_modes)
    u0[[j for j, (l, m) in enumerate(P.modes) if (l, m) == (2, 2)][0]] = math.sqrt(delta / 2)
    u0 = onto_area(P, u0)
    flow = FlowProtocol.constant(chi / 2, chi / 2)
    method = choose_stepper(False, q_max)
    integrate_deterministic(P, u0, np.array([0.0, 0.1]), flow=flow, method=method)     # compile and warm
    t0 = time.perf_counter()
    r = integrate_deterministic(P, u0, np.array([0.0, span]), flow=flow, method=method)
    return (time.perf_counter() - t0) / span, f"{method}, {int(np.sum(r.n_steps))} steps"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--p", type=int, nargs="+", default=[8], help="grid degrees of the boundary integrals")
    ap.add_argument("--q-max", type=int, nargs="+", default=[8], help="truncations of the spectral model")
    ap.add_argument("--delta", type=float, default=0.1)
    ap.add_argument("--chi", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=0.1)
    ap.add_argument("--time", type=float, default=2.0)
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; Delta {a.delta:g}, chi {a.chi:g}, "
          f"lambda 1, over {a.time:g} t_kappa\n")
    print("| solver | resolution | s per t_kappa | work |")
    print("|---|---|---|---|")
    for p in a.p:
        cost, its = boundary_integral_cost(p, a.delta, a.chi, a.dt, a.time)
        print(f"| boundary integrals, semi-implicit dt {a.dt:g} | p {p} | {cost:.3g} | {its:.1f} GMRES its per step |",
              flush=True)
    for q in a.q_max:
        for hyd in ("leading", "second"):
            cost, steps = spectral_cost(q, hyd, a.delta, a.chi, a.time)
            print(f"| spectral, {hyd} order, exact geometry | q_max {q} | {cost:.3g} | {steps} |", flush=True)


if __name__ == "__main__":
    main()
