"""The validity map: where do the cubic and quartic energy expansions agree with the exact geometry?

Stage: a study on the kernels, the integrators and the exact geometry (run on demand; ``--quick`` is the
smoke test).

For excess areas Delta = 0.05 .. 2.5 and q_max = 2 .. 12, at lambda = 1, noise free, for the energy models
"3" (cubic kernel), "4" (quartic kernel) and "exact" (exact geometry by quadrature, no expansion):

* **ground state at zero flow** (kind ``ground``).
  Expanded orders: (a) relaxation from the prolate l = 2 state (``spectral.sphere_state``) with the
  deterministic integrator (``choose_stepper(False, q_max)``) over doubling times t = 1, 2, 4, ... until the
  tension and the energy change by less than 1e-9 over a doubling; (b) a direct constrained local
  minimisation of the expanded F on A = A0 from the same start (scipy trust-constr in scaled variables
  with the analytic gradients and a small initial trust radius, so that it stays local, then Newton on
  the Lagrange (KKT) system with a finite-difference Hessian of the analytic gradients); both are reported with whether they agree, and the reduced Hessian of the
  Lagrangian (on the constraint's tangent space, the in-plane rotation removed) tells whether (b) is a
  local minimum. The expanded model's final shape is evaluated with the exact geometry: its exact energy
  and its true excess-area error A_exact(u) - A0 (the expansion's own area is A0 to round-off).
  Exact: the same constrained minimisation of the exact F on the exact A = A0 in the same mode space
  (``exact_geometry.ExactGeometry``); the quadrature grid is refined by 1.5 until
  ``ExactGeometry.convergence`` at the result is below 1e-11 (values) and 1e-9 (gradients). A second way,
  relaxation with the exact energy in the time integrator, runs through
  ``problem_from_kernel(kernel, ..., energy="exact")`` when that exists (column ``second_way``).
* **tank treading in simple shear** (kind ``tt``): s = omega = 1/t_kappa (s t_kappa = 1, i.e. chi =
  2 s t_kappa = 2; with lambda = 1, S = 7 pi chi/(3 sqrt3 Delta) = 8.46/Delta, Lambda = 0.708 sqrt(Delta)),
  integrated noise free from the model's ground state over doubling times until the inclination and the
  tension change by less than 1e-8 over a doubling (steady TT), or until the inclination keeps moving
  (not TT: from t = 8 on, two successive doubling segments in which theta moves by more than 0.01 rad,
  not shrinking by half from one segment to the next, and which the observed regime rule
  ``observe.regime_from_inclination`` calls TR or TU; that label is reported), t <= 2048 t_kappa.
  The inclination is ``observe.section_observables(...).theta`` (the second-moment tilt of the equatorial
  contour); the l = 2 in-plane angle 0.5 atan2(u_{2,-2}, u_{2,2}) is reported beside it. Exact: only
  through the ``energy="exact"`` path.

Runaway monitor: the integrations and the expanded minimisation stop where max |r/r0 - 1 - u_00| > 1.5 (the
integrators' default 0.8 would refuse the prolate start itself at Delta 2.5, where it is ~1.05); the exact
minimisation only needs a radial graph.

Tension sigma (units kappa/r0^2) is the drift's Lagrange multiplier -(grad F . Gamma grad A)/(grad A .
Gamma grad A) (in shear with the flow rates: the integrator's recorded sigma). Truncation: even degrees,
modes symmetric under z -> -z (``TruncationKey(q, odd=False, symmetric_only=True)``), exact for the prolate
ground state and for tank treading in the planar flow (the states keep both symmetries), for every energy
model, so that all are compared in the same mode space.

Agreement (expanded against exact at the same Delta and q_max):
  ground state |F - F_exact| < 0.1 kappa (2.5 kT at kappa = 25 kT) and
  |sigma - sigma_exact| < 0.1 |sigma_exact| + 0.5; TT: the same regime, |theta - theta_exact| < 0.02 rad
  and the tension as in the ground state. The expanded value is the relaxed one (the state a simulation
  reaches). "Trusted at Delta": agrees at every q_max computed, at this and every smaller Delta.

Usage::

    python studies/validity_map.py --quick            # smoke test (seconds)
    nohup nice python studies/validity_map.py &       # the full map (resumable: rows in the CSV are kept)
    python studies/validity_map.py --report-only      # tables and figure from the CSV

Writes validity_map.csv (one row per case, with timings), validity_map_states.npz (final states),
validity_map.md and validity_map.png to --out (default studies/results/validity_map).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
import traceback

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from codegen.keys import TruncationKey  # noqa: E402
from harmonicvesicle.model.exact_geometry import ExactGeometry, default_grid  # noqa: E402
from harmonicvesicle.solvers import FlowProtocol, choose_stepper, integrate_deterministic  # noqa: E402
from harmonicvesicle.observe.section import regime_from_inclination, section_observables  # noqa: E402
from harmonicvesicle.kernels.cache import kernel_for  # noqa: E402
from harmonicvesicle.model.spectral import functional, gradients, problem_from_kernel, sphere_state  # noqa: E402

DELTAS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.64, 1.0, 1.5, 2.0, 2.5)
QMAX = (2, 4, 6, 8, 10, 12)
ENERGIES = ("3", "4", "exact")
QUICK = dict(deltas=(0.2, 1.0), qmax=(2, 4))
VISCOSITY_CONTRAST = 1.0
SHEAR = 1.0                     # s t_kappa = omega t_kappa (simple shear), chi = 2

F_TOL = 0.1                     # kappa
SIGMA_REL, SIGMA_ABS = 0.1, 0.5
THETA_TOL = 0.02                # rad

RELAX_TOL = 1e-9                # tension and energy change over a doubling of time
RELAX_T_MAX = 2.0 ** 14
TT_TOL = 1e-8                   # inclination (rad) and tension change over a doubling
TT_T_FIRST, TT_T_MAX = 2.0, 2048.0
TT_RECORDS = 128                # records per doubling segment
GRID_TOL_VALUES, GRID_TOL_GRADS = 1e-11, 1e-9
AGREE_F, AGREE_SIGMA = 1e-7, 1e-5   # relaxation vs minimisation (relative to 1 + |value|)
MAX_DEFORMATION = 1.5           # runaway monitor of the expanded models, max |r/r0 - 1 - u_00| (the integrators'
                                # default 0.8 would refuse the prolate start itself at Delta 2.5, max ~1.05)

KEY_FIELDS = ("kind", "energy", "delta", "q_max")
FIELDS = (
    "kind", "energy", "delta", "q_max", "n_modes", "method", "status", "seconds",
    # ground state: the primary values (expanded: relaxation; exact: minimisation)
    "F", "sigma", "a2", "a4", "max_dev", "F_exact_of_shape", "area_error",
    # relaxation
    "relax_status", "relax_t", "relax_F", "relax_sigma", "relax_a4", "relax_F_exact", "relax_area_error",
    "relax_hess_eig", "relax_is_local_min", "relax_seconds",
    # constrained minimisation
    "min_status", "min_F", "min_sigma", "min_a4", "min_hess_eig", "min_is_local_min", "min_F_exact",
    "min_area_error", "min_kkt_residual", "min_seconds", "relax_min_agree",
    # exact grid
    "n_theta", "n_phi", "grid_conv_values", "grid_conv_grads",
    # second way for the exact model (relaxation / TT through problem_from_kernel(..., energy="exact"))
    "second_way",
    # tank treading
    "regime", "observed_regime", "tt_t", "theta", "theta_l2", "tt_sigma", "tt_F", "tt_a4", "tt_start",
    "tt_theta_span", "tt_sigma_mean",
    # marks (derived, against the exact row of the same kind, Delta and q_max)
    "ref_F", "ref_sigma", "ref_theta", "ref_regime", "dF", "dsigma", "dtheta", "agree_F", "agree_sigma",
    "agree_theta", "agree",
    "note",
)


# ------------------------------------------------------------------ models
def truncation(q_max: int, order: int) -> TruncationKey:
    return TruncationKey(int(q_max), odd=False, symmetric_only=True, energy_order=int(order))


_KERNELS: dict = {}


def kernel(q_max: int, order: int = 3):
    k = (q_max, order)
    if k not in _KERNELS:
        _KERNELS[k] = kernel_for(truncation(q_max, order))
    return _KERNELS[k]


def expanded_problem(q_max: int, order: int, delta: float):
    return problem_from_kernel(kernel(q_max, order), viscosity_contrast=VISCOSITY_CONTRAST, thermal=0.0,
                               excess_area=delta)


def exact_problem(q_max: int, delta: float, grid=None):
    """The exact-geometry SpectralProblem of the other engineer's path, or None where it does not exist yet."""
    try:
        return problem_from_kernel(kernel(q_max, 3), viscosity_contrast=VISCOSITY_CONTRAST, thermal=0.0,
                                   excess_area=delta, energy="exact", **({"grid": tuple(grid)} if grid else {}))
    except TypeError:
        return None


def exact_path_available() -> bool:
    try:
        problem_from_kernel(kernel(2, 3), viscosity_contrast=1.0, thermal=0.0, excess_area=0.1, energy="exact",
                            grid=default_grid(2))
        return True
    except TypeError:
        return False


class ExpandedModel:
    """F/kappa, A/r0^2 and their gradients of a kernel's polynomial expansion."""

    def __init__(self, problem):
        self.problem = problem
        self.modes = problem.modes
        self.tabs = problem.tables

    def all(self, u):
        u = np.ascontiguousarray(u, dtype=np.float64)
        ge, ga = np.empty(u.size), np.empty(u.size)
        gradients(u, *self.tabs, ge, ga)
        p = self.problem
        return (functional(u, *self.tabs, 1, p.area_constant), functional(u, *self.tabs, 0, p.energy_constant),
                ge, ga)

    def energy(self, u):
        return functional(np.ascontiguousarray(u, dtype=np.float64), *self.tabs, 0, self.problem.energy_constant)


class ExactModel:
    """The same interface on ExactGeometry (raises ValueError where the shape is not a radial graph)."""

    def __init__(self, geometry: ExactGeometry):
        self.g = geometry
        self.modes = geometry.modes

    def all(self, u):
        r = self.g.evaluate(np.asarray(u, dtype=np.float64))
        return r.area, r.energy, r.grad_energy, r.grad_area

    def energy(self, u):
        return self.g.evaluate(np.asarray(u, dtype=np.float64), gradients=False).energy


_GEOMETRIES: dict = {}


def geometry(modes, grid=None) -> ExactGeometry:
    modes = np.asarray(modes, dtype=np.int64)
    grid = tuple(grid) if grid is not None else default_grid(int(modes[:, 0].max()))
    key = (modes.tobytes(), grid)
    if key not in _GEOMETRIES:
        _GEOMETRIES[key] = ExactGeometry(modes, *grid)
    return _GEOMETRIES[key]


def converged_geometry(modes, u, grid=None, max_refine: int = 5):
    """The first grid of default, x1.5, x1.5^2 ... whose ``convergence`` at u is within the tolerances;
    returns (geometry, (values change, gradients change))."""
    g = geometry(modes, grid)
    for _ in range(max_refine + 1):
        try:
            cv, cg = g.convergence(u)
        except ValueError:
            cv = cg = math.inf
        if cv <= GRID_TOL_VALUES and cg <= GRID_TOL_GRADS:
            break
        g = geometry(modes, (int(math.ceil(1.5 * g.n_theta)), int(math.ceil(1.5 * g.n_phi))))
    return g, (cv, cg)


# ------------------------------------------------------------------ observables of a state
def degree_amplitude(modes, u, l: int) -> float:
    sel = np.asarray(modes)[:, 0] == l
    return float(np.sqrt(np.sum(np.asarray(u)[sel] ** 2))) if np.any(sel) else 0.0


def mode_index(modes, l: int, m: int) -> int:
    for i, (a, b) in enumerate(np.asarray(modes)):
        if a == l and b == m:
            return i
    raise KeyError((l, m))


def l2_angle(modes, u) -> float:
    """0.5 atan2(u_{2,-2}, u_{2,2}): the tilt of the l = 2 in-plane part (real harmonics with
    Y_{2,2} ~ cos 2 phi, Y_{2,-2} ~ sin 2 phi)."""
    return 0.5 * math.atan2(u[mode_index(modes, 2, -2)], u[mode_index(modes, 2, 2)])


def inclination(modes, u):
    """The observed inclination (observe.section_observables: second-moment tilt of the equatorial section)."""
    return section_observables(modes, np.asarray(u, dtype=np.float64), 1.0, 2).theta


def rotation_generator(modes, u) -> np.ndarray:
    """d/dalpha of the state rotated by alpha about z: (R u)_{l,-m} = m u_{l,m} (d/dphi Y_{l,m} = -m Y_{l,-m})."""
    modes = np.asarray(modes)
    out = np.zeros(len(modes))
    index = {(int(l), int(m)): i for i, (l, m) in enumerate(modes)}
    for i, (l, m) in enumerate(modes):
        if m != 0:
            out[index[(int(l), -int(m))]] += m * u[i]
    return out


def max_deviation(modes, u) -> float:
    """max |r/r0 - 1 - u_00| on the exact geometry's grid."""
    return float(np.max(np.abs(geometry(modes).jet(np.asarray(u, dtype=np.float64))[0])))


def drift_tension(gamma, gF, gA) -> float:
    return float(-np.dot(gF, gamma * gA) / np.dot(gA, gamma * gA))


def exact_of_shape(modes, u, area0):
    """(exact F, A_exact - A0) of a state, on a converged grid; NaN if not a radial graph."""
    try:
        g, _ = converged_geometry(modes, u, max_refine=3)
        r = g.evaluate(np.asarray(u, dtype=np.float64), gradients=False)
        return r.energy, r.area - area0
    except ValueError:
        return math.nan, math.nan


# ------------------------------------------------------------------ constrained minimisation
def lagrangian_hessian(model, u, sigma, eps: float = 1e-6):
    """Central differences of grad F + sigma grad A (symmetrised)."""
    n = u.size
    H = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = eps
        _, _, gFp, gAp = model.all(u + e)
        _, _, gFm, gAm = model.all(u - e)
        H[:, j] = ((gFp + sigma * gAp) - (gFm + sigma * gAm)) / (2 * eps)
    return 0.5 * (H + H.T)


def reduced_min_eigenvalue(H, gA, rot) -> float:
    """Smallest eigenvalue of H on {v : gA.v = 0, rot.v = 0} (the in-plane rotation is a zero mode)."""
    from scipy.linalg import null_space

    C = [gA]
    if np.linalg.norm(rot) > 1e-10 * max(1.0, np.linalg.norm(gA)):
        C.append(rot)
    Z = null_space(np.array(C))
    if Z.shape[1] == 0:
        return math.nan
    return float(np.min(np.linalg.eigvalsh(Z.T @ H @ Z)))


def stationary_point_eigenvalue(model, u, gamma) -> float:
    """Smallest eigenvalue of the reduced Hessian of the Lagrangian at a stationary state u (e.g. a relaxed
    one): > 0 a local minimum of F on the constraint; < 0 a saddle (which a relaxation from a symmetric start
    can reach when the unstable direction breaks the symmetry)."""
    try:
        A, F, gF, gA = model.all(u)
        sig = drift_tension(gamma, gF, gA)
        return reduced_min_eigenvalue(lagrangian_hessian(model, u, sig), gA, rotation_generator(model.modes, u))
    except ValueError:
        return math.nan


def constrained_minimum(model, u0, area0, gamma, max_dev=MAX_DEFORMATION):
    """Local minimum of F on A = A0 from u0: scipy trust-constr (BFGS Hessians, a small initial trust radius so
    that it stays local) in the scaled variables x = u l(l+1)/6 with the analytic gradients, then Newton on
    the KKT system (:func:`constrained_minimum_newton_only`).

    Returns (u, info) with info: status, sigma (drift formula), kkt residual, eig (the smallest eigenvalue of
    the reduced Hessian of the Lagrangian; > 0: a strict local minimum up to the in-plane rotation)."""
    from scipy.optimize import BFGS, NonlinearConstraint, minimize

    modes = np.asarray(model.modes)
    l = modes[:, 0].astype(float)
    D = l * (l + 1) / 6.0
    cache = {}

    def ev(x):
        k = x.tobytes()
        if k not in cache:
            cache.clear()
            try:
                val = model.all(x / D)
                if not (np.all(np.isfinite(x)) and math.isfinite(val[1]) and np.max(np.abs(x / D)) < 10.0):
                    raise ValueError("runaway")
                cache[k] = val
            except ValueError:        # not a radial graph, or a runaway: a wall for the trust region
                cache[k] = (1e6, 1e6, np.zeros(x.size), np.zeros(x.size))
        return cache[k]

    con = NonlinearConstraint(lambda x: ev(x)[0], area0, area0, jac=lambda x: (ev(x)[3] / D)[None, :], hess=BFGS())
    import warnings

    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(lambda x: ev(x)[1], u0 * D, jac=lambda x: ev(x)[2] / D, hess=BFGS(), method="trust-constr",
                           constraints=[con], options=dict(initial_tr_radius=0.05, xtol=1e-13, gtol=1e-11,
                                                           maxiter=5000))
    except (ValueError, np.linalg.LinAlgError) as exc:    # e.g. the quasi-Newton update broke down in a runaway
        return u0, dict(status=f"minimiser_error({exc})"[:80], kkt=math.nan, eig=math.nan, sigma=math.nan)
    u = res.x / D
    info = dict(status=f"trust_constr_status_{res.status}", kkt=math.nan, eig=math.nan, sigma=math.nan)
    try:
        A, F, gF, gA = model.all(u)
    except ValueError:
        info["status"] = "not_radial"
        return u, info
    info["sigma"] = drift_tension(gamma, gF, gA)
    if not np.all(np.isfinite(u)) or max_deviation(modes, u) > max_dev:
        info["status"] = "left_small_deformation"
        return u, info
    un, inf2 = constrained_minimum_newton_only(model, u, area0, gamma)
    if inf2["status"] == "newton_diverged" or max_deviation(modes, un) > max_dev:
        info["status"] = inf2["status"] if inf2["status"] == "newton_diverged" else "left_small_deformation"
        return u, info
    return un, inf2


# ------------------------------------------------------------------ time integration
def relax(problem, u0, energy, *, t_first=1.0, t_max=RELAX_T_MAX, tol=RELAX_TOL, method=None):
    """Zero-flow relaxation over doubling times until sigma and F change by < tol over a doubling.

    Returns (u, sigma, F, t, status)."""
    method = method or choose_stepper(False, int(problem.modes[:, 0].max()))
    flow = FlowProtocol.constant(0.0, 0.0)
    u, t, T, prev = np.array(u0, dtype=np.float64), 0.0, t_first, None
    sig = F = math.nan
    while T <= t_max:
        res = integrate_deterministic(problem, u, np.array([T]), flow=flow, method=method, t0=t,
                                      rtol=1e-10, atol=1e-13, max_deformation=MAX_DEFORMATION)
        if int(res.status[0][0]) != 0:
            return u, sig, F, t, "failed: " + (res.messages[0] if res.messages else str(res.status[0]))
        u, sig = res.u[0][-1].copy(), float(res.sigma[0][-1])
        F = energy(u)
        if prev is not None and abs(sig - prev[0]) < tol and abs(F - prev[1]) < tol:
            return u, sig, F, T, "converged"
        prev, t, T = (sig, F), T, 2 * T
    return u, sig, F, t, "not_converged"


def shear_steady(problem, u0, *, s=SHEAR, t_first=TT_T_FIRST, t_max=TT_T_MAX, tol=TT_TOL, method=None):
    """Simple shear (s = omega) from u0 over doubling segments; steady TT when the inclination and the tension
    change by < tol over a doubling and within the last segment.

    Returns dict(regime, observed_regime, t, theta, theta_l2, sigma, u, status)."""
    modes = problem.modes
    method = method or choose_stepper(False, int(modes[:, 0].max()))
    flow = FlowProtocol.constant(s, s)
    u, t, T = np.array(u0, dtype=np.float64), 0.0, t_first
    prev, moving = None, 0
    out = dict(regime="not_converged", observed_regime="", t=math.nan, theta=math.nan, theta_l2=math.nan,
               sigma=math.nan, u=u, status="", theta_span=math.nan, sigma_mean=math.nan)
    while T <= t_max:
        t_out = np.linspace(t, T, TT_RECORDS + 1)[1:]
        res = integrate_deterministic(problem, u, t_out, flow=flow, method=method, t0=t, rtol=1e-10, atol=1e-13,
                                     max_deformation=MAX_DEFORMATION)
        if int(res.status[0][0]) != 0:
            out.update(regime="failed", status=res.messages[0] if res.messages else str(res.status[0]), t=t)
            return out
        U, S = res.u[0], res.sigma[0]
        th = inclination(modes, U)
        u, sig, theta = U[-1].copy(), float(S[-1]), float(th[-1])
        span = float(np.ptp(th))
        obs = regime_from_inclination(th)
        out.update(t=T, theta=theta, theta_l2=l2_angle(modes, u), sigma=sig, u=u, theta_span=span,
                   sigma_mean=float(np.mean(S)),
                   observed_regime={0: "TT", 1: "TR", 2: "TU"}.get(int(obs), "undetermined"))
        if (prev is not None and abs(theta - prev[0]) < tol and abs(sig - prev[1]) < tol
                and span < tol and float(np.ptp(S)) < tol):
            out.update(regime="TT", status="converged")
            return out
        # not TT: over two successive late segments the inclination moves by more than 0.01 rad, not shrinking
        # by half per doubling, and the observed rule says TR or TU
        moving = moving + 1 if (T >= 16.0 and span > 0.01 and (prev is None or span > 0.5 * prev[2])
                                and int(obs) in (1, 2)) else 0
        if moving >= 2:
            out.update(regime="not TT", status=f"moving (theta span {span:.3g} rad over [{t:g}, {T:g}])")
            return out
        prev, t, T = (theta, sig, span), T, 2 * T
    out.update(status=f"not converged by t = {t:g}")
    return out


# ------------------------------------------------------------------ one case
def empty_row(kind, energy, delta, q_max):
    row = {f: "" for f in FIELDS}
    row.update(kind=kind, energy=energy, delta=delta, q_max=q_max)
    return row


def ground_expanded(order: int, delta: float, q_max: int, states: dict):
    row = empty_row("ground", str(order), delta, q_max)
    p = expanded_problem(q_max, order, delta)
    model = ExpandedModel(p)
    modes = p.modes
    row["n_modes"] = len(modes)
    row["method"] = choose_stepper(False, q_max)
    u0 = sphere_state(p)
    t0 = time.perf_counter()
    try:
        ur, sr, Fr, tr, st = relax(p, u0, model.energy)
    except Exception as exc:          # noqa: BLE001 (recorded)
        ur, sr, Fr, tr, st = u0, math.nan, math.nan, math.nan, f"error: {exc!r}"
    row["relax_seconds"] = time.perf_counter() - t0
    row.update(relax_status=st, relax_t=tr)
    if st == "converged":
        Fe, dA = exact_of_shape(modes, ur, p.area0)
        eig = stationary_point_eigenvalue(model, ur, p.gamma)
        row.update(relax_F=Fr, relax_sigma=sr, relax_a4=degree_amplitude(modes, ur, 4), relax_F_exact=Fe,
                   relax_area_error=dA, relax_hess_eig=eig, relax_is_local_min=bool(eig > -1e-6))
        states[key_str("ground", str(order), delta, q_max)] = ur
    t0 = time.perf_counter()
    um, info = constrained_minimum(model, u0, p.area0, p.gamma)
    row["min_seconds"] = time.perf_counter() - t0
    row.update(min_status=info["status"], min_kkt_residual=info["kkt"], min_hess_eig=info["eig"])
    if info["status"] in ("ok", "newton_maxiter"):
        Fe, dA = exact_of_shape(modes, um, p.area0)
        row.update(min_F=model.energy(um), min_sigma=info["sigma"], min_a4=degree_amplitude(modes, um, 4),
                   min_is_local_min=bool(info["eig"] > -1e-6), min_F_exact=Fe, min_area_error=dA)
    if st == "converged":
        row.update(status="ok", F=Fr, sigma=sr, a2=degree_amplitude(modes, ur, 2), a4=row["relax_a4"],
                   max_dev=max_deviation(modes, ur), F_exact_of_shape=row["relax_F_exact"],
                   area_error=row["relax_area_error"])
    else:
        row.update(status="relaxation " + st)
    if st == "converged" and row["min_F"] != "":
        row["relax_min_agree"] = bool(abs(Fr - row["min_F"]) < AGREE_F * (1 + abs(Fr))
                                      and abs(sr - row["min_sigma"]) < AGREE_SIGMA * (1 + abs(sr)))
    else:
        row["relax_min_agree"] = False
    return row


def ground_exact(delta: float, q_max: int, states: dict, second_way: bool = True):
    row = empty_row("ground", "exact", delta, q_max)
    p = expanded_problem(q_max, 3, delta)          # modes, mobilities, the start state
    modes = p.modes
    row["n_modes"] = len(modes)
    row["method"] = "minimisation"
    area0 = p.area0
    # start: the prolate l = 2 state scaled radially onto the exact area
    g = geometry(modes)
    u0 = sphere_state(p)
    for _ in range(60):
        a = g.values(u0)[0] - p.area_constant
        if abs(a - (area0 - p.area_constant)) < 1e-14 * area0:
            break
        u0 = u0 * math.sqrt((area0 - p.area_constant) / a)
    t0 = time.perf_counter()
    um, info = constrained_minimum(ExactModel(g), u0, area0, p.gamma, max_dev=math.inf)
    # grid convergence at the result; refine and polish until converged
    for _ in range(5):
        gc, (cv, cg) = converged_geometry(modes, um, (g.n_theta, g.n_phi))
        if gc is g:
            break
        g = gc
        um, info = constrained_minimum_newton_only(ExactModel(g), um, area0, p.gamma)
    cv, cg = g.convergence(um)
    row["min_seconds"] = time.perf_counter() - t0
    F = ExactModel(g).energy(um)
    row.update(min_status=info["status"], min_F=F, min_sigma=info.get("sigma", math.nan),
               min_a4=degree_amplitude(modes, um, 4), min_hess_eig=info["eig"],
               min_is_local_min=bool(info["eig"] > -1e-6), min_kkt_residual=info["kkt"], min_F_exact=F,
               min_area_error=g.values(um)[0] - area0, n_theta=g.n_theta, n_phi=g.n_phi, grid_conv_values=cv,
               grid_conv_grads=cg)
    ok = info["status"] in ("ok", "newton_maxiter")
    row.update(status="ok" if ok else "minimisation " + info["status"], F=F if ok else "",
               sigma=info.get("sigma", "") if ok else "", a2=degree_amplitude(modes, um, 2),
               a4=degree_amplitude(modes, um, 4), max_dev=max_deviation(modes, um), F_exact_of_shape=F,
               area_error=row["min_area_error"])
    states[key_str("ground", "exact", delta, q_max)] = um
    # second way: relaxation with the exact energy in the integrator
    row["second_way"] = "unavailable"
    if second_way:
        pe = exact_problem(q_max, delta, (g.n_theta, g.n_phi))
        if pe is not None:
            t0 = time.perf_counter()
            try:
                ur, sr, Fr, tr, st = relax(pe, sphere_state(pe), ExactModel(g).energy)
            except Exception as exc:  # noqa: BLE001
                ur, sr, Fr, tr, st = None, math.nan, math.nan, math.nan, f"error: {exc!r}"
            row["relax_seconds"] = time.perf_counter() - t0
            row.update(relax_status=st, relax_t=tr, second_way="exact integrator")
            if st == "converged":
                eig = stationary_point_eigenvalue(ExactModel(g), ur, p.gamma)
                row.update(relax_F=Fr, relax_sigma=sr, relax_a4=degree_amplitude(modes, ur, 4), relax_F_exact=Fr,
                           relax_area_error=g.values(ur)[0] - area0, relax_hess_eig=eig,
                           relax_is_local_min=bool(eig > -1e-6))
                row["relax_min_agree"] = bool(abs(Fr - F) < AGREE_F * (1 + abs(F))
                                              and abs(sr - row["min_sigma"]) < AGREE_SIGMA * (1 + abs(sr)))
            else:
                row["relax_min_agree"] = False
    return row


def constrained_minimum_newton_only(model, u, area0, gamma, newton_tol=1e-10, max_newton=25):
    """Newton on the KKT system grad F + sigma grad A = 0, A = A0 from a nearby point (finite-difference Hessian
    of the analytic gradients; least squares for the rotational zero mode)."""
    modes = np.asarray(model.modes)
    A, F, gF, gA = model.all(u)
    sigma = drift_tension(gamma, gF, gA)
    status = "newton_maxiter"
    for _ in range(max_newton):
        A, F, gF, gA = model.all(u)
        r = gF + sigma * gA
        c = A - area0
        if max(float(np.max(np.abs(r))) / max(1.0, float(np.max(np.abs(gF)))), abs(c) / area0) < newton_tol:
            status = "ok"
            break
        H = lagrangian_hessian(model, u, sigma)
        n = u.size
        K = np.zeros((n + 1, n + 1))
        K[:n, :n], K[:n, n], K[n, :n] = H, gA, gA
        step = np.linalg.lstsq(K, -np.concatenate([r, [c]]), rcond=1e-12)[0]
        if not np.all(np.isfinite(step)) or np.max(np.abs(step[:n])) > 0.2:
            status = "newton_diverged"
            break
        u, sigma = u + step[:n], sigma + step[n]
    A, F, gF, gA = model.all(u)
    kkt = max(float(np.max(np.abs(gF + sigma * gA))) / max(1.0, float(np.max(np.abs(gF)))), abs(A - area0) / area0)
    sig = drift_tension(gamma, gF, gA)
    eig = reduced_min_eigenvalue(lagrangian_hessian(model, u, sig), gA, rotation_generator(modes, u))
    return u, dict(status=status, kkt=kkt, sigma=sig, eig=eig)


def tt_case(energy: str, delta: float, q_max: int, states: dict, grid=None):
    row = empty_row("tt", energy, delta, q_max)
    if energy == "exact":
        p = exact_problem(q_max, delta, grid)
        if p is None:
            row.update(status="no exact integrator", second_way="unavailable", regime="")
            return row
        row["second_way"] = "exact integrator"
        gmodel = ExactModel(geometry(kernel(q_max, 3).modes, grid))
        energy_fn = gmodel.energy
    else:
        p = expanded_problem(q_max, int(energy), delta)
        energy_fn = ExpandedModel(p).energy
    modes = p.modes
    row["n_modes"] = len(modes)
    row["method"] = choose_stepper(False, q_max)
    u0 = states.get(key_str("ground", energy, delta, q_max))
    row["tt_start"] = "ground state" if u0 is not None else "prolate l = 2 (no ground state)"
    if u0 is None:
        u0 = sphere_state(p)
    try:
        r = shear_steady(p, u0)
    except Exception as exc:  # noqa: BLE001
        row.update(status=f"error: {exc!r}", regime="failed")
        return row
    row.update(regime=r["regime"], observed_regime=r["observed_regime"], tt_t=r["t"], status=r["status"],
               tt_theta_span=r["theta_span"], tt_sigma_mean=r["sigma_mean"])
    if r["regime"] == "TT":
        u = r["u"]
        row.update(theta=r["theta"], theta_l2=r["theta_l2"], tt_sigma=r["sigma"], sigma=r["sigma"],
                   a2=degree_amplitude(modes, u, 2), a4=degree_amplitude(modes, u, 4), tt_a4=degree_amplitude(modes, u, 4),
                   max_dev=max_deviation(modes, u))
        try:
            row["tt_F"] = energy_fn(u)
        except ValueError:
            row["tt_F"] = math.nan
        Fe, dA = exact_of_shape(modes, u, p.area0)
        row.update(F_exact_of_shape=Fe, area_error=dA)
        states[key_str("tt", energy, delta, q_max)] = u
    return row


# ------------------------------------------------------------------ table, marks
def key_str(kind, energy, delta, q_max) -> str:
    return f"{kind}|{energy}|{float(delta):g}|{inum(q_max)}"


def row_key(row) -> str:
    return key_str(row["kind"], row["energy"], row["delta"], row["q_max"])


def num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def inum(x) -> int:
    """An integer field as read back from the CSV ("31" or "31.0")."""
    return int(round(float(x)))


def add_marks(rows: list[dict]) -> None:
    """Agreement of every expanded row with the exact row of the same kind, Delta and q_max."""
    ref = {(r["kind"], num(r["delta"]), inum(r["q_max"])): r for r in rows if r["energy"] == "exact"}
    for r in rows:
        for f in ("ref_F", "ref_sigma", "ref_theta", "ref_regime", "dF", "dsigma", "dtheta", "agree_F",
                  "agree_sigma", "agree_theta", "agree"):
            r[f] = ""
        if r["energy"] == "exact":
            continue
        e = ref.get((r["kind"], num(r["delta"]), inum(r["q_max"])))
        if e is None:
            continue
        if r["kind"] == "ground":
            Fe, se = num(e["F"]), num(e["sigma"])
            if not (math.isfinite(Fe) and math.isfinite(se)):
                continue
            F, s = num(r["F"]), num(r["sigma"])
            r.update(ref_F=Fe, ref_sigma=se, dF=F - Fe, dsigma=s - se)
            aF = bool(abs(F - Fe) < F_TOL)                # NaN (relaxation failed) compares False
            aS = bool(abs(s - se) < SIGMA_REL * abs(se) + SIGMA_ABS)
            r.update(agree_F=aF, agree_sigma=aS, agree=aF and aS)
        else:
            if e["regime"] in ("", "failed") or e["regime"] == "not_converged":
                continue
            r["ref_regime"] = e["regime"]
            same = r["regime"] == e["regime"]
            if e["regime"] == "TT":
                te, se = num(e["theta"]), num(e["tt_sigma"])
                t, s = num(r["theta"]), num(r["tt_sigma"])
                r.update(ref_theta=te, ref_sigma=se, dtheta=t - te, dsigma=s - se)
                aT = bool(same and abs(t - te) < THETA_TOL)
                aS = bool(same and abs(s - se) < SIGMA_REL * abs(se) + SIGMA_ABS)
                r.update(agree_theta=aT, agree_sigma=aS, agree=aT and aS)
            else:
                r["agree"] = bool(same)


def fmt(x) -> str:
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, (float, np.floating)):
        return "" if math.isnan(x) else repr(float(x))
    if isinstance(x, (np.integer,)):
        return str(int(x))
    return str(x)


def read_csv(path) -> list[dict]:
    if not os.path.exists(path):
        return []
    with open(path, newline="") as fh:
        return [dict(r) for r in csv.DictReader(fh)]


def write_csv(path, rows) -> None:
    rows = sorted(rows, key=lambda r: (r["kind"] != "ground", ENERGIES.index(r["energy"]) if r["energy"] in ENERGIES
                                       else 9, num(r["delta"]), inum(r["q_max"])))
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({f: fmt(r.get(f, "")) for f in FIELDS})
    os.replace(tmp, path)


def load_states(path) -> dict:
    if not os.path.exists(path):
        return {}
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def save_states(path, states) -> None:
    tmp = path + ".tmp.npz"
    np.savez(tmp, **states)
    os.replace(tmp, path)


# ------------------------------------------------------------------ report
def truthy(x) -> bool:
    return str(x) == "True"


def trust_summary(rows, deltas, qmax):
    """Per (order, criterion): the largest Delta up to which (from the smallest) every q_max agrees."""
    out = {}
    for order in ("3", "4"):
        for kind in ("ground", "tt"):
            sel = {(num(r["delta"]), inum(r["q_max"])): r for r in rows if r["kind"] == kind and r["energy"] == order}
            best, first_fail, qs_used = None, None, set()
            for d in deltas:
                cells = [sel.get((d, q)) for q in qmax]
                cells = [c for c in cells if c is not None and c["agree"] != ""]   # compared cells only
                if not cells:
                    first_fail = first_fail or (d, "no reference")
                    break
                qs_used.update(inum(c["q_max"]) for c in cells)
                bad = [inum(c["q_max"]) for c in cells if not truthy(c["agree"])]
                if bad:
                    first_fail = (d, "fails at q_max " + ", ".join(map(str, bad)))
                    break
                best = d
            out[(order, kind)] = (best, first_fail, sorted(qs_used))
    return out


def write_report(out_dir, rows, deltas, qmax, runtime_note=""):
    add_marks(rows)
    path = os.path.join(out_dir, "validity_map.md")
    G = {(r["kind"], r["energy"], num(r["delta"]), inum(r["q_max"])): r for r in rows}
    qs = [q for q in qmax if any(inum(r["q_max"]) == q for r in rows)]
    ds = [d for d in deltas if any(num(r["delta"]) == d for r in rows)]
    L = ["# Validity map of the energy expansions", "",
         "Generated by `studies/validity_map.py` (see its docstring for the method). lambda = 1, no noise; "
         "truncation: even degrees, modes symmetric under z -> -z, q_max as given (the same mode space for "
         "every energy model). Energies in kappa, tensions sigma in kappa/r0^2, time in t_kappa; shear "
         "s = omega = 1/t_kappa (chi = 2).", "",
         f"Tolerances: ground state |F - F_exact| < {F_TOL} kappa (2.5 kT at kappa = 25 kT) and "
         f"|sigma - sigma_exact| < {SIGMA_REL} |sigma_exact| + {SIGMA_ABS}; TT: the same regime, "
         f"|theta - theta_exact| < {THETA_TOL} rad and the tension as above. Expanded values are the relaxed "
         "states; a mark `x` is a disagreement, `s` a relaxed state that is a saddle of F on the constraint (reduced "
         "Hessian not positive: stable only under the symmetry of the start), `-` no result/reference.", ""]
    if runtime_note:
        L += [runtime_note, ""]

    def cell(r, fields, fmts):
        if r is None:
            return "-"
        vals = [num(r.get(f, "")) for f in fields]
        if any(not math.isfinite(v) for v in vals):
            return (r.get("status") or r.get("regime") or "-")[:28]
        s = " / ".join(fm.format(v) for fm, v in zip(fmts, vals))
        if r.get("kind") == "ground" and str(r.get("relax_is_local_min", "")) == "False":
            s += " s"
        if r.get("agree", "") != "":
            s += "" if truthy(r["agree"]) else " x"
        return s

    def table(title, kind, energy, fields, fmts):
        L.append(f"### {title}")
        L.append("")
        L.append("| Delta | " + " | ".join(f"q_max {q}" for q in qs) + " |")
        L.append("|---|" + "---|" * len(qs))
        for d in ds:
            L.append(f"| {d:g} | " + " | ".join(cell(G.get((kind, energy, d, q)), fields, fmts) for q in qs) + " |")
        L.append("")

    # trust summary first
    ts = trust_summary(rows, ds, qs)
    L += ["## Trust summary", "",
          "Largest excess area Delta* such that the expansion agrees with the exact geometry at every q_max "
          "compared (those with an exact reference, listed), at Delta* and at every smaller Delta of the map "
          "(`-`: not even at the smallest).", "",
          "| energy order | ground state (F, sigma) | TT in shear (regime, theta, sigma) | first failure (ground) "
          "| first failure (TT) | q_max compared (ground; TT) |", "|---|---|---|---|---|---|"]
    for order in ("3", "4"):
        g, t = ts[(order, "ground")], ts[(order, "tt")]
        L.append(f"| {order} | {g[0] if g[0] is not None else '-'} | {t[0] if t[0] is not None else '-'} | "
                 f"{'Delta %g: %s' % g[1] if g[1] else 'none'} | {'Delta %g: %s' % t[1] if t[1] else 'none'} | "
                 f"{', '.join(map(str, g[2]))}; {', '.join(map(str, t[2]))} |")
    L.append("")
    L += ["## Ground state (zero flow)", "", "Cells: F/kappa / sigma."]
    for energy, name in (("exact", "exact geometry (constrained minimisation)"), ("3", "cubic energy (order 3)"),
                         ("4", "quartic energy (order 4)")):
        table(f"{name}", "ground", energy, ("F", "sigma"), ("{:.3f}", "{:.3f}"))
    L += ["### l = 4 amplitude sqrt(sum_m u_4m^2) (exact / order 3 / order 4)", "",
          "| Delta | " + " | ".join(f"q_max {q}" for q in qs) + " |", "|---|" + "---|" * len(qs)]
    for d in ds:
        cells = []
        for q in qs:
            v = [num(G.get(("ground", e, d, q), {}).get("a4", "")) for e in ENERGIES]
            cells.append(" / ".join("-" if not math.isfinite(x) else f"{x:.4f}" for x in v))
        L.append(f"| {d:g} | " + " | ".join(cells) + " |")
    L.append("")
    L += ["### Exact energy and true area error of the expanded model's relaxed shape", "",
          "Cells: F_exact(u) - F_exact,min / (A_exact(u) - A0) for order 3 ; order 4.", "",
          "| Delta | " + " | ".join(f"q_max {q}" for q in qs) + " |", "|---|" + "---|" * len(qs)]
    for d in ds:
        cells = []
        for q in qs:
            ref = num(G.get(("ground", "exact", d, q), {}).get("F", ""))
            parts = []
            for e in ("3", "4"):
                r = G.get(("ground", e, d, q))
                fe, da = (num(r.get("F_exact_of_shape", "")), num(r.get("area_error", ""))) if r else (math.nan,) * 2
                parts.append("-" if not math.isfinite(fe) else f"{fe - ref:+.3f} / {da:+.3f}")
            cells.append(" ; ".join(parts))
        L.append(f"| {d:g} | " + " | ".join(cells) + " |")
    L.append("")
    L += ["### Relaxation vs direct minimisation (expanded); second way (exact)", "",
          "Cells per order 3 ; order 4 ; exact: `=` relaxed state and constrained minimum agree, `!=` they "
          "differ (min: F/sigma of the minimiser's result; `(saddle)`/`relaxed: saddle` where the reduced Hessian "
          "of the Lagrangian at that state is not positive), `-` missing.", "",
          "| Delta | " + " | ".join(f"q_max {q}" for q in qs) + " |", "|---|" + "---|" * len(qs)]
    for d in ds:
        cells = []
        for q in qs:
            parts = []
            for e in ENERGIES:
                r = G.get(("ground", e, d, q))
                if r is None or (e == "exact" and r.get("second_way") != "exact integrator"):
                    parts.append("-")
                elif truthy(r.get("relax_min_agree")):
                    parts.append("=" + (" (saddle)" if str(r.get("relax_is_local_min", "")) == "False" else ""))
                else:
                    mf, ms = num(r.get("min_F", "")), num(r.get("min_sigma", ""))
                    sad = "" if truthy(r.get("min_is_local_min")) else " (saddle)"
                    rs = " relaxed: saddle," if str(r.get("relax_is_local_min", "")) == "False" else ""
                    parts.append(f"!={rs} min {mf:.2f}/{ms:.2f}{sad}" if math.isfinite(mf) else
                                 f"!={rs} min {r.get('min_status', '')}")
            cells.append(" ; ".join(parts))
        L.append(f"| {d:g} | " + " | ".join(cells) + " |")
    L.append("")
    L += ["## Tank treading in simple shear (s = omega = 1/t_kappa)", "",
          "Cells: theta (rad) / sigma in steady TT, else the regime."]
    for energy, name in (("exact", "exact geometry (exact integrator)"), ("3", "order 3"), ("4", "order 4")):
        table(name, "tt", energy, ("theta", "tt_sigma"), ("{:.4f}", "{:.3f}"))
    # exact convergence in q_max
    L += ["## Convergence of the exact reference in q_max", "",
          "Exact ground state: F(q_max) - F(largest q_max) / sigma(q_max) - sigma(largest q_max); grid used "
          "(n_theta x n_phi) and its convergence at the largest q_max.", "",
          "| Delta | " + " | ".join(f"q_max {q}" for q in qs) + " | grid (largest q) |", "|---|" + "---|" * (len(qs) + 1)]
    for d in ds:
        last = None
        for q in reversed(qs):
            r = G.get(("ground", "exact", d, q))
            if r and math.isfinite(num(r["F"])):
                last = r
                break
        cells = []
        for q in qs:
            r = G.get(("ground", "exact", d, q))
            if r is None or last is None or not math.isfinite(num(r["F"])):
                cells.append("-")
            else:
                cells.append(f"{num(r['F']) - num(last['F']):+.2e} / {num(r['sigma']) - num(last['sigma']):+.2e}")
        gcell = (f"{last['n_theta']}x{last['n_phi']} ({num(last['grid_conv_values']):.0e}, "
                 f"{num(last['grid_conv_grads']):.0e})") if last else "-"
        L.append(f"| {d:g} | " + " | ".join(cells) + f" | {gcell} |")
    L.append("")
    # timings
    tot = sum(num(r["seconds"]) for r in rows if math.isfinite(num(r["seconds"])))
    L += ["## Cost", "", f"Total row time {tot / 60:.1f} min (2 shared cores). Slowest rows:", ""]
    for r in sorted(rows, key=lambda r: -num(r["seconds"]) if math.isfinite(num(r["seconds"])) else 0)[:8]:
        L.append(f"* {r['kind']} energy {r['energy']} Delta {r['delta']} q_max {r['q_max']}: {num(r['seconds']):.0f} s")
    L.append("")
    missing = [r for r in rows if r["energy"] == "exact" and r.get("second_way") != "exact integrator"]
    L += ["Exact rows without the exact-integrator second way: "
          + (", ".join(f"{r['kind']} Delta {r['delta']} q {r['q_max']}" for r in missing) if missing else "none"), ""]
    with open(path, "w") as fh:
        fh.write("\n".join(L))
    return path


def plot(out_dir, rows, deltas, qmax):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    add_marks(rows)
    G = {(r["kind"], r["energy"], num(r["delta"]), inum(r["q_max"])): r for r in rows}
    qs = [q for q in qmax if any(inum(r["q_max"]) == q for r in rows)]
    cmap = plt.get_cmap("viridis")
    colors = {q: cmap(i / max(1, len(qs) - 1)) for i, q in enumerate(qs)}
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))

    def series(kind, energy, q, field, ref_field=None, mark="agree"):
        xs, ys, ok = [], [], []
        for d in deltas:
            r = G.get((kind, energy, d, q))
            if r is None:
                continue
            y = num(r.get(field, ""))
            if ref_field:
                y = y - num(r.get(ref_field, ""))
            if math.isfinite(y):
                xs.append(d)
                ys.append(y)
                ok.append(truthy(r.get(mark, "")) if r.get(mark, "") != "" else None)
        return xs, ys, ok

    def draw(ax, kind, energy, field, ref_field, title, ylabel, tol=None, mark="agree"):
        for q in qs:
            xs, ys, ok = series(kind, energy, q, field, ref_field, mark)
            if not xs:
                continue
            ys = [max(abs(y), 1e-6) for y in ys]
            ax.plot(xs, ys, "-", color=colors[q], lw=1, label=f"q_max {q}")
            for x, y, a in zip(xs, ys, ok):
                ax.plot(x, y, "o" if a in (True, None) else "x", color=colors[q], ms=5,
                        mfc=colors[q] if a is True else "none")
        if tol is not None:
            ax.axhline(tol, color="0.5", ls="--", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("Delta")
        ax.set_ylabel(ylabel)

    draw(axes[0, 0], "ground", "3", "F", "ref_F", "order 3: |F - F_exact|, ground state", "kappa", F_TOL, "agree_F")
    draw(axes[0, 1], "ground", "4", "F", "ref_F", "order 4: |F - F_exact|, ground state", "kappa", F_TOL, "agree_F")
    for energy, ls in (("exact", "-"), ("3", "--"), ("4", ":")):
        for q in qs:
            xs, ys, ok = series("ground", energy, q, "sigma")
            if xs:
                axes[0, 2].plot(xs, ys, ls, color=colors[q], lw=1.2 if energy == "exact" else 1,
                                label=f"{energy}, q {q}" if q in (qs[0], qs[-1]) else None)
    axes[0, 2].set_xscale("log")
    axes[0, 2].set_yscale("symlog", linthresh=1)
    axes[0, 2].set_title("ground-state sigma (solid exact, -- order 3, : order 4)", fontsize=10)
    axes[0, 2].set_xlabel("Delta")
    axes[0, 2].set_ylabel("kappa / r0^2")
    axes[0, 2].legend(fontsize=7)
    draw(axes[1, 0], "ground", "3", "sigma", "ref_sigma", "order 3: |sigma - sigma_exact|, ground state", "kappa/r0^2",
         SIGMA_ABS, "agree_sigma")
    draw(axes[1, 1], "ground", "4", "sigma", "ref_sigma", "order 4: |sigma - sigma_exact|, ground state", "kappa/r0^2",
         SIGMA_ABS, "agree_sigma")
    for energy, ls in (("exact", "-"), ("3", "--"), ("4", ":")):
        for q in qs:
            xs, ys, ok = series("tt", energy, q, "theta")
            if xs:
                axes[1, 2].plot(xs, ys, ls, color=colors[q], marker="o" if energy == "exact" else ".", ms=3, lw=1)
    axes[1, 2].set_xscale("log")
    axes[1, 2].set_title("TT inclination, shear s t_kappa = 1 (o exact, -- order 3, : order 4)", fontsize=10)
    axes[1, 2].set_xlabel("Delta")
    axes[1, 2].set_ylabel("rad")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Validity map (filled: agrees with exact (F and sigma), x: disagrees, open: no reference; dashed: "
                 "F tolerance / sigma tolerance at sigma_exact = 0)", fontsize=11)
    fig.tight_layout()
    path = os.path.join(out_dir, "validity_map.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ driver
def cases(deltas, qmax, energies, max_order4_q):
    """Ground states first (all), then TT expanded, then TT exact, each in ascending q_max."""
    out = []
    for kind in ("ground", "tt_expanded", "tt_exact"):
        for q in qmax:
            for d in deltas:
                for e in energies:
                    if e == "4" and q > max_order4_q:
                        continue
                    if kind == "ground":
                        out.append(("ground", e, d, q))
                    elif kind == "tt_expanded" and e != "exact":
                        out.append(("tt", e, d, q))
                    elif kind == "tt_exact" and e == "exact":
                        out.append(("tt", e, d, q))
    return out


def run_case(kind, energy, delta, q_max, states, rows_by_key, second_way=True):
    t0 = time.perf_counter()
    if kind == "ground":
        row = ground_expanded(int(energy), delta, q_max, states) if energy != "exact" else \
            ground_exact(delta, q_max, states, second_way)
    else:
        grid = None
        if energy == "exact":
            g = rows_by_key.get(key_str("ground", "exact", delta, q_max))
            if g is not None and g.get("n_theta", "") != "":
                grid = (inum(g["n_theta"]), inum(g["n_phi"]))
            else:
                grid = default_grid(q_max)
        row = tt_case(energy, delta, q_max, states, grid)
    row["seconds"] = time.perf_counter() - t0
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tiny subset (smoke test)")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "validity_map"))
    ap.add_argument("--deltas", type=float, nargs="+", default=None)
    ap.add_argument("--qmax", type=int, nargs="+", default=None)
    ap.add_argument("--energies", nargs="+", default=list(ENERGIES), choices=ENERGIES)
    ap.add_argument("--order4-qmax", type=int, default=12, help="largest q_max of the order-4 kernels")
    ap.add_argument("--kinds", nargs="+", default=["ground", "tt"], choices=["ground", "tt"])
    ap.add_argument("--redo", action="store_true", help="recompute rows already in the CSV")
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args(argv)
    deltas = tuple(a.deltas) if a.deltas else (QUICK["deltas"] if a.quick else DELTAS)
    qmax = tuple(a.qmax) if a.qmax else (QUICK["qmax"] if a.quick else QMAX)
    os.makedirs(a.out, exist_ok=True)
    csv_path = os.path.join(a.out, "validity_map.csv")
    st_path = os.path.join(a.out, "validity_map_states.npz")
    rows = read_csv(csv_path)
    by_key = {row_key(r): r for r in rows}
    states = load_states(st_path)
    have_exact = exact_path_available()
    print(f"exact integrator path (problem_from_kernel(..., energy='exact')): "
          f"{'available' if have_exact else 'not available'}", flush=True)
    if not a.report_only:
        todo = [c for c in cases(deltas, qmax, a.energies, a.order4_qmax) if c[0] in a.kinds]
        t_all = time.perf_counter()
        for kind, energy, d, q in todo:
            k = key_str(kind, energy, d, q)
            old = by_key.get(k)
            stale = old is not None and energy == "exact" and have_exact and old.get("second_way") == "unavailable"
            failed = old is not None and str(old.get("status", "")).startswith("error")
            if old is not None and not a.redo and not stale and not failed:
                continue
            try:
                row = run_case(kind, energy, d, q, states, by_key)
            except Exception as exc:  # noqa: BLE001 (a failed case is a row, the map goes on)
                traceback.print_exc()
                row = empty_row(kind, energy, d, q)
                row.update(status=f"error: {exc!r}"[:200], seconds=math.nan)
            by_key[k] = row
            rows = list(by_key.values())
            add_marks(rows)
            write_csv(csv_path, rows)
            save_states(st_path, states)
            print(f"{kind:6s} e={energy:5s} Delta={d:<5g} q={q:<2d} {num(row['seconds']):7.1f}s  "
                  f"{row.get('status', '')[:50]:50s} F={fmt(row.get('F', ''))[:10]:10s} "
                  f"sigma={fmt(row.get('sigma', ''))[:10]:10s} regime={row.get('regime', '')} "
                  f"theta={fmt(row.get('theta', ''))[:8]}", flush=True)
        note = f"Last invocation computed {len(todo)} cases in {(time.perf_counter() - t_all) / 60:.1f} min."
    else:
        note = ""
    rows = list(by_key.values())
    add_marks(rows)
    write_csv(csv_path, rows)
    all_d = tuple(sorted({num(r["delta"]) for r in rows}))
    all_q = tuple(sorted({inum(r["q_max"]) for r in rows}))
    print(write_report(a.out, rows, all_d, all_q, note))
    print(plot(a.out, rows, all_d, all_q))
    return rows


if __name__ == "__main__":
    main()
