"""The preconditioner of the vesicle's step: the step's exact inverse on the sphere, block diagonal in the degree.

Oracles. (1) The unit sphere's single layer on the toroidal harmonics is 1/(2l+1) (derived in
test_stokes_quadrature's docstring) and its double layer on a rigid rotation is 1/2 (D[rigid] = rigid/2): the
measured blocks equal them to round-off. (2) The vector harmonics of a Cartesian field of degree <= p are of
degree <= p + 1, and the transforms on the grid of degree p + 2 are exact, so the round trip is the identity to
round-off. (3) On a sphere the step's operator is block diagonal in the vector harmonics, so the
preconditioner inverts it exactly for the unknowns of degree <= p - 2 (the top two degrees are mixed by the
grid's truncation of the Cartesian components: a Cartesian field of degree p carries vector harmonics of degree
p + 1, which the projected equations cut); measured 1.8e-13 (p = 6), 8.4e-13 (radius 1.3, lambda 5) and 1.8e-12
(p = 8, lambda 0.2) for unknowns of size one; the tolerance 1e-10 leaves the round-off of the O(p^6) sums
two decades. (4) Preconditioning from the right changes the iterations, not the equations: the step's velocity
equals the unpreconditioned one to the two solves' residual 1e-10 times the operator's condition (measured
8e-11 at p = 6; tolerance 1e-8). (5) At small deformation the uniform tension is the area's Lagrange multiplier
(its effect on the area O(eps^2)): at eps = 1e-3 unpreconditioned GMRES needs 201 iterations for the residual
1e-12, preconditioned 9 (bound 20).
"""

import numpy as np

from harmonicvesicle.stokes import SingularQuadrature, SphereGrid, Surface, vesicle_step
from harmonicvesicle.stokes.precondition import SpherePreconditioner, VectorHarmonics, sphere_blocks
from harmonicvesicle.stokes.vesicle import normal_bending_operator, surface_divergence

MODES = np.array([[2, 0], [4, 0], [3, 2], [5, 3]])
U0 = [0.1, 0.05, 0.03, 0.01]


def test_sphere_blocks_are_the_known_eigenvalues():
    """S on r_hat x grad Y_l0 is 1/(2l+1) for l = 1..7; D on the rigid rotation (l = 1, toroidal) is 1/2; S on
    the uniform normal is 0 (S[n] = 0), all to 1e-12."""
    b = sphere_blocks(6)
    l = np.arange(1, 8)
    assert np.max(np.abs(b["ST"][1:] * (2 * l + 1) - 1)) < 1e-12
    assert abs(b["DT"][1] - 0.5) < 1e-12
    assert np.max(np.abs(b["S"][0])) < 1e-12


def test_vector_harmonics_round_trip_is_exact():
    """Cartesian coefficients of degree <= 6 to (u_r, v, w) and back: the identity to 1e-12."""
    c = np.random.default_rng(3).standard_normal((49, 3))
    vh = VectorHarmonics(6)
    assert np.max(np.abs(vh.from_vsh(*vh.to_vsh(c)) - c)) < 1e-12


def _sphere_operator(radius, p, lam, dt=0.05, sigma=0.0):
    g = SphereGrid(p)
    s = Surface.ellipsoid(g, radius, radius, radius)
    Q = SingularQuadrature(s)
    nb, a, b = (p + 1) ** 2, 0.5 * (1 + lam), 1 - lam

    def apply(w):
        u = g.synthesis(w[:3 * nb].reshape(nb, 3))
        force = dt * normal_bending_operator(s, u, 1.0, sigma) + s.tension_force(g.synthesis(w[3 * nb:]))
        r = g.analysis(a * u - Q.single_layer(force) + b * Q.double_layer(u))
        return np.concatenate([r.ravel(), g.analysis(surface_divergence(s, u))])

    return s, apply


def test_preconditioner_inverts_the_step_on_a_sphere():
    """P(A x) = x to 1e-10 on spheres (radius 1 and 1.3; lambda 1, 5, 0.2; an implicit tension stiffness 0 or 20)
    for random unknowns of degree <= p - 2 without the mean tension (which moves nothing on a sphere)."""
    rng = np.random.default_rng(1)
    for p, radius, lam, sigma in ((6, 1.0, 1.0, 0.0), (6, 1.3, 5.0, 20.0), (8, 1.0, 0.2, 0.0)):
        s, apply = _sphere_operator(radius, p, lam, sigma=sigma)
        P = SpherePreconditioner(s, 0.05, 1.0, 1.0, lam, apply, sigma)
        nb = (p + 1) ** 2
        ls = np.concatenate([np.full(2 * l + 1, l) for l in range(p + 1)])
        x = rng.standard_normal(4 * nb) * np.concatenate([np.repeat(ls <= p - 2, 3), ls <= p - 2])
        x[3 * nb] = 0.0
        assert np.max(np.abs(P(apply(x)) - x)) < 1e-10


def test_preconditioned_step_is_the_same_step_in_fewer_iterations():
    """p = 6, dt = 0.05, the step test's shape: the velocities agree to 1e-8 and the preconditioned GMRES needs
    fewer than half the iterations (measured 19 against 64)."""
    s = Surface.from_modes(SphereGrid(6), MODES, U0, 0.0)
    plain, pre = {}, {}
    _, u0, _ = vesicle_step(s, 0.05, stats=plain, precondition=False)
    _, u1, _ = vesicle_step(s, 0.05, stats=pre)
    assert np.max(np.abs(u1 - u0)) < 1e-8
    assert pre["iterations"] < plain["iterations"] / 2


def test_uniform_tension_is_found_at_small_deformation():
    """r = 1 + 1e-3 Y_20 + 5e-4 Y_31: near the sphere, where the preconditioner is the exact inverse of the step
    up to O(1e-3), the preconditioned step reaches the residual 1e-12 in fewer than a fifth of the
    unpreconditioned iterations of the same GMRES (measured 19 against 201 with an earlier scipy, 23 against 234 with
    scipy 1.17: the absolute counts depend on the library's GMRES, their ratio on the preconditioner)."""
    s = Surface.from_modes(SphereGrid(6), np.array([[2, 0], [3, 1]]), [1e-3, 5e-4], 0.0)
    pre, plain = {}, {}
    vesicle_step(s, 0.05, stats=pre, tol=1e-12)
    vesicle_step(s, 0.05, stats=plain, tol=1e-12, precondition=False)
    assert pre["iterations"] < plain["iterations"] / 5
