"""Compiled (numba) exact geometry: the quadrature of ``exact_geometry.ExactGeometry.evaluate``, callable from
the compiled time integrators.

``geometry_tables(modes, n_theta, n_phi)`` packs the tables of an ``ExactGeometry`` (its Legendre tables
``_P``, Fourier tables ``_T``, weights and trigonometric factors; nothing is rebuilt here) into a 4-tuple of
C-contiguous arrays; ``exact_evaluate(u, geo, want, ge, ga)`` returns the exact area and Helfrich energy at the
fixed volume 4 pi/3 and, with ``want`` 1 or 2, the fixed-volume gradients. The formulas, the jet and the
volume Newton are those of ``exact_geometry`` (see its docstring); only the evaluation order differs:

* synthesis: dense Legendre sums G_k[t, m] = sum_l d^k Pbar_l^|m|(theta_t) u_lm (k = 0, 1, 2); the phi
  derivatives from T_m' = -m T_-m and T_m'' = -m^2 T_m (G T1 = G' T0 with G'[., m] = m G[., -m]), so that
  every jet field is a coefficient block times T0. With even n_phi, T_m(phi + pi) =
  (-1)^m T_m(phi): the |m|-even and |m|-odd parts are synthesised on the first half-period only (two BLAS
  products with half the columns each, half the flops of the dense product) and combined to the two
  half-periods by a butterfly (E + O, E - O);
* the pointwise formulas of ``ExactGeometry._pointwise`` in one fused, vectorised loop over the nodes,
  writing the quadrature-weighted partial derivatives of the integrands in place of the jet (the energy's six)
  and in three more blocks (the area's);
* the fixed-volume projection d/du_i = partial_i - (partial_00 X / partial_00 V) partial_i V folded into the
  d/dR coefficient fields (minus that ratio times w R^2), so the volume gradient is never transformed;
* analysis: the transpose of the synthesis (butterfly, two BLAS products, the D and -m^2 factors in
  coefficient space, one dense Legendre sum for each of A and F).

Agreement with ``ExactGeometry.evaluate``: values to ~1e-15 relative, gradients to ~1e-15 of their size
(tests/unit/model/test_exact_compiled.py). Cost per call: benchmarks/results/exact_geometry_cost.md (the narrow BLAS
products and the memory traffic of the 15 node fields dominate).

``exact_evaluate(want=3)`` is the area alone (the jet's first derivatives, no analysis; about 0.55 of an
area-gradient evaluation). What a noisy step needs besides is in :mod:`harmonicvesicle.model.exact_step` (the
area-Hessian product in closed form, the gradients with it in one call, the projection onto the area from jets
synthesised once); their cost: benchmarks/results/exact_step_cost.md.

Grid. ``choose_grid`` picks the smallest rule default_grid(L, K, pad) whose values and gradients at a
representative state agree with those of the rule K + 4 to a tolerance. The quadrature error falls
geometrically in the exactness degree D = K L + pad at a rate set by the amplitude of the shape (not by L):
at a fixed excess area a small L needs a larger K (benchmarks/results/exact_geometry_cost.md). The run-time
grid (``spectral.exact_grid``) steps the degree D by 2 (``degree_step``) and uses tol 1e-10 without noise
and 1e-4 with noise (its docstring says why).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harmonicvesicle.model.exact_geometry import ExactGeometry, default_grid, grid_of_degree, u00_from_moments

_u00_from_moments = njit(cache=True)(u00_from_moments)

def single_thread_blas():
    """Context in which the BLAS libraries use one thread (the exact geometry's products are small: a
    threaded BLAS was measured 3 to 8 times slower on a busy machine; ensembles are parallel already)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


EMPTY_GEOMETRY = (np.zeros((3, 0, 1, 1)), np.zeros((3, 1, 0)), np.zeros((6, 0)), np.zeros((2, 0), dtype=np.int64))


def geometry_tables(modes, n_theta=None, n_phi=None) -> tuple:
    """(P, T, trig, idx): P float64 (3, n_theta, L+1, 2L+1) = d^k Pbar_l^|m|/dtheta^k on the nodes (Fourier
    column m+L), T float64 (3, 2L+1, n_phi) = the Fourier factors and their first/second phi derivatives,
    trig float64 (6, n_theta) = (quadrature weight of a node row incl. 2pi/n_phi, sin^2, sin^3, sin^4, cot, cos),
    idx int64 (2, n_modes) = (l, m+L) of each mode. All C-contiguous. Default grid: exact_geometry.default_grid(L)."""
    g = ExactGeometry(modes, n_theta, n_phi)
    P = np.ascontiguousarray(np.stack(g._P), dtype=np.float64)
    T = np.ascontiguousarray(np.stack(g._T), dtype=np.float64)
    trig = np.ascontiguousarray(np.stack([g.w_theta, g._s2[:, 0], g._s3[:, 0], g._s4[:, 0], g._cot[:, 0],
                                          g._cos[:, 0]]), dtype=np.float64)
    idx = np.ascontiguousarray(np.stack([g._row, g._col]), dtype=np.int64).reshape(2, -1)
    return P, T, trig, idx


@njit(cache=True)
def _fail(want, ge, ga):
    nan = np.nan
    if want == 1 or want == 2:
        for i in range(ga.shape[0]):
            ga[i] = nan
    if want == 2:
        for i in range(ge.shape[0]):
            ge[i] = nan
    return nan, nan, nan


# Fused loops: branch-free inner loops (error_model='numpy': no division checks) so that LLVM vectorises
# them; 'reassoc' lets it vectorise the sums (round-off of order 1e-16 only); no 'nnan'/'ninf', so the
# non-finite checks stay valid. A node with R <= 0 (or NaN) is counted, not branched on.
_FM = {"reassoc", "contract"}


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _synthesis(u, P, idx, nk, G):
    """Legendre sums into the blocks of G (nt rows each): G_k[t, m] = sum_l d^k Pbar_l^|m|(theta_t) u_lm
    (k < nk) in blocks 0..nk-1, then the phi-derivative blocks by T1 = D T0, T2 = -m^2 T0 (block nk: m G0[-m];
    with nk = 3 also block 4: m G1[-m], block 5: -m^2 G0)."""
    nt = P.shape[1]
    L = P.shape[2] - 1
    nm = P.shape[3]
    C = np.zeros((L + 1, nm))
    lmin = L + 1
    for i in range(idx.shape[1]):
        C[idx[0, i], idx[1, i]] = u[i]
        lmin = min(lmin, idx[0, i])
    G[:, :] = 0.0
    for k in range(nk):
        for t in range(nt):
            r = k * nt + t
            for l in range(lmin, L + 1):
                for mc in range(nm):
                    G[r, mc] += P[k, t, l, mc] * C[l, mc]
    for t in range(nt):
        for mc in range(nm):
            m = mc - L
            G[nk * nt + t, mc] = m * G[t, nm - 1 - mc]
            if nk == 3:
                G[4 * nt + t, mc] = m * G[nt + t, nm - 1 - mc]
                G[5 * nt + t, mc] = -(m * m) * G[t, mc]


@njit(cache=True)
def _split_tables(T0, ns):
    """Fourier columns and factors of the two half-periods. ns = 2 (even n_phi): T_m(phi + pi) = (-1)^m T_m(phi),
    so with E = the |m|-even part and O = the |m|-odd part on the first half-period, f = E + O there and E - O
    on the second: (columns of |m| even, of |m| odd, their factors on the first half). ns = 1: all columns,
    all factors, and an empty second set."""
    nm, nph = T0.shape
    L = (nm - 1) // 2
    h = nph // ns
    n0 = 0
    for mc in range(nm):
        if ns == 1 or (mc - L) % 2 == 0:
            n0 += 1
    c0 = np.empty(n0, dtype=np.int64)
    c1 = np.empty(nm - n0, dtype=np.int64)
    i0 = 0
    i1 = 0
    for mc in range(nm):
        if ns == 1 or (mc - L) % 2 == 0:
            c0[i0] = mc
            i0 += 1
        else:
            c1[i1] = mc
            i1 += 1
    T0s = np.empty((n0, h))
    T1s = np.empty((nm - n0, h))
    for i in range(n0):
        for p in range(h):
            T0s[i, p] = T0[c0[i], p]
    for i in range(nm - n0):
        for p in range(h):
            T1s[i, p] = T0[c1[i], p]
    return c0, c1, T0s, T1s


@njit(cache=True)
def _gather(G, cols):
    out = np.empty((G.shape[0], cols.shape[0]))
    for r in range(G.shape[0]):
        for i in range(cols.shape[0]):
            out[r, i] = G[r, cols[i]]
    return out


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _butterfly(J, nrows, stride, h):
    """(half 0, half 1) <- (half 0 + half 1, half 0 - half 1) on the first nrows rows of each half (rows
    r and stride + r of J): from the |m|-even and |m|-odd parts to the two half-periods (synthesis), and back
    (analysis: the transpose)."""
    for r in range(nrows):
        for p in range(h):
            a = J[r, p]
            b = J[stride + r, p]
            J[r, p] = a + b
            J[stride + r, p] = a - b


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _moments(J, trig, nt, h, ns, stride):
    """closed-integral (1 + f)^k dOmega, k = 1, 2, 3 (f = block 0 of each half of J)."""
    M1 = 0.0
    M2 = 0.0
    M3 = 0.0
    for t in range(nt):
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for s in range(ns):
            o = s * stride + t
            for p in range(h):
                g = 1.0 + J[o, p]
                gg = g * g
                s1 += g
                s2 += gg
                s3 += gg * g
        wt = trig[0, t]
        M1 += wt * s1
        M2 += wt * s2
        M3 += wt * s3
    return M1, M2, M3


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _node_area(R, a, b, is2):
    """(dA, d dA/dR, d dA/df_t, d dA/df_p) of dA = R w, w = sqrt(R^2 + |grad rho|^2)."""
    w = math.sqrt(R * R + a * a + b * b * is2)
    iw = 1.0 / w
    return R * w, w + R * R * iw, R * a * iw, R * b * iw * is2


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _node_full(R, a, c, b, d, e, cot, cs, is2, is3, is4):
    """ExactGeometry._pointwise at one node: (dA, (2H)^2 dA/2, then the partials of the energy integrand over
    (R, f_t, f_tt, f_p, f_tp, f_pp), then those of dA over (R, f_t, f_p))."""
    bb = b * b
    pp = a * a + bb * is2
    w = math.sqrt(R * R + pp)
    iw = 1.0 / w
    dA = R * w
    lap = c + cot * a + e * is2
    q = 2 * a * a * c + 4 * a * b * d * is2 - 2 * a * bb * cs * is3 + 2 * bb * e * is4
    iw2 = iw * iw
    iw3 = iw2 * iw
    iR = 1.0 / R
    K = 2 * iw + pp * iw3 - lap * iR * iw + 0.5 * q * iR * iw3         # 2H
    hk2 = 0.5 * K * K
    w_R = R * iw
    w_a = a * iw
    w_b = b * iw * is2
    q_a = 4 * a * c + 4 * b * d * is2 - 2 * bb * cs * is3
    q_b = 4 * a * d * is2 - 4 * a * b * cs * is3 + 4 * b * e * is4
    K_w = -2 * iw2 - 3 * pp * iw2 * iw2 + lap * iR * iw2 - 1.5 * q * iR * iw2 * iw2
    K_lap = -iR * iw
    K_q = 0.5 * iR * iw3
    K_R0 = lap * iR * iR * iw - 0.5 * q * iR * iR * iw3
    dA0 = w + R * w_R
    dA1 = R * w_a
    dA2 = R * w_b
    KdA = K * dA
    return (dA, hk2 * dA,
            KdA * (K_R0 + K_w * w_R) + hk2 * dA0,
            KdA * (K_w * w_a + iw3 * (2 * a) + K_lap * cot + K_q * q_a) + hk2 * dA1,
            KdA * (K_lap + K_q * (2 * a * a)),
            KdA * (K_w * w_b + iw3 * (2 * b * is2) + K_q * q_b) + hk2 * dA2,
            KdA * (K_q * (4 * a * b * is2)),
            KdA * (K_lap * is2 + K_q * (2 * bb * is4)),
            dA0, dA1, dA2)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _pointwise_area(J, V2, trig, r0, nt, h, ns, stride, grad):
    """Area; with grad its weighted partials over (R, f_t, f_p) in place of the jet blocks 0, 1, 2 and w R^2
    into V2. Returns (A, partial_00 A, partial_00 V, number of nodes with R <= 0 or NaN)."""
    area = 0.0
    gA00 = 0.0
    gV00 = 0.0
    nbad = 0
    for t in range(nt):
        wt = trig[0, t]
        is2 = 1.0 / trig[1, t]
        ra = 0.0
        sa = 0.0
        sv = 0.0
        nb = 0
        for s in range(ns):
            o = s * stride + t
            v = s * nt + t
            if grad:
                for p in range(h):
                    R = r0 + J[o, p]
                    nb += not (R > 0.0)
                    x, x0, x1, x2 = _node_area(R, J[o + nt, p], J[o + 2 * nt, p], is2)
                    ra += x
                    sa += x0
                    sv += R * R
                    J[o, p] = wt * x0
                    J[o + nt, p] = wt * x1
                    J[o + 2 * nt, p] = wt * x2
                    V2[v, p] = wt * R * R
            else:
                for p in range(h):
                    R = r0 + J[o, p]
                    nb += not (R > 0.0)
                    ra += _node_area(R, J[o + nt, p], J[o + 2 * nt, p], is2)[0]
        area += wt * ra
        gA00 += wt * sa
        gV00 += wt * sv
        nbad += nb
    return area, gA00, gV00, nbad


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _pointwise_full(J, V2, trig, r0, nt, h, ns, stride):
    """The jet blocks (R, f_t, f_tt, f_p, f_tp, f_pp) are replaced by the weighted partials of the energy
    integrand over them, blocks 6, 7, 8 get those of the area over (R, f_t, f_p), V2 w R^2. Returns
    (A, F, partial_00 A, partial_00 F, partial_00 V, number of nodes with R <= 0 or NaN)."""
    area = 0.0
    energy = 0.0
    gA00 = 0.0
    gF00 = 0.0
    gV00 = 0.0
    nbad = 0
    for t in range(nt):
        wt = trig[0, t]
        cot = trig[4, t]
        cs = trig[5, t]
        is2 = 1.0 / trig[1, t]
        is3 = 1.0 / trig[2, t]
        is4 = 1.0 / trig[3, t]
        ra = 0.0
        re = 0.0
        sa = 0.0
        sf = 0.0
        sv = 0.0
        nb = 0
        for s in range(ns):
            o = s * stride + t
            v = s * nt + t
            for p in range(h):
                R = r0 + J[o, p]
                nb += not (R > 0.0)
                x = _node_full(R, J[o + nt, p], J[o + 2 * nt, p], J[o + 3 * nt, p], J[o + 4 * nt, p],
                               J[o + 5 * nt, p], cot, cs, is2, is3, is4)
                ra += x[0]
                re += x[1]
                sf += x[2]
                sa += x[8]
                sv += R * R
                J[o, p] = wt * x[2]
                J[o + nt, p] = wt * x[3]
                J[o + 2 * nt, p] = wt * x[4]
                J[o + 3 * nt, p] = wt * x[5]
                J[o + 4 * nt, p] = wt * x[6]
                J[o + 5 * nt, p] = wt * x[7]
                J[o + 6 * nt, p] = wt * x[8]
                J[o + 7 * nt, p] = wt * x[9]
                J[o + 8 * nt, p] = wt * x[10]
                V2[v, p] = wt * R * R
        area += wt * ra
        energy += wt * re
        gA00 += wt * sa
        gF00 += wt * sf
        gV00 += wt * sv
        nbad += nb
    return area, energy, gA00, gF00, gV00, nbad


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _pointwise_values(J, trig, r0, nt, h, ns, stride):
    """(A, F, number of nodes with R <= 0 or NaN) from the jet blocks (R, f_t, f_tt, f_p, f_tp, f_pp); J is
    not modified."""
    area = 0.0
    energy = 0.0
    nbad = 0
    for t in range(nt):
        cot = trig[4, t]
        cs = trig[5, t]
        is2 = 1.0 / trig[1, t]
        is3 = 1.0 / trig[2, t]
        is4 = 1.0 / trig[3, t]
        ra = 0.0
        re = 0.0
        nb = 0
        for s in range(ns):
            o = s * stride + t
            for p in range(h):
                R = r0 + J[o, p]
                nb += not (R > 0.0)
                a = J[o + nt, p]
                c = J[o + 2 * nt, p]
                b = J[o + 3 * nt, p]
                d = J[o + 4 * nt, p]
                e = J[o + 5 * nt, p]
                bb = b * b
                pp = a * a + bb * is2
                w = math.sqrt(R * R + pp)
                iw = 1.0 / w
                lap = c + cot * a + e * is2
                q = 2 * a * a * c + 4 * a * b * d * is2 - 2 * a * bb * cs * is3 + 2 * bb * e * is4
                iw3 = iw * iw * iw
                K = 2 * iw + pp * iw3 + (0.5 * q * iw3 - lap * iw) / R          # 2H
                dA = R * w
                ra += dA
                re += 0.5 * K * K * dA
        wt = trig[0, t]
        area += wt * ra
        energy += wt * re
        nbad += nb
    return area, energy, nbad


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _project(J, V2, o, s, nt, h, ns, stride):
    """Fixed volume: block o (a d/dR coefficient) minus (partial_00 X / partial_00 V) w R^2."""
    for k in range(ns):
        for t in range(nt):
            for p in range(h):
                J[k * stride + o * nt + t, p] -= s * V2[k * nt + t, p]


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _analysis(Z, o, nk, P, idx, nt, H, out):
    """out_i = sum_t H0[t, m] Pbar_l + H1 Pbar_l' (+ H2 Pbar_l'') with, from Z = J T0^T (blocks of nt rows from
    block o; T1 = D T0: (X T1^T)[t, m] = -m (X T0^T)[t, -m], T2 = -m^2 T0):
    nk = 3 (energy; blocks cR, ca, cc, cb, cd, ce): H0 = Z_cR - m Z_cb[-m] - m^2 Z_ce,
    H1 = Z_ca - m Z_cd[-m], H2 = Z_cc;
    nk = 2 (area; blocks R, t, p): H0 = Z_R - m Z_p[-m], H1 = Z_t."""
    L = P.shape[2] - 1
    nm = P.shape[3]
    for t in range(nt):
        for mc in range(nm):
            m = mc - L
            mr = nm - 1 - mc
            if nk == 3:
                H[t, mc] = Z[o * nt + t, mc] - m * Z[(o + 3) * nt + t, mr] - (m * m) * Z[(o + 5) * nt + t, mc]
                H[nt + t, mc] = Z[(o + 1) * nt + t, mc] - m * Z[(o + 4) * nt + t, mr]
                H[2 * nt + t, mc] = Z[(o + 2) * nt + t, mc]
            else:
                H[t, mc] = Z[o * nt + t, mc] - m * Z[(o + 2) * nt + t, mr]
                H[nt + t, mc] = Z[(o + 1) * nt + t, mc]
    lmin = L + 1
    for i in range(idx.shape[1]):
        lmin = min(lmin, idx[0, i])
    M = np.zeros((L + 1, nm))
    for k in range(nk):
        for t in range(nt):
            r = k * nt + t
            for l in range(lmin, L + 1):
                for mc in range(nm):
                    M[l, mc] += H[r, mc] * P[k, t, l, mc]
    for i in range(idx.shape[1]):
        out[i] = M[idx[0, i], idx[1, i]]


@njit(cache=True)
def _fourier_analysis(J, nrows, st, ns, h, c0, c1, T0s, T1s, nm):
    """Z (nrows, nm) = the first nrows rows of each half of J times T0^T (the transpose of the synthesis:
    butterfly back to the |m|-even and |m|-odd parts, one BLAS product for each, scattered to their columns)."""
    Z = np.empty((nrows, nm))
    if ns == 2:
        _butterfly(J, nrows, st, h)
    Zs = np.dot(J[:nrows], T0s.T)
    for r in range(nrows):
        for i in range(c0.shape[0]):
            Z[r, c0[i]] = Zs[r, i]
    if ns == 2:
        Zs = np.dot(J[st:st + nrows], T1s.T)
        for r in range(nrows):
            for i in range(c1.shape[0]):
                Z[r, c1[i]] = Zs[r, i]
    return Z


@njit(cache=True)
def _volume_u00(J, trig, nt, h, ns, st):
    """The constant u00 that fixes the volume at 4 pi/3 (Newton on the cubic in u00; as ExactGeometry._u00)."""
    M1, M2, M3 = _moments(J, trig, nt, h, ns, st)
    return _u00_from_moments(M1, M2, M3)


@njit(cache=True)
def exact_evaluate(u, geo, want, ge, ga):
    """geo = the 4-tuple of ``geometry_tables``. want = 0: values only (area and energy; no gradients; ge, ga
    untouched);
    1: area and its fixed-volume gradient into ga (energy not computed: returned as nan, ge untouched);
    2: area, energy and both fixed-volume gradients (ge <- dF/du, ga <- dA/du);
    3: the area alone (first derivatives of the jet only, no analysis; energy nan, ge, ga untouched): what the
    projection onto the area evaluates.
    Returns (area, energy, u00) as floats; if the shape is not a radial graph (R <= 0 at a node) or anything
    is non-finite, returns (nan, nan, nan) (and sets the gradients that ``want`` asks for to nan)."""
    P, T, trig, idx = geo
    ns = 2 if T.shape[2] % 2 == 0 else 1        # half-periods (E and O parts), see _split_tables
    c0, c1, T0s, T1s = _split_tables(T[0], ns)
    return _evaluate(u, geo, want, ge, ga, np.empty((0, 1)), c0, c1, T0s, T1s)


@njit(cache=True)
def _jet_into(u, P, idx, nk, nsyn, c0, c1, T0s, T1s, J, row0, st, ns):
    """Synthesis (Legendre sums, then J_s = G_s T_s by BLAS and the butterfly) of the nsyn jet blocks of u
    into rows row0 .. row0 + nsyn nt of each half of J (halves st rows apart)."""
    nt = P.shape[1]
    G = np.empty((nsyn * nt, P.shape[3]))
    _synthesis(u, P, idx, nk, G)
    np.dot(_gather(G, c0), T0s, J[row0:row0 + nsyn * nt])
    if ns == 2:
        np.dot(_gather(G, c1), T1s, J[st + row0:st + row0 + nsyn * nt])
        _butterfly(J[row0:], nsyn * nt, st, J.shape[1])


@njit(cache=True)
def _evaluate(u, geo, want, ge, ga, keep, c0, c1, T0s, T1s):
    """exact_evaluate with the split Fourier tables given; with keep (ns 6 nt rows) the jet (R - r0, f_t, f_p)
    of u is copied into its blocks 0, 1, 2 of each half before the node pass overwrites it."""
    P, T, trig, idx = geo
    nt = P.shape[1]
    nph = T.shape[2]
    if nt == 0 or u.shape[0] != idx.shape[1]:
        return _fail(want, ge, ga)
    full = want == 2
    grad = want == 1 or want == 2
    jet2 = want == 0 or want == 2        # the energy needs the second derivatives
    nk = 3 if jet2 else 2                # Legendre blocks (theta derivatives) of the synthesis
    nsyn = 6 if jet2 else 3              # jet blocks: (R, f_t, f_tt, f_p, f_tp, f_pp) or (R, f_t, f_p)
    nb = 9 if full else nsyn             # blocks of J: the jet, then (want 2) the area's partials
    ns = 2 if nph % 2 == 0 else 1
    h = nph // ns
    st = nb * nt                         # rows of one half of J
    J = np.empty((ns * st, h))           # rows s * st + k * nt + t: half s, block k, theta row t
    _jet_into(u, P, idx, nk, nsyn, c0, c1, T0s, T1s, J, np.int64(0), st, ns)
    if keep.shape[0] > 0:
        for s in range(ns):
            for k in range(3):
                src = k if (k < 2 or not jet2) else 3
                keep[s * 6 * nt + k * nt:s * 6 * nt + (k + 1) * nt] = J[s * st + src * nt:s * st + (src + 1) * nt]
    # ---------------------------------------------------------------- u00 (as ExactGeometry._u00)
    u00 = _volume_u00(J, trig, nt, h, ns, st)
    if not np.isfinite(u00):
        return _fail(want, ge, ga)
    # ---------------------------------------------------------------- pointwise
    V2 = np.empty((ns * nt if grad else 0, h))
    gA00 = 0.0
    gF00 = 0.0
    gV00 = 0.0
    if full:
        area, energy, gA00, gF00, gV00, nbad = _pointwise_full(J, V2, trig, 1.0 + u00, nt, h, ns, st)
    elif not jet2:                       # want 1 or 3: the area alone
        area, gA00, gV00, nbad = _pointwise_area(J, V2, trig, 1.0 + u00, nt, h, ns, st, grad)
        energy = np.nan
    else:
        area, energy, nbad = _pointwise_values(J, trig, 1.0 + u00, nt, h, ns, st)
    if nbad or not np.isfinite(area) or (jet2 and not np.isfinite(energy)):
        return _fail(want, ge, ga)
    if not grad:
        return area, energy, u00
    # ---------------------------------------------------------------- fixed volume, analysis (BLAS)
    oA = 6 if full else 0                # first block of the area's partials
    _project(J, V2, oA, gA00 / gV00, nt, h, ns, st)
    if full:
        _project(J, V2, np.int64(0), gF00 / gV00, nt, h, ns, st)
    Z = _fourier_analysis(J, st, st, ns, h, c0, c1, T0s, T1s, P.shape[3])
    H = np.empty((3 * nt, P.shape[3]))
    _analysis(Z, oA, np.int64(2), P, idx, nt, H, ga)
    if full:
        _analysis(Z, np.int64(0), np.int64(3), P, idx, nt, H, ge)
    for i in range(idx.shape[1]):
        if not (np.isfinite(ga[i]) and (not full or np.isfinite(ge[i]))):
            return _fail(want, ge, ga)
    return area, energy, u00


# ------------------------------------------------------------------ runtime grid rule
def _compare(r0, g0, r1, g1, want):
    """Largest change of (A, F) relative to themselves and of (grad A, grad F) relative to their max size
    (floored at 1e-3 of the function's value: a nearly spherical state has vanishing gradients)."""
    ch = 0.0
    for k in range(2 if want >= 2 else 1):
        ch = max(ch, abs(r0[k] - r1[k]) / abs(r1[k]))
        scale = max(float(np.max(np.abs(g1[k]))) if g1[k].size else 0.0, 1e-3 * abs(r1[k]))
        if g1[k].size:
            ch = max(ch, float(np.max(np.abs(g0[k] - g1[k]))) / scale)
    return ch


def evaluate_on(geo, u, want=2):
    """(area, energy, u00), grad_area, grad_energy of ``exact_evaluate`` (allocating the outputs)."""
    u = np.ascontiguousarray(u, dtype=np.float64)
    ga = np.zeros(u.shape[0])
    ge = np.zeros(u.shape[0])
    vals = exact_evaluate(u, geo, want, ge, ga)
    return vals, ga, ge


def grid_change(modes, u, order, pad=12, step=4, want=2, _tables=None):
    """Change of values and gradients (as ``choose_grid`` measures it) between default_grid(L, order, pad) and
    default_grid(L, order + step, pad)."""
    modes = np.asarray(modes, dtype=np.int64).reshape(-1, 2)
    L = int(modes[:, 0].max()) if modes.shape[0] else 2
    return degree_change(modes, u, order * L + pad, (order + step) * L + pad, want, _tables)


def degree_change(modes, u, d, d_ref, want=2, _tables=None):
    """Change of values and gradients (as ``choose_grid`` measures it) between the rules exact to degree d and
    to degree d_ref (``exact_geometry.grid_of_degree``); ``_tables`` caches the evaluations by degree."""
    modes = np.asarray(modes, dtype=np.int64).reshape(-1, 2)
    tabs = {} if _tables is None else _tables

    def at(D):
        if D not in tabs:
            tabs[D] = evaluate_on(geometry_tables(modes, *grid_of_degree(D)), u, want)
        return tabs[D]

    (v0, ga0, ge0), (v1, ga1, ge1) = at(d), at(d_ref)
    if not (np.isfinite(v0[0]) and np.isfinite(v1[0])):
        return math.nan
    return _compare((v0[0], v0[1]), (ga0, ge0), (v1[0], v1[1]), (ga1, ge1), want)


MAX_GRID_DEGREE = 480      # the largest exactness degree D = K L + pad that choose_grid tries


def choose_grid(modes, u_ref, tol=1e-10, order_min=4, pad=12, max_degree: int = MAX_GRID_DEGREE,
                rung: int = 2, degree_step: int = 0) -> tuple[int, int]:
    """Smallest (n_theta, n_phi) = default_grid(L, K, pad) for K = order_min, order_min + rung, ... whose values
    and gradients at u_ref differ from those of the grid with K+4 by less than tol (values relative, gradients
    relative to their max, floored at 1e-3 of the value). The accuracy is set by the exactness degree
    D = K L + pad and the size of the shape, not by K alone (small q_max at large excess area needs a large
    K), so the ladder stops at D = ``max_degree``: raises ValueError naming the state's largest radial
    deviation if it has not converged there, or if u_ref is not a radial graph. ``rung`` 1 steps the degree
    by L, 2 by 2 L. ``degree_step`` > 0 replaces the rungs by a ladder in the exactness degree itself:
    D = order_min L + pad, + degree_step, ..., each compared with D + 4 L (the same reference distance), the
    grid ``exact_geometry.grid_of_degree(D)`` (the run-time grid: degree_step 2, one more theta node per rung)."""
    modes = np.asarray(modes, dtype=np.int64).reshape(-1, 2)
    u_ref = np.ascontiguousarray(u_ref, dtype=np.float64)
    if u_ref.shape != (modes.shape[0],):
        raise ValueError(f"u_ref must have shape ({modes.shape[0]},), got {u_ref.shape}")
    L = int(modes[:, 0].max()) if modes.shape[0] else 2
    step = int(degree_step) if degree_step > 0 else int(rung) * L
    tabs = {}
    D = int(order_min) * L + pad
    last = math.nan
    while D <= max_degree:
        last = degree_change(modes, u_ref, D, D + 4 * L, 2, tabs)
        if last < tol:
            return grid_of_degree(D)
        if not math.isfinite(last):
            K = (D - pad) // L
            raise ValueError(f"u_ref is not a radial graph (r <= 0 on the grid of order {K} or {K + 4}; "
                             f"largest radial deviation max|r - 1| = {_radial_deviation(modes, u_ref, L, K, pad):.3g})")
        D += step
    D -= step
    K = (D - pad) // L
    raise ValueError(f"exact geometry grid not converged to {tol:g} by exactness degree {D} (order {K}; "
                     f"last change {last:.3g}) at a state with largest radial deviation max|r - 1| = "
                     f"{_radial_deviation(modes, u_ref, L, K, pad):.3g}")


def _radial_deviation(modes, u, L, K, pad):
    """max |r - 1| over the nodes of default_grid(L, K, pad), r = 1 + u00 + sum u_lm Y_lm at V = 4 pi/3."""
    g = ExactGeometry(modes, *default_grid(L, K, pad))
    f = g.jet(u)[0]
    return float(np.max(np.abs(f + g._u00(f))))
