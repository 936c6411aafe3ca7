"""The compiled kernel of :mod:`drake_bpo.geometry.distance_bounds` (numba; scalar loops, no
allocation per configuration). Imported on first use: compiling it takes a few seconds once, then it
loads from numba's on-disk cache."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLD = (math.sqrt(5.0) - 1.0) / 2.0
_ITERATIONS = 26


@njit(cache=True, inline="always")
def _point_box(x0, x1, x2, c, R, h):
    """Distance [m] from the point x to the box (center c, axes the columns of R, half extents h)."""
    d0, d1, d2 = x0 - c[0], x1 - c[1], x2 - c[2]
    s = 0.0
    for k in range(3):
        u = abs(d0 * R[0, k] + d1 * R[1, k] + d2 * R[2, k]) - h[k]
        if u > 0.0:
            s += u * u
    return math.sqrt(s)


@njit(cache=True)
def _segment_box(a, b, c, R, h, clear, touch):
    """(lower, upper) bounds [m] on the distance from the segment a→b to the box. The point–box
    distance f is convex along the segment; golden-section search keeps its minimiser in the bracket
    [lo, hi], so any f(x) there less the segment's length (f's Lipschitz constant in the segment
    parameter) times the bracket bounds the minimum from below; the least f met bounds it from above.
    Returns early once the lower bound exceeds ``clear`` or the upper one falls below ``touch``."""
    e0, e1, e2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    length = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    lo, hi = 0.0, 1.0
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = _point_box(a[0] + e0 * x1, a[1] + e1 * x1, a[2] + e2 * x1, c, R, h)
    f2 = _point_box(a[0] + e0 * x2, a[1] + e1 * x2, a[2] + e2 * x2, c, R, h)
    best = min(f1, f2, _point_box(a[0], a[1], a[2], c, R, h), _point_box(b[0], b[1], b[2], c, R, h))
    lower = max(max(f1, f2) - length * (hi - lo), 0.0)
    for _ in range(_ITERATIONS):
        if lower > clear or best < touch:
            break
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _GOLD * (hi - lo)
            f1 = _point_box(a[0] + e0 * x1, a[1] + e1 * x1, a[2] + e2 * x1, c, R, h)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _GOLD * (hi - lo)
            f2 = _point_box(a[0] + e0 * x2, a[1] + e1 * x2, a[2] + e2 * x2, c, R, h)
        best = min(best, f1, f2)
        lower = max(lower, max(f1, f2) - length * (hi - lo))
    return lower, best


@njit(cache=True)
def _segment_segment(p, q, u, v):
    """Exact distance [m] between the segments p→q and u→v (clamped closest points)."""
    d1 = q - p
    d2 = v - u
    r = p - u
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    eps = 1e-14
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
        if e <= eps:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            bb = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
            den = a * e - bb * bb
            s = min(max((bb * f - c * e) / den, 0.0), 1.0) if den > eps else 0.0
            t = (bb * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((bb - c) / a, 0.0), 1.0)
    w0 = p[0] + d1[0] * s - u[0] - d2[0] * t
    w1 = p[1] + d1[1] * s - u[1] - d2[1] * t
    w2 = p[2] + d1[2] * s - u[2] - d2[2] * t
    return math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)


@njit(cache=True)
def _box_box_lower(c1, R1, h1, c2, R2, h2):
    """A lower bound [m] on the distance between two boxes: the largest gap between their
    projections on the 15 axes of the separating-axis test (a projection gap is a lower bound of the
    distance on any unit axis)."""
    d0, d1, d2 = c2[0] - c1[0], c2[1] - c1[1], c2[2] - c1[2]
    best = 0.0
    for k in range(15):
        if k < 3:
            u0, u1, u2 = R1[0, k], R1[1, k], R1[2, k]
        elif k < 6:
            u0, u1, u2 = R2[0, k - 3], R2[1, k - 3], R2[2, k - 3]
        else:
            i, j = (k - 6) // 3, (k - 6) % 3
            a0, a1, a2 = R1[0, i], R1[1, i], R1[2, i]
            b0, b1, b2 = R2[0, j], R2[1, j], R2[2, j]
            u0, u1, u2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
            norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
            if norm < 1e-9:
                continue
            u0, u1, u2 = u0 / norm, u1 / norm, u2 / norm
        r1 = (h1[0] * abs(R1[0, 0] * u0 + R1[1, 0] * u1 + R1[2, 0] * u2)
              + h1[1] * abs(R1[0, 1] * u0 + R1[1, 1] * u1 + R1[2, 1] * u2)
              + h1[2] * abs(R1[0, 2] * u0 + R1[1, 2] * u1 + R1[2, 2] * u2))
        r2 = (h2[0] * abs(R2[0, 0] * u0 + R2[1, 0] * u1 + R2[2, 0] * u2)
              + h2[1] * abs(R2[0, 1] * u0 + R2[1, 1] * u1 + R2[2, 1] * u2)
              + h2[2] * abs(R2[0, 2] * u0 + R2[1, 2] * u1 + R2[2, 2] * u2))
        gap = abs(d0 * u0 + d1 * u1 + d2 * u2) - r1 - r2
        if gap > best:
            best = gap
    return best


@njit(cache=True)
def certify_free(Q, W, P, link, is_box, exact, a0, b0, rad, R0, half, fixed_a, fixed_b, fixed_R,
                 pair_i, pair_j, pair_pad, tol, tol_colliding, stop, out):
    """out[n] = 1 when configuration Q[n] (arm joints [rad]) is certified free: every pair
    (pair_i[p], pair_j[p]) of geometries farther apart than pair_pad[p] + tol [m]; −1 when it is
    certified colliding: a pair of geometries that are their shapes exactly (``exact``: a sphere or
    capsule of the robot, a box obstacle) closer than pair_pad[p] − tol_colliding; 0 when neither. With
    ``stop``, the configurations after the first certified colliding one are left at 0 (an edge's
    verdict is then known).

    Geometry g (frame V at q = 0): a capsule (segment a0[g]→b0[g], radius rad[g]) or, where is_box[g],
    a box (center a0[g], axes the columns of R0[g], half extents half[g]) that also keeps its
    enclosing capsule (b0 − a0 the segment's half, from the center; rad its radius). It is moved by
    the first link[g] joints (product of exponentials: axes W through points P at q = 0), or fixed
    where link[g] < 0 (then fixed_a/fixed_b/fixed_R hold it for this base). A capsule–box pair has
    the capsule first."""
    nj = W.shape[0]
    G = a0.shape[0]
    Rc = np.empty((nj + 1, 3, 3))
    tc = np.empty((nj + 1, 3))
    A = fixed_a.copy()
    B = fixed_b.copy()
    Rg = fixed_R.copy()
    M = np.empty((G, 3))
    H = np.empty(G)
    for g in range(G):
        if link[g] < 0:
            _centers(A, B, M, H, rad, is_box, half, g)
    for n in range(Q.shape[0]):
        for i in range(3):
            tc[0, i] = 0.0
            for j in range(3):
                Rc[0, i, j] = 1.0 if i == j else 0.0
        for k in range(nj):  # T_{k+1} = T_k · exp(ξ_k q_k), a rotation about W[k] through P[k]
            w0, w1, w2 = W[k, 0], W[k, 1], W[k, 2]
            s, c = math.sin(Q[n, k]), math.cos(Q[n, k])
            v = 1.0 - c
            r00, r01, r02 = c + w0 * w0 * v, w0 * w1 * v - w2 * s, w0 * w2 * v + w1 * s
            r10, r11, r12 = w1 * w0 * v + w2 * s, c + w1 * w1 * v, w1 * w2 * v - w0 * s
            r20, r21, r22 = w2 * w0 * v - w1 * s, w2 * w1 * v + w0 * s, c + w2 * w2 * v
            p0, p1, p2 = P[k, 0], P[k, 1], P[k, 2]
            t0 = p0 - (r00 * p0 + r01 * p1 + r02 * p2)
            t1 = p1 - (r10 * p0 + r11 * p1 + r12 * p2)
            t2 = p2 - (r20 * p0 + r21 * p1 + r22 * p2)
            for i in range(3):
                x0, x1, x2 = Rc[k, i, 0], Rc[k, i, 1], Rc[k, i, 2]
                tc[k + 1, i] = tc[k, i] + x0 * t0 + x1 * t1 + x2 * t2
                Rc[k + 1, i, 0] = x0 * r00 + x1 * r10 + x2 * r20
                Rc[k + 1, i, 1] = x0 * r01 + x1 * r11 + x2 * r21
                Rc[k + 1, i, 2] = x0 * r02 + x1 * r12 + x2 * r22
        for g in range(G):
            m = link[g]
            if m < 0:
                continue
            for i in range(3):
                A[g, i] = Rc[m, i, 0] * a0[g, 0] + Rc[m, i, 1] * a0[g, 1] + Rc[m, i, 2] * a0[g, 2] + tc[m, i]
                B[g, i] = Rc[m, i, 0] * b0[g, 0] + Rc[m, i, 1] * b0[g, 1] + Rc[m, i, 2] * b0[g, 2] + tc[m, i]
                if is_box[g]:
                    for j in range(3):
                        Rg[g, i, j] = Rc[m, i, 0] * R0[g, 0, j] + Rc[m, i, 1] * R0[g, 1, j] + Rc[m, i, 2] * R0[g, 2, j]
            _centers(A, B, M, H, rad, is_box, half, g)
        verdict = 1
        for p in range(pair_i.shape[0]):
            i, j = pair_i[p], pair_j[p]
            bound = pair_pad[p] + tol
            d0, d1, d2 = M[i, 0] - M[j, 0], M[i, 1] - M[j, 1], M[i, 2] - M[j, 2]
            reach = bound + H[i] + H[j]  # > 0: the bounding spheres are farther apart than the bound
            if d0 * d0 + d1 * d1 + d2 * d2 > reach * reach:
                continue
            upper = math.inf  # an upper bound of the pair's distance, where the shapes are exact
            if not is_box[j]:  # capsule–capsule, exact
                d = _segment_segment(A[i], B[i], A[j], B[j]) - rad[i] - rad[j]
                if d > bound:
                    continue
                upper = d
            elif not is_box[i]:  # capsule–box
                if _point_box(M[i, 0], M[i, 1], M[i, 2], A[j], Rg[j], half[j]) - H[i] > bound:
                    continue  # the capsule lies within H of its midpoint
                touch = pair_pad[p] - tol_colliding + rad[i] if exact[i] and exact[j] else -math.inf
                lower, best = _segment_box(A[i], B[i], A[j], Rg[j], half[j], bound + rad[i], touch)
                if lower - rad[i] > bound:
                    continue
                upper = best - rad[i]
            else:  # box–box: the separating axes, else box i's enclosing capsule against box j
                if _box_box_lower(A[i], Rg[i], half[i], A[j], Rg[j], half[j]) > bound:
                    continue
                if _capsule_of_box_lower(A[i], B[i], rad[i], A[j], Rg[j], half[j], bound) > bound:
                    continue
            verdict = 0
            if exact[i] and exact[j] and upper < pair_pad[p] - tol_colliding:
                verdict = -1
                break
        out[n] = verdict
        if stop and verdict < 0:
            return


@njit(cache=True)
def _capsule_of_box_lower(center, tip, r, c, R, h, clear):
    """A lower bound [m] on the distance from a box (its enclosing capsule: the segment from
    2·center − tip to tip, radius r) to the box (c, R, h); early once above ``clear``."""
    a = 2.0 * center - tip
    return _segment_box(a, tip, c, R, h, clear + r, -math.inf)[0] - r


@njit(cache=True, inline="always")
def _centers(A, B, M, H, rad, is_box, half, g):
    """M[g]: the bounding sphere's center, H[g] its radius [m], of capsule g (A→B, rad) or box g
    (center A, half extents half)."""
    if is_box[g]:
        for i in range(3):
            M[g, i] = A[g, i]
        H[g] = math.sqrt(half[g, 0] ** 2 + half[g, 1] ** 2 + half[g, 2] ** 2)
    else:
        for i in range(3):
            M[g, i] = 0.5 * (A[g, i] + B[g, i])
        e0, e1, e2 = B[g, 0] - A[g, 0], B[g, 1] - A[g, 1], B[g, 2] - A[g, 2]
        H[g] = 0.5 * math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) + rad[g]
