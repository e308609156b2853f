"""Does the accuracy pilot pick the same step on the expanded energy as on the exact one? (run on demand)

The accuracy pilot (``runtime.step_choice._accurate_step``: halve from the stable step until halving once more
moves the noise-free observables by less than the tolerances) costs 10-20x more with exact geometry than with the
cubic tables. Running it on the expanded energy for an exact-geometry run would pay only if it chose the same
step. For q_max 4 and 6, Delta 0.64 and 1.0, S 10 and 30, Lambda 0.57, 1.3, 1.7, 3.0 (four-roll mill rates of
the project's convention, lambda 1, kT/kappa 0.04, record interval 0.1 t_kappa, exp_heun): the step chosen on
each energy, its halvings and the CPU time of each pilot chain. Results: benchmarks/results/pilot_energy.md.

    python benchmarks/pilot_energy.py [--out benchmarks/results/pilot_energy.md]
"""

from __future__ import annotations

import argparse
import math
import time

from codegen.keys import TruncationKey
from harmonicvesicle.kernels import kernel_for
from harmonicvesicle.model import problem_from_kernel
from harmonicvesicle.runtime.step_choice import _accurate_step


def rates(S: float, Lam: float, delta: float, lam: float = 1.0) -> tuple[float, float]:
    """Strain rate and vorticity (1/t_kappa) of (S, Lambda) at excess area delta (docs/physics.md)."""
    s = S * 3.0 * math.sqrt(3.0) * delta / (14.0 * math.pi)
    w = Lam * 8.0 * math.sqrt(30.0 * math.pi) / ((23.0 * lam + 32.0) * math.sqrt(delta)) * s
    return s, w


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/pilot_energy.md")
    a = ap.parse_args(argv)
    lines = ["| q_max | Delta | S | Lambda | exact: step (halvings) | expanded: step (halvings) | same | CPU exact / "
             "expanded (s) |", "|---|---|---|---|---|---|---|---|"]
    same = total = 0
    for q in (4, 6):
        k = kernel_for(TruncationKey(q), notify=None)
        for delta in (0.64, 1.0):
            P = {e: problem_from_kernel(k, viscosity_contrast=1.0, thermal=0.04, excess_area=delta, energy=e)
                 for e in ("exact", "expanded")}
            for S in (10.0, 30.0):
                for Lam in (0.57, 1.3, 1.7, 3.0):
                    s, w = rates(S, Lam, delta)
                    got = {}
                    for e, prob in P.items():
                        t0 = time.process_time()
                        h, info = _accurate_step(prob, s, w, record_dt=0.1, stepper="exp_heun")
                        got[e] = (h, info.get("halvings"), time.process_time() - t0)
                    eq = got["exact"][0] == got["expanded"][0]
                    same += eq
                    total += 1
                    lines.append(f"| {q} | {delta:g} | {S:g} | {Lam:g} | {got['exact'][0]:.4g} ({got['exact'][1]}) | "
                                 f"{got['expanded'][0]:.4g} ({got['expanded'][1]}) | {'yes' if eq else 'no'} | "
                                 f"{got['exact'][2]:.1f} / {got['expanded'][2]:.1f} |")
                    print(lines[-1], flush=True)
    head = (f"The accuracy pilot on the expanded energy picks the exact energy's step in {same} of {total} cases "
            "(`python benchmarks/pilot_energy.py`); the pilots therefore run on the run's own energy.\n\n")
    with open(a.out, "w") as f:
        f.write(head + "\n".join(lines) + "\n")
    print(head.strip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
