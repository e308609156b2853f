"""Spectra of the contour harmonics: over a recorded stretch, at thermal equilibrium, and projected
from the 3D mode spectrum onto the equatorial section (docs/physics.md section 4).

Owns: the mean and fluctuation spectra of a stretch of A_q(t), the thermal spectrum eps(q) (and its
large-q form, the experiments' large-S tension), the equilibrium variances of the modes, and the exact
projection of a 3D mode spectrum onto the section's two-sided coefficients.
Stage: analysis. Imports errors and observe (the section's linear map), numpy.

* Projection of the 3D spectrum: ``r_q = r0 sum_l K_lq c_lq`` (K_lq =
  N_lq P_l^q(0), c_lq the complex mode), so independent modes give
  ``<|r_q|^2> = r0^2 sum_l K_lq^2 (<a_{l,q}^2> + <a_{l,-q}^2>)/2``; compare it
  with ``<A_q^2>`` (two-sided, as measured), not with ``eps(q)`` alone.
"""

from __future__ import annotations

import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.observe import as_mode_table, section_map

__all__ = ["stretch_spectra", "large_S_tension", "thermal_spectrum", "thermal_spectrum_large_q",
           "equilibrium_mode_variances", "projected_section_spectrum", "equilibrium_section_spectrum"]


# ------------------------------------------------------------------ spectra
def stretch_spectra(amplitudes, axis: int = -2):
    """Mean spectrum <A_q> and fluctuation spectrum a_q^2 = <(A_q - <A_q>)^2> over a stretch.

    ``amplitudes``: A_q(t), by default shaped (..., time, q) (the time axis is ``axis``); averages are
    plain time averages (ddof = 0). Returns (mean, fluctuation), each (..., q).
    """
    a = np.asarray(amplitudes, dtype=np.float64)
    mean = a.mean(axis=axis)
    fluct = np.mean((a - np.expand_dims(mean, axis)) ** 2, axis=axis)
    return mean, fluct


def large_S_tension(S, excess_area):
    """sigma_bar = sigma r0^2/kappa = 0.77 S sqrt(Delta), the experiments' large-S estimate."""
    return 0.77 * np.asarray(S, dtype=np.float64) * np.sqrt(np.asarray(excess_area, dtype=np.float64))


def thermal_spectrum(q, r0: float, kT: float, kappa: float, sigma_bar):
    """eps(q) = r0^2 kT / (kappa (q-1)(q+2)[q(q+1) + sigma_bar]) (length^2; q >= 2)."""
    q = np.asarray(q, dtype=np.float64)
    return r0 ** 2 * kT / (kappa * (q - 1.0) * (q + 2.0) * (q * (q + 1.0) + sigma_bar))


def thermal_spectrum_large_q(q, r0: float, kT: float, kappa: float, sigma_bar):
    """Large-q form r0^2 kT / (sigma r0^2 q^2 + kappa q^4) = r0^2 kT / (kappa (sigma_bar q^2 + q^4))."""
    q = np.asarray(q, dtype=np.float64)
    return r0 ** 2 * kT / (kappa * (sigma_bar * q ** 2 + q ** 4))


def equilibrium_mode_variances(modes_lm, kT: float, kappa: float, sigma_bar: float) -> np.ndarray:
    """<a_lm^2> = kT / (kappa (l-1)(l+2)[l(l+1) + sigma_bar]) per mode (dimensionless, shape (n,))."""
    l = as_mode_table(modes_lm)[:, 0].astype(np.float64)
    return kT / (kappa * (l - 1.0) * (l + 2.0) * (l * (l + 1.0) + sigma_bar))


def projected_section_spectrum(modes_lm, mode_variances, r0: float, q_obs: int,
                               about: str = "centroid") -> np.ndarray:
    """Variance <|r_q - <r_q>|^2> of the section's two-sided coefficients from the 3D mode spectrum.

    ``mode_variances``: per-mode variances <a_i^2> (shape (n,), independent modes, e.g.
    :func:`equilibrium_mode_variances`) or a full covariance (n, n). Linear in the modes
    (:func:`section_map`): <|r_q|^2> = r0^2 sum_ij M_qi conj(M_qj) C_ij; independent modes give
    r0^2 sum_l K_lq^2 (<a_{l,q}^2> + <a_{l,-q}^2>)/2 for q > 0. ``about="origin"``: coefficients about
    the 3D origin. ``about="centroid"`` (what contour_observables measures): the same for q != 1, and
    0 at q = 1 -- the shift to the area centroid removes the q = 1 part exactly at linear order and
    changes the others only at second order in the amplitudes. For a circular Gaussian r_q (q >= 1)
    A_q = |r_q| is Rayleigh: <A_q^2> = <|r_q|^2>, var(A_q) = (1 - pi/4) <|r_q|^2>; for a large mean
    amplitude (A_2 in TT) var(A_q) ~ <|r_q|^2>/2. At large q the projection decays as q^-3, not q^-4.
    """
    if about not in ("centroid", "origin"):
        raise ParameterError("about", about, "'centroid' or 'origin'")
    M = section_map(modes_lm, q_obs)
    C = np.asarray(mode_variances, dtype=np.float64)
    n = M.shape[1]
    if C.shape == (n,):
        out = (np.abs(M) ** 2) @ C
    elif C.shape == (n, n):
        out = np.einsum("qi,ij,qj->q", M, C, M.conj()).real
    else:
        raise ParameterError("mode_variances", C.shape, f"shape ({n},) or ({n}, {n})")
    out = r0 ** 2 * out
    if about == "centroid" and q_obs >= 1:
        out[1] = 0.0
    return out


def equilibrium_section_spectrum(modes_lm, r0: float, kT: float, kappa: float, sigma_bar: float, q_obs: int,
                                 about: str = "centroid") -> np.ndarray:
    """:func:`projected_section_spectrum` of the equilibrium mode variances (independent modes) of the
    truncation ``modes_lm``; pass a table to higher l for the untruncated membrane (the sum over l
    converges as l^-4 K_lq^2)."""
    return projected_section_spectrum(modes_lm, equilibrium_mode_variances(modes_lm, kT, kappa, sigma_bar),
                                      r0, q_obs, about)
