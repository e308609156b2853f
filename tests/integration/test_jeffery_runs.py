"""Jeffery's orbits from noise-free runs of the second-order model at a large viscosity contrast.

At lambda -> infinity the vesicle is a rigid body and a near-spheroid turns by Jeffery's law (oracle,
derived in tests/unit/codegen/test_spin_jeffery.py): dp/dt = W p + B (E p - (p . E p) p) with B = d to first
order in the deformation d of r = 1 + (2d/3) P2(p . e_r). With the flow u = s (y, x, 0) + omega (y, -x, 0)
(the project's convention; simple shear has s = omega) and the projective coordinates (X, Y) = (p_x, p_y)/p_z
the law is linear, X' = (omega + B s) Y, Y' = (B s - omega) X, so

* in the plane: dpsi/dt = -omega + B s cos 2psi, the rate swinging between -omega(1 - B) and -omega(1 + B)
  in shear: max/min of |dpsi/dt| = (1 + B)/(1 - B);
* out of the plane: C = tan^2 theta [(omega - B s) cos^2 phi + (omega + B s) sin^2 phi] is constant (theta
  from the vorticity axis z, phi the azimuth of p), while tan theta itself swings by about B.

The q_max 2 model's l = 2 shape is always of the P2 form for an axisymmetric start, with d = sqrt(45/(16 pi)) |u|
(|u|^2 = (16 pi/45) d^2 for the coefficients (2d/3) sqrt(4 pi/5) of Y_20 along the axis).
"""

import math

import numpy as np

from codegen.basis import Mode, real_harmonic_numeric
from codegen.keys import TruncationKey
from harmonicvesicle.kernels.cache import kernel_for
from harmonicvesicle.model.spectral import EMPTY_HYDRO, onto_area, problem_from_kernel
from harmonicvesicle.solvers import FlowProtocol, integrate_deterministic

LAM, DELTA = 1e4, 0.1


def _setup():
    k = kernel_for(TruncationKey(2, hydrodynamics="second"))
    P = problem_from_kernel(k, viscosity_contrast=LAM, thermal=0.0, excess_area=DELTA)
    return P, [Mode(int(l), int(m)) for l, m in P.modes]


def _spheroid(modes, p, d):
    p = np.asarray(p, dtype=float) / np.linalg.norm(p)
    th, ph = math.acos(p[2]), math.atan2(p[1], p[0])
    return np.array([(2 * d / 3) * (4 * math.pi / 5) * real_harmonic_numeric(m, th, ph) for m in modes])


def _axes(modes, U):
    """The spheroid's axis per state: the top eigenvector of int f x x (8 x 16 quadrature, exact for l = 2)."""
    x, w = np.polynomial.legendre.leggauss(8)
    TH, PH = np.meshgrid(np.arccos(x), np.linspace(0, 2 * np.pi, 17)[:-1], indexing="ij")
    W = np.outer(w, np.full(16, 2 * np.pi / 16))
    er = np.stack([np.sin(TH) * np.cos(PH), np.sin(TH) * np.sin(PH), np.cos(TH)])
    Y = np.array([real_harmonic_numeric(m, TH, PH) for m in modes])
    Q = np.einsum("tij,aij,bij->tab", np.tensordot(U, Y, 1) * W, er, er)
    return np.linalg.eigh(Q)[1][:, :, -1]


def _run(P, modes, p0, t_end, hydro=None):
    u0 = onto_area(P, _spheroid(modes, p0, 0.2))
    if hydro is not None:
        from dataclasses import replace
        P = replace(P, hydro=hydro)
    t = np.linspace(0.0, t_end, int(100 * t_end) + 1)
    r = integrate_deterministic(P, u0, t, flow=FlowProtocol.constant(1.0, 1.0), rtol=1e-10, atol=1e-13)
    assert r.status[0][0] == 0
    p = _axes(modes, r.u[0])
    phi = np.unwrap(2 * np.arctan2(p[:, 1], p[:, 0])) / 2
    d = math.sqrt(45 / (16 * math.pi)) * np.linalg.norm(r.u[0], axis=1)
    return t, p, phi, d


def test_a_rigid_vesicle_in_shear_swings_its_rotation_rate_by_jefferys_factor():
    """lambda = 1e4, Delta = 0.1, s = omega = 1, noise free, one Jeffery period: max/min of the in-plane rate is
    (1 + B)/(1 - B) with B = d from the run's own shape (d = 0.213, so 1.541; measured 1.545). Exact Jeffery for
    an exact prolate spheroid of the same excess area (aspect ratio 1.240, B = 0.2119) gives 1.538. Without
    the spin tables the rate is uniform (max/min 1.00). Tolerance: the O(1/lambda) rates left at lambda = 1e4,
    about c(lambda) |e| / |d u/d psi| = 1.1e-3 in dpsi/dt, i.e. 2 x 1.1e-3 (1/0.79 + 1/1.21) x 1.54 = 7e-3 in
    the ratio (the derivative of psi by central differences at dt = 0.01 adds 1e-5)."""
    P, modes = _setup()
    t, p, phi, d = _run(P, modes, (1.0, 0.0, 0.0), 7.0)
    rate = np.gradient(phi, t)[5:-5]
    B = float(np.mean(d))
    assert np.ptp(d) < 1e-3 * B                      # the shape is rigid to O(1/lambda)
    assert abs(rate.min() / rate.max() - (1 + B) / (1 - B)) < 7e-3
    no_spin = tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
    t, p, phi, d = _run(P, modes, (1.0, 0.0, 0.0), 7.0, hydro=no_spin)
    rate = np.gradient(phi, t)[5:-5]
    assert rate.min() / rate.max() < 1.01


def test_an_axis_out_of_the_flow_plane_stays_on_its_jeffery_orbit():
    """The same vesicle started with its axis about 45 degrees out of the flow plane, two Jeffery periods (14 t_kappa):
    tan(theta) swings by 20 % (0.81 to 1.00), Jeffery's orbit constant C stays within 1 % of its mean (measured
    0.3 %): the axis neither drifts to the flow plane nor keeps a fixed theta (as it does without the spin,
    where tan theta stays fixed and C swings by about 2 B). Tolerance: the O(1/lambda) deformation, 2 c |e| / |u| = 4e-3 relative, and
    B = d to first order, times 2."""
    P, modes = _setup()
    p0 = (0.7 * math.cos(0.3), 0.7 * math.sin(0.3), 0.714)
    t, p, phi, d = _run(P, modes, p0, 14.0)
    B = float(np.mean(d))
    p = p * np.sign(p[:, 2:3])
    tan_th = np.hypot(p[:, 0], p[:, 1]) / p[:, 2]
    C = tan_th ** 2 * ((1 - B) * np.cos(phi) ** 2 + (1 + B) * np.sin(phi) ** 2)
    assert np.ptp(tan_th) > 0.15 * np.mean(tan_th)
    assert np.ptp(C) < 1e-2 * np.mean(C)
    half = t.size // 2
    assert abs(np.mean(C[:half]) - np.mean(C[half:])) < 2e-3 * np.mean(C)
    no_spin = tuple(P.hydro[:4]) + tuple(EMPTY_HYDRO[4:])
    t, p, phi, d = _run(P, modes, p0, 7.0, hydro=no_spin)
    p = p * np.sign(p[:, 2:3])
    tan_th = np.hypot(p[:, 0], p[:, 1]) / p[:, 2]
    assert np.ptp(tan_th) < 1e-2 * np.mean(tan_th)
