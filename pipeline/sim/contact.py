"""Geometric events: self-contact of the strip, the interface crossing the strip.

Self-contact is detected as a node closer than ``delta`` to a segment that
is not one of its own or its neighbours' segments, and resolved like the
support: the approaching normal velocity is removed by an inelastic impulse
(shared between the node and the segment's two nodes by their masses), the
pair is pushed back to the distance ``delta``, then the segment lengths and
the velocity constraints are restored.  The pair search is a sort-and-sweep along the
strip's longer axis (O(N log N) for strips that do not fold onto one line).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _sweep_axis(q):
    """0 to sweep along x, 1 along z (the axis of larger extent)."""
    ex = q[:, 0].max() - q[:, 0].min()
    ez = q[:, 1].max() - q[:, 1].min()
    return 0 if ex >= ez else 1


@njit(cache=True)
def find_pairs(q, delta, max_pairs):
    """Node-segment pairs closer than delta (node not on the segment or its neighbours).

    Sort-and-sweep along the longer axis: O(N log N + N k), k the number of
    nodes within a segment's band.

    Returns an array (n_pairs, 6): node k, segment j, fraction a, distance, normal nx, nz
    (unit vector from the segment's closest point to the node).
    """
    n = q.shape[0]
    ax = _sweep_axis(q)
    key = q[:, ax].copy()
    order = np.argsort(key)
    skey = key[order]
    out = np.zeros((max_pairs, 6))
    cnt = 0
    for j in range(n - 1):
        x0, z0 = q[j, 0], q[j, 1]
        x1, z1 = q[j + 1, 0], q[j + 1, 1]
        xmin, xmax = min(x0, x1) - delta, max(x0, x1) + delta
        zmin, zmax = min(z0, z1) - delta, max(z0, z1) + delta
        lo = xmin if ax == 0 else zmin
        hi = xmax if ax == 0 else zmax
        ex, ez = x1 - x0, z1 - z0
        e2 = ex * ex + ez * ez
        i0 = np.searchsorted(skey, lo)
        for ii in range(i0, n):
            if skey[ii] > hi:
                break
            k = order[ii]
            if k >= j - 1 and k <= j + 2:
                continue
            px, pz = q[k, 0], q[k, 1]
            if px < xmin or px > xmax or pz < zmin or pz > zmax:
                continue
            a = ((px - x0) * ex + (pz - z0) * ez) / e2
            if a < 0.0:
                a = 0.0
            elif a > 1.0:
                a = 1.0
            cx, cz = x0 + a * ex, z0 + a * ez
            dx, dz = px - cx, pz - cz
            d = math.sqrt(dx * dx + dz * dz)
            if d < delta and cnt < max_pairs:
                if d > 0.0:
                    nx, nz = dx / d, dz / d
                else:
                    nx, nz = -ez / math.sqrt(e2), ex / math.sqrt(e2)
                out[cnt, 0] = k
                out[cnt, 1] = j
                out[cnt, 2] = a
                out[cnt, 3] = d
                out[cnt, 4] = nx
                out[cnt, 5] = nz
                cnt += 1
    return out[:cnt]


@njit(cache=True)
def _cross(ax, az, bx, bz):
    return ax * bz - az * bx


@njit(cache=True)
def _segments_intersect(q, i, j):
    px, pz = q[i, 0], q[i, 1]
    rx, rz = q[i + 1, 0] - px, q[i + 1, 1] - pz
    sx0, sz0 = q[j, 0], q[j, 1]
    sx, sz = q[j + 1, 0] - sx0, q[j + 1, 1] - sz0
    if max(pz, pz + rz) < min(sz0, sz0 + sz) or max(sz0, sz0 + sz) < min(pz, pz + rz):
        return False
    if max(px, px + rx) < min(sx0, sx0 + sx) or max(sx0, sx0 + sx) < min(px, px + rx):
        return False
    den = _cross(rx, rz, sx, sz)
    if den == 0.0:
        return False
    t = _cross(sx0 - px, sz0 - pz, sx, sz) / den
    u = _cross(sx0 - px, sz0 - pz, rx, rz) / den
    return 0.0 < t < 1.0 and 0.0 < u < 1.0


@njit(cache=True)
def strip_crosses_itself(q):
    """True when two non-adjacent segments intersect (sort-and-sweep on segment bounds)."""
    n = q.shape[0]
    ax = _sweep_axis(q)
    m = n - 1
    lo = np.empty(m)
    hi = np.empty(m)
    for i in range(m):
        lo[i] = min(q[i, ax], q[i + 1, ax])
        hi[i] = max(q[i, ax], q[i + 1, ax])
    order = np.argsort(lo)
    for a in range(m):
        i = order[a]
        for b in range(a + 1, m):
            j = order[b]
            if lo[j] > hi[i]:
                break
            if abs(i - j) < 2:
                continue
            if _segments_intersect(q, min(i, j), max(i, j)):
                return True
    return False


@njit(cache=True)
def arc_crosses_strip(q, cx, cz, R, alpha2, phi, j1, j2, x1x, x1z, x2x, x2z, eps):
    """True when the interface arc (centre c, radius R, from angle alpha2 sweeping phi)
    meets a strip segment away from the contact points (farther than eps)."""
    n = q.shape[0]
    aphi = abs(phi)
    for j in range(n - 1):
        px, pz = q[j, 0], q[j, 1]
        dx, dz = q[j + 1, 0] - px, q[j + 1, 1] - pz
        fx, fz = px - cx, pz - cz
        a = dx * dx + dz * dz
        b = 2.0 * (fx * dx + fz * dz)
        c = fx * fx + fz * fz - R * R
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        for sgn in (-1.0, 1.0):
            t = (-b + sgn * sq) / (2.0 * a)
            if t < 0.0 or t > 1.0:
                continue
            X = px + t * dx
            Z = pz + t * dz
            if math.hypot(X - x1x, Z - x1z) < eps or math.hypot(X - x2x, Z - x2z) < eps:
                continue
            beta = math.atan2(Z - cz, X - cx)
            if phi > 0:
                d = (beta - alpha2) % (2.0 * math.pi)
            else:
                d = (alpha2 - beta) % (2.0 * math.pi)
            if d < aphi:
                return True
    return False


@njit(cache=True)
def apply_pairs(q, v, m, pairs, delta, fixed):
    """One pass of inelastic impulses and position corrections over the pairs (in place)."""
    for p in range(pairs.shape[0]):
        k = int(pairs[p, 0])
        j = int(pairs[p, 1])
        a = pairs[p, 2]
        nx, nz = pairs[p, 4], pairs[p, 5]
        wk = 0.0 if fixed[k, 0] else 1.0 / m[k]
        wj0 = 0.0 if fixed[j, 0] else (1.0 - a) * (1.0 - a) / m[j]
        wj1 = 0.0 if fixed[j + 1, 0] else a * a / m[j + 1]
        wsum = wk + wj0 + wj1
        if wsum == 0.0:
            continue
        # current distance
        cx = (1.0 - a) * q[j, 0] + a * q[j + 1, 0]
        cz = (1.0 - a) * q[j, 1] + a * q[j + 1, 1]
        d = (q[k, 0] - cx) * nx + (q[k, 1] - cz) * nz
        pen = delta - d
        if pen > 0.0:
            P = pen / wsum
            if not fixed[k, 0]:
                q[k, 0] += P / m[k] * nx
                q[k, 1] += P / m[k] * nz
            if not fixed[j, 0]:
                q[j, 0] -= (1.0 - a) * P / m[j] * nx
                q[j, 1] -= (1.0 - a) * P / m[j] * nz
            if not fixed[j + 1, 0]:
                q[j + 1, 0] -= a * P / m[j + 1] * nx
                q[j + 1, 1] -= a * P / m[j + 1] * nz
        vcx = (1.0 - a) * v[j, 0] + a * v[j + 1, 0]
        vcz = (1.0 - a) * v[j, 1] + a * v[j + 1, 1]
        vrel = (v[k, 0] - vcx) * nx + (v[k, 1] - vcz) * nz
        if vrel < 0.0:
            P = -vrel / wsum
            if not fixed[k, 0]:
                v[k, 0] += P / m[k] * nx
                v[k, 1] += P / m[k] * nz
            if not fixed[j, 0]:
                v[j, 0] -= (1.0 - a) * P / m[j] * nx
                v[j, 1] -= (1.0 - a) * P / m[j] * nz
            if not fixed[j + 1, 0]:
                v[j + 1, 0] -= a * P / m[j + 1] * nx
                v[j + 1, 1] -= a * P / m[j + 1] * nz
