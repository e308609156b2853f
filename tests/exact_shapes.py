"""Independent reference for the shape expansions (shared by the codegen tests).

The surface X = rho(theta, phi) e_r, rho = 1 + u00 + sum a Y, is differentiated symbolically; 2H and
dA come from the first and second fundamental forms (not from the variational formula used by
codegen.geometry), and the integrals are done by Gauss-Legendre (cos theta) x uniform (phi)
quadrature: spectral accuracy for these analytic integrands, about 1e-13 at the grids used.
"""

import numpy as np
import sympy as sp

from codegen.basis import real_harmonic_sympy

TH_S, PH_S = sp.symbols("theta phi")


def quadrature_grid(n_theta=48, n_phi=80):
    """(theta, phi, weights) of the product rule; the weights integrate d(cos theta) dphi."""
    x, w = np.polynomial.legendre.leggauss(n_theta)
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    TH, PH = np.meshgrid(np.arccos(x), phi, indexing="ij")
    return TH, PH, np.outer(w, np.full(n_phi, 2 * np.pi / n_phi))


def surface_functions(modes):
    """(amplitudes) -> (area, volume, energy/kappa, u00) of the exact shape at V = 4 pi/3, by quadrature."""
    amps = sp.symbols(f"a0:{len(modes)}")
    u00 = sp.Symbol("u00")
    rho = 1 + u00 + sum(a * real_harmonic_sympy(m, TH_S, PH_S) for a, m in zip(amps, modes))
    er = sp.Matrix([sp.sin(TH_S) * sp.cos(PH_S), sp.sin(TH_S) * sp.sin(PH_S), sp.cos(TH_S)])
    X = rho * er
    Xt, Xp = X.diff(TH_S), X.diff(PH_S)
    Xtt, Xtp, Xpp = Xt.diff(TH_S), Xt.diff(PH_S), Xp.diff(PH_S)
    fn = sp.lambdify((TH_S, PH_S, u00) + tuple(amps), [rho] + [c for v in (Xt, Xp, Xtt, Xtp, Xpp) for c in v],
                     "numpy")
    TH, PH, Wq = quadrature_grid(60, 96)

    def evaluate(a, u):
        vals = [np.asarray(v, dtype=float) * np.ones_like(TH) for v in fn(TH, PH, u, *a)]
        xt, xp, xtt, xtp, xpp = (np.stack(vals[1 + 3 * i: 4 + 3 * i]) for i in range(5))
        cr = np.cross(xt, xp, axis=0)
        jac = np.linalg.norm(cr, axis=0)
        n = cr / jac
        E, F, G = (xt * xt).sum(0), (xt * xp).sum(0), (xp * xp).sum(0)
        Lf, Mf, Nf = (xtt * n).sum(0), (xtp * n).sum(0), (xpp * n).sum(0)
        twoH = -(E * Nf - 2 * F * Mf + G * Lf) / (E * G - F * F)
        dA = jac / np.sin(TH)   # d theta = d(cos theta) / sin theta
        return np.sum(Wq * dA), np.sum(Wq * vals[0] ** 3 / 3), 0.5 * np.sum(Wq * twoH ** 2 * dA)

    def at_fixed_volume(a):
        u = 0.0
        for _ in range(40):  # Newton on V(u00) = 4 pi/3 (dV/du00 ~ 4 pi (1 + u00)^2)
            _, v, _ = evaluate(a, u)
            du = (v - 4 * np.pi / 3) / (4 * np.pi * (1 + u) ** 2)
            u -= du
            if abs(du) < 1e-14:
                break
        A, V, F = evaluate(a, u)
        return A, V, F, u

    return at_fixed_volume
