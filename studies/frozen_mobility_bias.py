"""Where does the frozen-mobility scheme's bias of the fixed-area law show? (run on demand; ``--quick`` smokes it)

Stage: a study on the kernels, the second-order noise scheme and the fixed-area law's ray chain.

``ito_tension="frozen_mobility"`` is the leading-order scheme with M(u) substituted: div(P M) without the shape
derivatives of M (no div M, T w, g.T w). For each (q_max, Delta, kT/kappa) inside the mobility validity map
(lambda 1, zero flow, expanded cubic energy and area):

* the size of the drift it misses, over equilibrium states (ray chain, 8 chains, every 40th of 4000 states):
  the rms over the states of |P (ito_drift(frozen) - ito_drift(full))| against the rms of the full tangential
  Ito drift |P ito_drift(full)| and of the whole tangential drift (the model's drift at zero flow plus the Ito
  drift); and the smallest eigenvalue of K(u) met (the mobility monitor's quantity);
* its bias of the law per degree: sum_m <u_lm^2> of exp_euler with "frozen_mobility" minus that of "full" on
  common Brownian paths (studies/fixed_area_reference.paired_ensemble_means, h = max_stable_step / 2), in % of
  the full scheme's value, the paired standard error, the unpaired standard error of one scheme's mean (what
  the law check against the chain must beat) and their ratio |bias| / se: the statistics a law test needs
  grows as (k / ratio)^2 for a margin of k standard errors.

Usage::

    python studies/frozen_mobility_bias.py --quick            # one point, nothing written
    python studies/frozen_mobility_bias.py                     # the grid below, 16 realisations over 200 t_kappa

Writes frozen_mobility_bias.md to --out (default studies/results/frozen_mobility_bias).
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from codegen.keys import TruncationKey  # noqa: E402
from fixed_area_reference import paired_ensemble_means, ray_mcmc  # noqa: E402
from harmonicvesicle.kernels.cache import kernel_for  # noqa: E402
from harmonicvesicle.model import (model_drift, model_gradients, noise_mobility, problem_from_kernel,  # noqa: E402
                                   smallest_relative_mobility)
from harmonicvesicle.solvers import max_stable_step  # noqa: E402
from harmonicvesicle.solvers.second_order_noise import ito_drift  # noqa: E402

GRID = ((2, 0.64, 0.04), (2, 2.5, 0.04), (2, 2.5, 0.2), (3, 0.64, 0.04), (3, 2.0, 0.04), (3, 2.0, 0.2),
        (4, 0.64, 0.04), (4, 0.64, 0.2), (4, 1.0, 0.04), (4, 1.0, 0.1), (4, 1.5, 0.04), (4, 1.5, 0.1),
        (4, 1.5, 0.2), (4, 1.75, 0.04), (4, 2.0, 0.04))


def missing_drift(P, U):
    """rms |P (frozen - full)| / rms |P full Ito drift|, the same over rms |P (Ito drift + model drift)|."""
    n = P.n_modes
    ge, ga, f = np.empty(n), np.empty(n), np.empty(n)
    args = (P.strain_coefficient, P.gamma, *P.tables, P.geometry, *P.flow_tables, P.hydro, f)
    miss = ito = total = 0.0
    for u in U:
        u = np.ascontiguousarray(u)
        model_gradients(u, *P.tables, P.geometry, ge, ga)
        w = noise_mobility(P, u) @ ga
        proj = np.eye(n) - np.outer(w, ga) / (ga @ w)
        full = proj @ ito_drift(P, u)
        d = proj @ ito_drift(P, u, frozen_mobility=True) - full
        model_drift(u, 0.0, 0.0, *args)
        miss += d @ d
        ito += full @ full
        total += np.sum((full + proj @ f) ** 2)
    return math.sqrt(miss / ito), math.sqrt(miss / total)


def point(q, delta, kt, *, n_real=16, t_run=200.0, chains=8, steps=4000, thin=40, seed=22):
    t = time.time()
    P = problem_from_kernel(kernel_for(TruncationKey(q, hydrodynamics="second"), notify=None),
                            viscosity_contrast=1.0, thermal=kt, excess_area=delta)
    U = ray_mcmc(P, n_chains=chains, n_steps=steps, n_burn=3000, seed=5, thin=thin).samples.reshape(-1, P.n_modes)
    row = dict(q=q, delta=delta, kt=kt, lam_min=float(np.min(smallest_relative_mobility(P, U))))
    row["miss_ito"], row["miss_total"] = missing_drift(P, U)
    try:
        degs, means, _ = paired_ensemble_means(P, h_fine=max_stable_step(P) / 2, multiples=(1,), n_real=n_real,
                                               settings=("full", "frozen_mobility"), t_run=t_run, seed=seed)
    except RuntimeError as exc:                       # a realisation stopped (the small-deformation limit)
        row["stopped"] = str(exc).split(";")[0].split(": ", 1)[-1][:150]
        row["seconds"] = time.time() - t
        return row
    a, b = means[("full", 1)], means[("frozen_mobility", 1)]
    m = a.mean(0)
    d = b - a
    root = math.sqrt(n_real)
    row.update(degrees=degs.tolist(), bias=100 * d.mean(0) / m, paired_se=100 * d.std(0, ddof=1) / root / m,
               se=100 * a.std(0, ddof=1) / root / m, seconds=time.time() - t)
    row["ratio"] = np.abs(row["bias"]) / row["se"]
    return row


def _fmt(x, nd=3):
    return ", ".join(f"{v:.{nd}f}" for v in x)


def report(rows, n_real, t_run) -> str:
    lines = [f"The frozen-mobility scheme against the full one (exp_euler, common Brownian paths, {n_real} "
             f"realisations over {t_run:g} t_kappa, h = max_stable_step / 2; lambda 1, zero flow, expanded energy). "
             "Missing drift: rms over chain states of the tangential drift the frozen scheme lacks, over the full "
             "tangential Ito drift and over the whole tangential drift. Bias, standard errors in % of "
             "sum_m <u_lm^2>, l = 2, 3, ...",
             "", "| q_max | Delta | kT/kappa | min eig K | missing / Ito | missing / total | bias % | paired se % "
             "| se of one scheme % | bias / se | s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = (f"| {r['q']} | {r['delta']} | {r['kt']} | {r['lam_min']:.3f} | {r['miss_ito']:.3f} | "
                f"{r['miss_total']:.4f} |")
        if "stopped" in r:
            lines.append(f"{head} {r['stopped']} | | | | {r['seconds']:.0f} |")
        else:
            lines.append(f"{head} {_fmt(r['bias'])} | {_fmt(r['paired_se'])} | {_fmt(r['se'])} | "
                         f"{_fmt(r['ratio'], 2)} | {r['seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--realisations", type=int, default=16)
    ap.add_argument("--t-run", type=float, default=200.0)
    ap.add_argument("--out", default=os.path.join(HERE, "results", "frozen_mobility_bias"))
    a = ap.parse_args()
    grid, n_real, t_run = (((2, 0.64, 0.04),), 4, 20.0) if a.quick else (GRID, a.realisations, a.t_run)
    rows = []
    for q, d, kt in grid:
        rows.append(point(q, d, kt, n_real=n_real, t_run=t_run))
        print(rows[-1], flush=True)
    text = report(rows, n_real, t_run)
    print(text)
    if a.quick:
        return
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "frozen_mobility_bias.md"), "w") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
