"""Step independence at the default step: does halving it move what the experiments measure?

Stage: a study on the integrators and the run plan's step rule (run on demand; ``--quick`` in CI).

For each scene (excess area 0.64, lambda = 1, kappa = 25 kT, with noise) the step a run would use
(``harmonicvesicle.runtime.accuracy_step`` with the default tolerances, stepper ``exp_heun``) is
compared with half of it, on common random numbers: every realisation draws standard normals for
the fine step h/2; the run at h uses the sums of consecutive pairs over sqrt 2 (the same Brownian
path, each setting's noise still i.i.d. standard normal). Per realisation, over the stretch after
the transient: mean and rms (standard deviation) of theta, mean A_3 (units of r0), and the
experiments' regime. Reported: the paired mean difference (h minus h/2) with its standard error,
against the tolerances of the step rule (0.01 rad for theta, 2 % for A_3), the regime fractions at
both steps and how many realisations change label. The rule is discontinuous: a realisation whose
rms theta lies within the step's own change of pi/5 flips under any perturbation, so the test is
on the fractions (net change at most twice the square root of the number of flips, the binomial
noise of symmetric flips). The same for ``exp_euler`` at its old default (the largest stable step)
shows what the previous default cost.

Scenes: the accuracy study's three at S = 10 (omega/s = 1, 2.5, 4: TT, TR, TU at q_max = 6) and
S = 10, Lambda = 1.3 and 1.7 at q_max = 4 and 8.

Usage: python studies/step_independence.py [--quick] [--out DIR]
Writes step_independence.md and step_independence.csv to --out (default studies/results).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.solvers import FlowProtocol, max_stable_step, simulate_ensemble  # noqa: E402
from harmonicvesicle.observe.section import regime_from_inclination, section_observables  # noqa: E402
from harmonicvesicle.observe.regimes import regime_name  # noqa: E402
from harmonicvesicle.kernels.cache import kernel_for  # noqa: E402
from harmonicvesicle.runtime import accuracy_step  # noqa: E402
from harmonicvesicle.model.spectral import problem_from_kernel, sphere_state  # noqa: E402

EXCESS_AREA, LAMBDA_VISC, THERMAL = 0.64, 1.0, 1.0 / 25.0
REC_DT = 0.1                   # t_kappa between records (above the stable steps: the rule, not the sampling, sets h)
TOL_THETA, TOL_REL = 0.01, 0.02


def strain_rate(S):
    return S * 3.0 * math.sqrt(3.0) * EXCESS_AREA / (14.0 * math.pi)


def omega_over_s(Lambda):
    return Lambda * 8.0 * math.sqrt(30.0 * math.pi) / ((23.0 * LAMBDA_VISC + 32.0) * math.sqrt(EXCESS_AREA))


def scenes(quick):
    # the accuracy study's scenes are given by omega/s; Lambda = (omega/s) / omega_over_s(1)
    out = [(n, 6, 10.0, ratio / omega_over_s(1.0)) for n, ratio in (("accuracy TT", 1.0), ("accuracy TR", 2.5),
                                                                      ("accuracy TU", 4.0))]
    for q in (4, 8):
        for L in (1.3, 1.7):
            out.append((f"Lambda {L}", q, 10.0, L))
    return out[3:5] if quick else out


def run(P, s, w, h, n_real, n_fine_steps, seed, scheme):
    """Records at REC_DT of n_real realisations at step h and h/2 on the same Brownian paths."""
    flow = FlowProtocol.constant(s, w)
    u0 = np.repeat(sphere_state(P)[None], n_real, axis=0)
    rec_coarse = int(round(REC_DT / h))
    out = {}
    for label, step, every in (("h", h, rec_coarse), ("h/2", h / 2, 2 * rec_coarse)):
        U = u0.copy()
        status = np.zeros((n_real, 3))
        rngs = [np.random.default_rng(x) for x in np.random.SeedSequence(seed).spawn(n_real)]
        chunk = 2 * rec_coarse * 50                       # fine steps per chunk (a whole number of records)
        recs = []
        done = 0
        while done < n_fine_steps:
            k = min(chunk, n_fine_steps - done)
            xi = np.stack([g.standard_normal((k, P.n_modes)) for g in rngs])
            if label == "h":
                xi = (xi[:, 0::2] + xi[:, 1::2]) / math.sqrt(2.0)
            r = simulate_ensemble(P, U, t_end=xi.shape[1] * step, step=step, record_every=every, flow=flow,
                                  noise=xi, t0=done * h / 2, initial_status=status, scheme=scheme)
            U = np.where(np.isfinite(r.u[:, -1]), r.u[:, -1], U)
            status = r.status
            recs.append(r.u)
            done += k
        out[label] = (np.concatenate(recs, axis=1), status)
    return out


def _counts(reg):
    return [int(np.sum(reg == c)) for c in (0, 1, 2)]


def _fractions(reg):
    return "/".join(str(c) for c in _counts(reg))


def statistics(P, U, n_skip):
    ob = section_observables(P.modes, U[:, n_skip:], 1.0, 4)
    th = ob.theta
    return {"mean_theta": th.mean(axis=1), "rms_theta": th.std(axis=1), "mean_A3": ob.amplitudes[:, :, 3].mean(axis=1),
            "regime": regime_from_inclination(th, axis=-1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two scenes, 8 realisations, short stretch (CI)")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    args = ap.parse_args(argv)
    n_real = 8 if args.quick else 32
    t0 = time.perf_counter()
    rows = []
    for name, q, S, Lambda in scenes(args.quick):
        P = problem_from_kernel(kernel_for(TruncationKey(q_max=q)), viscosity_contrast=LAMBDA_VISC,
                                thermal=THERMAL, excess_area=EXCESS_AREA)
        s = strain_rate(S)
        w = omega_over_s(Lambda) * s
        tau = S * Lambda / (2.0 * w)
        transient, stretch = (2.0, 6.0) if args.quick else (3.0, 20.0)
        h_default, how = accuracy_step(P, s, w, record_dt=REC_DT, stepper="exp_heun", tol_theta=TOL_THETA,
                                       tol_relative=TOL_REL)
        h_stable = max_stable_step(P, s, w, sphere_state(P))
        h_stable = REC_DT / math.ceil(REC_DT / h_stable)
        n_rec = int(round((transient + stretch) * tau / REC_DT))
        for scheme, h in (("exp_heun", h_default), ("exp_euler", h_stable)):
            r = run(P, s, w, h, n_real, 2 * n_rec * int(round(REC_DT / h)), 17, scheme)
            ok = (r["h"][1][:, 0] == 0) & (r["h/2"][1][:, 0] == 0)
            a, b = (statistics(P, r[k][0][ok], int(round(transient * tau / REC_DT))) for k in ("h", "h/2"))
            row = dict(scene=name, q_max=q, S=S, Lambda=Lambda, scheme=scheme, step=h, n=int(ok.sum()),
                       regimes_h="/".join(regime_name(c) for c in a["regime"][:4]) + ("..." if ok.sum() > 4 else ""),
                       regime_changes=int(np.sum(a["regime"] != b["regime"])),
                       fractions_h=_fractions(a["regime"]), fractions_h2=_fractions(b["regime"]),
                       flip_distance=float(np.max(np.abs(a["rms_theta"][a["regime"] != b["regime"]] - math.pi / 5)))
                       if np.any(a["regime"] != b["regime"]) else math.nan)
            for qty in ("mean_theta", "rms_theta", "mean_A3"):
                d = a[qty] - b[qty]
                row[f"{qty}"] = float(np.mean(b[qty]))
                row[f"d_{qty}"] = float(np.mean(d))
                row[f"se_{qty}"] = float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
            row["rel_d_A3"] = row["d_mean_A3"] / row["mean_A3"]
            # the regime rule is discontinuous: a realisation whose rms theta lies within the step's own
            # change of pi/5 flips label under any perturbation; what must not move is the fraction
            net = max(abs(x - y) for x, y in zip(_counts(a["regime"]), _counts(b["regime"])))
            row["net_fraction_change"] = net / max(1, row["n"])
            row["within"] = (abs(row["d_mean_theta"]) <= TOL_THETA and abs(row["d_rms_theta"]) <= TOL_THETA
                             and abs(row["rel_d_A3"]) <= TOL_REL
                             and net <= max(1.0, 2.0 * math.sqrt(row["regime_changes"])))
            rows.append(row)
            rule = f"{how.get('halvings', '-')} halvings" if scheme == "exp_heun" else "largest stable step"
            print(f"{name} q{q} {scheme} h={h:.4g} ({rule}): "
                  f"d rms theta {row['d_rms_theta']:+.4f} +- {row['se_rms_theta']:.4f}, "
                  f"d A3 {100 * row['rel_d_A3']:+.2f} %, regime changes {row['regime_changes']}/{row['n']}", flush=True)
    wall = time.perf_counter() - t0
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "step_independence.csv"), "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    lines = ["# Step independence at the default step\n",
             f"`python studies/step_independence.py{' --quick' if args.quick else ''}` ({wall:.0f} s wall on "
             f"{os.cpu_count()} cores). Excess area 0.64, lambda = 1, kT/kappa = 1/25, {n_real} realisations on "
             "common random numbers; differences are (step h) - (step h/2), paired, +- one standard error; "
             f"tolerances {TOL_THETA} rad (theta) and {100 * TOL_REL:g} % (A_3); `exp_heun` at the run's default "
             "step (accuracy rule), `exp_euler` at the old default (largest stable step).\n",
             "| scene | q_max | S | Lambda | scheme | step [t_kappa] | rms theta | d mean theta | d rms theta | "
             "<A_3>/r0 | d A_3 | TT/TR/TU at h | at h/2 | labels changed (max abs(rms - pi/5) of those) | within |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['q_max']} | {r['S']:g} | {r['Lambda']:.3f} | {r['scheme']} | {r['step']:.4g} | "
                     f"{r['rms_theta']:.3f} | {r['d_mean_theta']:+.4f} +- {r['se_mean_theta']:.4f} | "
                     f"{r['d_rms_theta']:+.4f} +- {r['se_rms_theta']:.4f} | {r['mean_A3']:.4f} | "
                     f"{100 * r['rel_d_A3']:+.2f} % | {r['fractions_h']} | {r['fractions_h2']} | "
                     f"{r['regime_changes']}/{r['n']}"
                     + (f" ({r['flip_distance']:.3f})" if r['regime_changes'] else "")
                     + f" | {'yes' if r['within'] else 'NO'} |")
    with open(os.path.join(args.out, "step_independence.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print(f"wrote {args.out}/step_independence.md in {wall:.0f} s")
    default_ok = all(r["within"] for r in rows if r["scheme"] == "exp_heun")
    return 0 if default_ok else 1


if __name__ == "__main__":
    sys.exit(main())
