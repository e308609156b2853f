"""The flicker fit's bias with frame rate and integration time: exact camera frames of a fluctuating vesicle.

Each equatorial mode c_q(t) = sum_l K_lq c_lq(t) is a sum of complex Ornstein-Uhlenbeck processes c_lq of variance
kT / (kappa (l-1)(l+2)(l(l+1) + sigma_bar)) and relaxation time tau_l (the model's leading-order rate,
measured.flicker.relaxation_time). A camera frame is the exact time average of the contour over its exposure
(the OU process and its integral are jointly Gaussian: exact updates, no sub-step error). The contours are fitted
by measured.flicker with and without the exposure correction.

    python studies/flicker_bias.py [--frames 4000] [--seed 1]

writes studies/results/flicker_bias/flicker_bias.md: kappa and sigma_bar fitted against the frame interval at
full exposure (exposure = interval), uncorrected and corrected.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from harmonicvesicle.measured.flicker import (Camera, equatorial_weights, fit_flicker,  # noqa: E402
                                              fluctuation_spectrum, mode_variance, relaxation_time)

RADIUS_UM = 10.0
CAMERA = dict(viscosity_mPa_s=1.0, viscosity_contrast=1.0, temperature_K=295.0)


def camera_contours(kappa, sigma_bar, *, frames, interval_s, exposure_s, l_max=30, q_hi=24, n_phi=256, seed=0):
    """Radius rows (frames, n_phi) [um]: each frame the average of the contour over [t_k, t_k + exposure_s],
    t_k = k interval_s, from the stationary state (exact joint Gaussian steps of each OU mode and its integral)."""
    rng = np.random.default_rng(seed)
    cam = Camera(exposure_s=exposure_s, **CAMERA)
    ls, qs, ks = [], [], []
    for q in range(2, q_hi + 1):
        l, w = equatorial_weights(q, l_max)
        ls.append(l), qs.append(np.full(l.size, q)), ks.append(np.sqrt(w))
    l, q, K = (np.concatenate(x) for x in (ls, qs, ks))
    V = mode_variance(l, kappa, sigma_bar)                  # <|c_lq|^2>; real and imaginary parts V/2 each
    tau = relaxation_time(l, kappa, sigma_bar, RADIUS_UM, cam)
    s = np.sqrt(V / 2)

    def z():
        return rng.standard_normal(l.size) + 1j * rng.standard_normal(l.size)

    x = s * z()
    c = np.zeros((frames, q_hi + 1), dtype=complex)
    gap, te = interval_s - exposure_s, exposure_s
    eg, a = np.exp(-gap / tau), te / tau
    ea = np.exp(-a)
    var_x = 1 - ea ** 2                                     # per unit V/2, given the start
    var_i = tau ** 2 * (2 * a - 3 + 4 * ea - ea ** 2)
    cov = tau * (1 - ea) ** 2
    for k in range(frames):
        x = x * eg + s * np.sqrt(1 - eg ** 2) * z()
        if te > 0:
            z1, z2 = z(), z()                                # (x_end, integral) given x: 2 x 2 Cholesky per mode
            l11 = np.sqrt(var_i)
            l21 = cov / l11
            l22 = np.sqrt(np.maximum(var_x - l21 ** 2, 0))
            integral = x * tau * (1 - ea) + s * l11 * z1
            x = x * ea + s * (l21 * z1 + l22 * z2)
            frame = integral / te
        else:
            frame = x
        np.add.at(c[k], q, K * frame)
    full = np.zeros((frames, n_phi // 2 + 1), dtype=complex)
    full[:, : q_hi + 1] = c
    return RADIUS_UM * (1.0 + np.fft.irfft(full * n_phi, n_phi, axis=1))


def fit_both(radius, interval_s, exposure_s, *, q_min=2, q_max=20, l_max=30):
    """(uncorrected fit, corrected fit) of camera contours."""
    spec = fluctuation_spectrum(radius, interval_s, q_hi=24)
    plain = fit_flicker(spec, q_min=q_min, q_max=q_max, l_max=l_max)
    corr = fit_flicker(spec, q_min=q_min, q_max=q_max, l_max=l_max, camera=Camera(exposure_s=exposure_s, **CAMERA))
    return plain, corr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "flicker_bias" / "flicker_bias.md"))
    a = ap.parse_args(argv)
    kappa, sb = 20.0, 20.0
    cam = Camera(exposure_s=0.0, **CAMERA)
    taus = relaxation_time(np.array([2, 10, 20]), kappa, sb, RADIUS_UM, cam)
    rows = ["| frame interval = exposure [s] | kappa uncorrected [kT] | sigma_bar uncorrected | kappa corrected [kT] "
            "| sigma_bar corrected | chi2/dof (uncorr., corr.) |", "|---|---|---|---|---|---|"]
    for dt in (0.002, 0.005, 0.01, 0.02, 0.05, 0.1):
        r = camera_contours(kappa, sb, frames=a.frames, interval_s=dt, exposure_s=dt, seed=a.seed)
        p, c = fit_both(r, dt, dt)
        rows.append(f"| {dt:g} | {p.kappa_kT:.2f} +- {p.kappa_error:.2f} | {p.sigma_bar:.1f} +- {p.sigma_bar_error:.1f}"
                    f" | {c.kappa_kT:.2f} +- {c.kappa_error:.2f} | {c.sigma_bar:.1f} +- {c.sigma_bar_error:.1f} | "
                    f"{p.reduced_chi_square:.2f}, {c.reduced_chi_square:.2f} |")
        print(rows[-1], flush=True)
    head = (f"# Flicker fit against frame rate (python studies/flicker_bias.py --frames {a.frames} --seed {a.seed})\n\n"
            f"kappa = {kappa:g} kT, sigma_bar = {sb:g}, R = {RADIUS_UM:g} um, eta = 1 mPa s, lambda = 1, T = 295 K; "
            f"tau_2, tau_10, tau_20 = {taus[0]:.3g}, {taus[1]:.3g}, {taus[2]:.3g} s; {a.frames} frames, each the "
            "average over the whole frame interval; fit q = 2..20, l_max = 30.\n\n")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(head + "\n".join(rows) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
