"""A vehicle's oriented box and the gap between two boxes (numba, scalars and (4, 2) corner arrays).

A vehicle's box has length L and width W [m] and is centred `offset` [m] ahead of the state point (the rear
axle of the bicycle model) along the heading theta.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def box_corners(x, y, th, length, width, offset, out):
    """Writes the four corners (4, 2) [m] of the box of a vehicle at (x, y, th) [m, m, rad] into `out`."""
    c, s = math.cos(th), math.sin(th)
    cx, cy = x + offset * c, y + offset * s
    hl, hw = 0.5 * length, 0.5 * width
    signs = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))
    for k in range(4):
        a, b = signs[k][0] * hl, signs[k][1] * hw
        out[k, 0] = cx + a * c - b * s
        out[k, 1] = cy + a * s + b * c


@njit(cache=True)
def _separated(p, q):
    """Separating-axis test for two convex quadrilaterals (4, 2)."""
    for poly in (p, q):
        for k in range(4):
            ex, ey = poly[(k + 1) % 4, 0] - poly[k, 0], poly[(k + 1) % 4, 1] - poly[k, 1]
            nx, ny = -ey, ex
            pmin, pmax, qmin, qmax = 1e300, -1e300, 1e300, -1e300
            for m in range(4):
                a = p[m, 0] * nx + p[m, 1] * ny
                b = q[m, 0] * nx + q[m, 1] * ny
                pmin, pmax = min(pmin, a), max(pmax, a)
                qmin, qmax = min(qmin, b), max(qmax, b)
            if pmax < qmin or qmax < pmin:
                return True
    return False


@njit(cache=True)
def _point_segment(px, py, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    t = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
    t = min(1.0, max(0.0, t))
    dx, dy = px - (ax + t * ex), py - (ay + t * ey)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def box_gap(p, q):
    """Distance between two disjoint convex quadrilaterals, 0 if they overlap."""
    if not _separated(p, q):
        return 0.0
    best = 1e300
    for poly, other in ((p, q), (q, p)):
        for m in range(4):
            for k in range(4):
                d = _point_segment(poly[m, 0], poly[m, 1], other[k, 0], other[k, 1],
                                   other[(k + 1) % 4, 0], other[(k + 1) % 4, 1])
                best = min(best, d)
    return best
