"""The reduced two-variable models LTV, KFM and DBPVM (docs/physics.md section 2).

Stage: reference models. Time is measured in units of tau; the parameters of
all three models are

    S, Lambda, a1 = sqrt(Delta) Lambda1, a2 = sqrt(Delta) Lambda2

with a1 = a2 = 0 for LTV and a2 = 0 for KFM.

Two forms of the same vector field are provided:

* the (Theta, psi) form, written literally from the published equations
  (``ltv_polar``, ``kfm_polar``, ``dbpvm_polar``): used for fixed points and
  their stability, and as the independent statement the tests compare with;
* a singularity-free form on the unit sphere, used for integration. With

      n = (cos Theta cos 2psi, cos Theta sin 2psi, sin Theta)

  (so that n_x - i n_y is proportional to u_22 and n_z to -u_20: 2 psi is the
  longitude, Theta the latitude), the chain rule turns the equations into a
  polynomial vector field (derivation in ``sphere_rhs``; a test checks it
  against the polar form). The poles Theta = +-pi/2 (axisymmetric shapes
  about the vorticity axis), where the polar form is singular, are ordinary
  points of this form: trajectories pass through them.

A limit cycle winds around the z axis (psi runs through its whole range:
tumbling) or does not (trembling).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MODELS = ("ltv", "kfm", "dbpvm")

# indices into the parameter vector p
P_S, P_LAMBDA, P_A1, P_A2 = 0, 1, 2, 3
N_PARAMS = 4


def model_parameters(model: str, S: float, Lambda: float, excess_area: float | None = None,
                     Lambda1: float | None = None, Lambda2: float | None = None) -> np.ndarray:
    """Parameter vector [S, Lambda, a1, a2] of a model."""
    if model not in MODELS:
        raise ValueError(f"model = {model!r} is unknown; allowed: {', '.join(MODELS)}")
    a1 = a2 = 0.0
    if model in ("kfm", "dbpvm"):
        a1 = math.sqrt(excess_area) * Lambda1
    if model == "dbpvm":
        a2 = math.sqrt(excess_area) * Lambda2
    return np.array([S, Lambda, a1, a2], dtype=np.float64)


def required_parameters(model: str) -> tuple[str, ...]:
    """The dimensionless quantities a model needs."""
    if model == "ltv":
        return ("S", "Lambda")
    if model == "kfm":
        return ("S", "Lambda", "excess_area", "Lambda1")
    if model == "dbpvm":
        return ("S", "Lambda", "excess_area", "Lambda1", "Lambda2")
    raise ValueError(f"model = {model!r} is unknown; allowed: {', '.join(MODELS)}")


# ------------------------------------------------------------ polar forms
@njit(cache=True)
def ltv_polar(Theta, psi, S, Lam):
    """(dTheta/dt, dpsi/dt) of LTV, time in units of tau."""
    dpsi = 0.5 * S * (math.cos(2.0 * psi) / math.cos(Theta) - Lam)
    dTheta = -S * math.sin(Theta) * math.sin(2.0 * psi) + math.cos(3.0 * Theta)
    return dTheta, dpsi


@njit(cache=True)
def kfm_polar(Theta, psi, S, Lam, a1):
    """(dTheta/dt, dpsi/dt) of KFM (DBPVM with Lambda2 = 0); a1 = sqrt(Delta) Lambda1."""
    dpsi = 0.5 * S * (math.cos(2.0 * psi) / math.cos(Theta) - Lam)
    dTheta = (-S * (math.sin(Theta) - a1 * (math.cos(4.0 * Theta) + math.cos(2.0 * Theta)))
              * math.sin(2.0 * psi) + math.cos(3.0 * Theta))
    return dTheta, dpsi


@njit(cache=True)
def dbpvm_B(Theta, a1, a2):
    """B(Theta) = sin Theta - a1 (cos 4Theta + cos 2Theta) - a2 cos 2Theta, the factor of S sin 2psi in dTheta/dt."""
    return math.sin(Theta) - a1 * (math.cos(4.0 * Theta) + math.cos(2.0 * Theta)) - a2 * math.cos(2.0 * Theta)


@njit(cache=True)
def dbpvm_polar(Theta, psi, S, Lam, a1, a2):
    """(dTheta/dt, dpsi/dt) of DBPVM; a1 = sqrt(Delta) Lambda1, a2 = sqrt(Delta) Lambda2."""
    dpsi = 0.5 * S * (math.cos(2.0 * psi) / math.cos(Theta) * (1.0 + a2 * math.sin(Theta)) - Lam)
    dTheta = -S * dbpvm_B(Theta, a1, a2) * math.sin(2.0 * psi) + math.cos(3.0 * Theta)
    return dTheta, dpsi


@njit(cache=True)
def dbpvm_jacobian_polar(Theta, psi, S, Lam, a1, a2):
    """Jacobian d(dTheta/dt, dpsi/dt)/d(Theta, psi) of DBPVM, as (J_TT, J_Tp, J_pT, J_pp)."""
    sT, cT = math.sin(Theta), math.cos(Theta)
    s2p, c2p = math.sin(2.0 * psi), math.cos(2.0 * psi)
    B = dbpvm_B(Theta, a1, a2)
    dB = cT + a1 * (4.0 * math.sin(4.0 * Theta) + 2.0 * math.sin(2.0 * Theta)) + 2.0 * a2 * math.sin(2.0 * Theta)
    J_TT = -S * dB * s2p - 3.0 * math.sin(3.0 * Theta)
    J_Tp = -2.0 * S * B * c2p
    J_pT = 0.5 * S * c2p * (a2 + sT) / (cT * cT)
    J_pp = -S * s2p * (1.0 + a2 * sT) / cT
    return J_TT, J_Tp, J_pT, J_pp


# ------------------------------------------------------------ sphere form
@njit(cache=True)
def sphere_rhs(n, p, out):
    """dn/dt of DBPVM (and so of KFM, LTV) on the unit sphere; time in units of tau.

    With rho^2 = n_x^2 + n_y^2 = cos^2 Theta, cos 3Theta = rho (4 rho^2 - 3),
    cos 4Theta + cos 2Theta = 2 rho^2 (4 rho^2 - 3), cos 2Theta = 2 rho^2 - 1,
    the chain rule applied to the polar form gives (all 1/rho factors cancel):

      dn_x = -S n_x n_y [1 + 2 a1 n_z (4 rho^2 - 3) + 2 a2 n_z] - n_z n_x (4 rho^2 - 3) + S Lambda n_y
      dn_y =  S [1 - n_y^2 + a2 n_z - 2 a1 n_z (4 rho^2 - 3) n_y^2 - 2 a2 n_z n_y^2]
              - n_z n_y (4 rho^2 - 3) - S Lambda n_x
      dn_z = -S B n_y + rho^2 (4 rho^2 - 3),  B = n_z - 2 a1 rho^2 (4 rho^2 - 3) - a2 (2 rho^2 - 1)
    """
    S = p[0]
    Lam = p[1]
    a1 = p[2]
    a2 = p[3]
    x = n[0]
    y = n[1]
    z = n[2]
    r2 = x * x + y * y
    q = 4.0 * r2 - 3.0
    out[0] = -S * x * y * (1.0 + 2.0 * a1 * z * q + 2.0 * a2 * z) - z * x * q + S * Lam * y
    out[1] = (S * (1.0 - y * y + a2 * z - 2.0 * a1 * z * q * y * y - 2.0 * a2 * z * y * y)
              - z * y * q - S * Lam * x)
    B = z - 2.0 * a1 * r2 * q - a2 * (2.0 * r2 - 1.0)
    out[2] = -S * B * y + r2 * q


@njit(cache=True)
def polar_to_sphere(Theta, psi):
    return np.array([math.cos(Theta) * math.cos(2.0 * psi),
                     math.cos(Theta) * math.sin(2.0 * psi),
                     math.sin(Theta)])


def sphere_to_polar(n: np.ndarray):
    """(Theta, psi) of points n (last axis of length 3); psi in (-pi/2, pi/2]."""
    n = np.asarray(n, dtype=float)
    Theta = np.arcsin(np.clip(n[..., 2] / np.linalg.norm(n, axis=-1), -1.0, 1.0))
    psi = 0.5 * np.arctan2(n[..., 1], n[..., 0])
    return Theta, psi
