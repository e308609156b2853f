"""The Noguchi-Gompper two-variable form: its inclination equation, and its quasi-spherical limit.

Stage: reference models (beside LTV, KFM, DBPVM; docs/reduced.md, section "Noguchi-Gompper").

Noguchi and Gompper (Phys. Rev. Lett. 98, 128103 (2007)) describe a fluid vesicle in shear by two
variables, a shape parameter (in the later papers the Taylor deformation alpha_D = (L1 - L2)/(L1 + L2)
of the vesicle's section in the flow plane) and the inclination theta, with a Keller-Skalak-type
inclination equation

    dtheta/dt = (gammadot/2) [-1 + B cos 2theta]

whose coefficient B depends on the shape. The published coefficient functions (B(alpha_D) from Keller
and Skalak's ellipsoidal shell with the inner and membrane viscosities, the flow's driving of the
shape, the fitted free energy F(alpha_D), the shape friction) and the noise amplitudes of the later
papers are not implemented: only the papers' abstracts were at hand, not their equations
(docs/reduced.md lists what is missing). Nothing below stands in for them.

What is implemented, each piece derived here:

* the inclination equation at fixed shape and its closed-form solution (:func:`fixed_shape_motion`):
  tank-treading at theta = arccos(1/B)/2 for B >= 1, tumbling with period 2 pi/(gammadot sqrt(1 - B^2))
  for B < 1;
* the two-variable form of the leading-order (quasi-spherical) theory, i.e. LTV
  (docs/physics.md section 2) written in Noguchi and Gompper's variables (:func:`quasi_spherical_rhs`).
  With u_2,+-2 = (sqrt(Delta)/2) cos Theta exp(-+2i psi), the section of the shape in the flow plane
  has r(phi) = r0 [1 + ... + sqrt(15 Delta/(32 pi)) cos Theta cos 2(phi - psi)] (the m = 0 mode
  changes L1 and L2 alike), so

      alpha_D = alpha_max cos Theta,     alpha_max = sqrt(15 Delta/(32 pi)),     theta = psi,

  and LTV's equations (time in units of tau, gammadot tau = S Lambda in shear) become, per unit
  shear strain gammadot t,

      dtheta  = (1/2) [-1 + B cos 2theta],                 B = A0 / alpha_D
      dalpha_D = A0 [1 - (alpha_D/alpha_max)^2] sin 2theta - sigma (alpha_max/(S Lambda)) s c (4 c^2 - 3)

  with c = alpha_D/alpha_max = cos Theta, s = sqrt(1 - c^2) = |sin Theta|, sigma = sign Theta (the shape
  variable alone does not tell Theta > 0 from Theta < 0: the branch is a third, discrete, state), and

      A0 = alpha_max / Lambda = 30/(23 lambda + 32)        (Lambda of simple shear, any Delta).

  So at leading order the Keller-Skalak coefficient is B = 30/((23 lambda + 32) alpha_D) and the flow
  drives the shape with a coefficient that vanishes at the largest in-plane deformation alpha_max
  (the form is singular at alpha_D = 0, the poles, like LTV's polar form);
* its fixed points and its swinging window by the rule of the other reduced models
  (:func:`quasi_spherical_fixed_points`, :func:`quasi_spherical_window`), which are LTV's by the change
  of variables above.

Imports: the LTV fixed points, bifurcation points and classification of this package.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harmonicvesicle.observe.regimes import TR, TU
from harmonicvesicle.reduced.bifurcation import HOPF, fixed_point_bifurcations
from harmonicvesicle.reduced.fixedpoints import FP_DET, FP_PSI, FP_THETA, FP_TRACE, fixed_points
from harmonicvesicle.reduced.models import model_parameters
from harmonicvesicle.reduced.regimes import ClassifyOptions, classify

FIXED_SHAPE_TT, FIXED_SHAPE_TUMBLING = 0, 1

#: the seed's Table I rows for the Noguchi-Gompper model, read from the published phase diagram
#: (docs/reduced.md): (chi, Delta, S, (lambda range), (Lambda_TR range))
TABLE_I_ROWS = ((1.24, 0.44, 12.0, (7.86, 8.5), (1.82, 1.95)),
                (8.0, 0.91, 36.9, (5.86, 6.36), (2.05, 2.2)),
                (8.0, 1.44, 23.5, (4.96, 5.37), (2.25, 2.4)))

#: the names a sweep file may give the model; refused with NG_UNAVAILABLE (the published coefficients are missing)
NG_MODEL_NAMES = ("ng", "noguchi_gompper")
NG_UNAVAILABLE = ("the Noguchi-Gompper model is not available: its published coefficient functions (Keller and "
                  "Skalak's B(alpha_D), the fitted free energy F(alpha_D)) are not implemented, see docs/reduced.md")


# ------------------------------------------------------------ the inclination equation
@njit(cache=True)
def inclination_rate(theta, B):
    """dtheta/d(gammadot t) = (-1 + B cos 2theta)/2, the Keller-Skalak-type inclination equation."""
    return 0.5 * (-1.0 + B * math.cos(2.0 * theta))


def fixed_shape_motion(B: float) -> tuple[int, float, float]:
    """Motion at a fixed shape: (kind, theta of tank-treading, tumbling period in units of 1/gammadot).

    B >= 1: dtheta/dt = 0 at cos 2theta = 1/B; of the two roots the one with sin 2theta > 0 is stable
    (d/dtheta of the rate is -B sin 2theta), so tank-treading at theta = arccos(1/B)/2 (the period is NaN).
    0 <= B < 1: theta decreases through pi in a time  int_0^pi 2 dtheta/(1 - B cos 2theta)
    = 2 pi/sqrt(1 - B^2) (the angle is NaN).
    """
    if not (math.isfinite(B) and B >= 0.0):
        raise ValueError(f"B = {B!r} is not allowed; allowed: a finite number >= 0")
    if B >= 1.0:
        return FIXED_SHAPE_TT, 0.5 * math.acos(1.0 / B), math.nan
    return FIXED_SHAPE_TUMBLING, math.nan, 2.0 * math.pi / math.sqrt(1.0 - B * B)


# ------------------------------------------------------------ the quasi-spherical limit
@njit(cache=True)
def alpha_max(excess_area):
    """Largest in-plane Taylor deformation of the leading-order shapes: sqrt(15 Delta/(32 pi))."""
    return math.sqrt(15.0 * excess_area / (32.0 * math.pi))


@njit(cache=True)
def quasi_spherical_A0(S, Lam, excess_area):
    """A0 = alpha_max/Lambda (= 30/(23 lambda + 32) with simple shear's Lambda); S is not used."""
    return alpha_max(excess_area) / Lam


@njit(cache=True)
def quasi_spherical_rhs(theta, alpha, sigma, S, Lam, excess_area):
    """(dtheta, dalpha_D) per unit shear strain gammadot t of the leading-order theory in the NG variables.

    sigma = +1 or -1 is the sign of Theta (the branch); alpha in (0, alpha_max]. See the module docstring.
    """
    am = alpha_max(excess_area)
    A0 = am / Lam
    c = alpha / am
    s = math.sqrt(max(0.0, 1.0 - c * c))
    dtheta = 0.5 * (-1.0 + A0 / alpha * math.cos(2.0 * theta))
    dalpha = A0 * (1.0 - c * c) * math.sin(2.0 * theta) - sigma * am / (S * Lam) * s * c * (4.0 * c * c - 3.0)
    return dtheta, dalpha


def quasi_spherical_fixed_points(S: float, Lam: float, excess_area: float) -> np.ndarray:
    """Fixed points of the limit: rows (theta, alpha_D, sigma, stable), from LTV's solved fixed points.

    The change of variables is smooth away from Theta = 0 and the poles, and eigenvalue signs do not
    depend on the coordinates, so LTV's stability (trace < 0 < det) is the limit's.
    """
    table = fixed_points(S, Lam, 0.0, 0.0)
    am = alpha_max(excess_area)
    out = np.empty((table.shape[0], 4))
    for i in range(table.shape[0]):
        Th = table[i, FP_THETA]
        out[i] = (table[i, FP_PSI], am * math.cos(Th), 1.0 if Th >= 0.0 else -1.0,
                  1.0 if (table[i, FP_TRACE] < 0.0 and table[i, FP_DET] > 0.0) else 0.0)
    return out


def quasi_spherical_window(S: float, Lambda_grid: np.ndarray,
                           options: ClassifyOptions = ClassifyOptions()) -> tuple[float, float, float]:
    """The swinging window at this S by the rule of the other reduced models' Table I rows.

    Lower edge: the Hopf point of the psi < 0 fixed point (exact, from the bifurcation curve); upper edge:
    the first Lambda of ``Lambda_grid`` (increasing) whose attractor tumbles (the dynamical classification).
    Returns (Hopf Lambda, first tumbling Lambda, first trembling Lambda on the grid); NaN where absent.
    """
    hopf = [row[0] for row in fixed_point_bifurcations(float(S), 0.0, 0.0, 4001) if int(row[1]) == HOPF]
    first_tr = first_tu = math.nan
    for L in np.asarray(Lambda_grid, dtype=float):
        regime = classify(model_parameters("ltv", float(S), float(L)), options).regime
        if regime == TR and math.isnan(first_tr):
            first_tr = float(L)
        if regime == TU:
            first_tu = float(L)
            break
    return (min(hopf) if hopf else math.nan), first_tu, first_tr
