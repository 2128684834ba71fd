"""The authors' collision model and its Gauss-Newton linearisation (DESIGN §2).

Ego vehicle i is covered by two circles with centres c_o = p_i + o [cos theta_i, sin theta_i], o in `offsets`
(+2.68 m, -0.28 m from the rear axle). The other vehicle j is an ellipse with semi-axes (a, b) = (4.275, 2.375) m
centred at q_j = p_j + e [cos theta_j, sin theta_j] (e: `ellipse_offset`, default wheelbase / 2, the body centre)
and aligned with theta_j. With S = diag(1/a, 1/b) and R_j the rotation into j's frame, the constraint is

    h = a (||S R_j (c_o - q_j)|| - 1 - margin) >= 0

Scaling by a expresses h in metres: moving c_o by |h| metres along the gradient restores the constraint to first
order (||grad|| >= 1 / a), so a violation in these units bounds the position error from above.

Every ordered pair of vehicles gives, at each step k = 1..H, four rows: i's two circles against j's ellipse (rows
0, 1) and j's two circles against i's ellipse (rows 2, 3). The norm is convex in c_o - q_j, so for fixed headings
the linearised row is an inner approximation: a step feasible for it is collision-free.

geom: (6,) [offset_front m, offset_rear m, a m, b m, e m, margin -]; trajectories (H+1, 4) [x, y, theta, v].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def make_geometry(offsets, semi_axes, ellipse_offset, margin) -> np.ndarray:
    """Pack the collision model into the (6,) array the kernels take."""
    return np.array([offsets[0], offsets[1], semi_axes[0], semi_axes[1], ellipse_offset, margin], dtype=np.float64)


@njit(cache=True, inline="always")
def circle_vs_ellipse(xi, yi, ti, xj, yj, tj, o, geom):
    """Row value h [m] and its gradients w.r.t. (x, y, theta) of the ego i and of the ellipse owner j.

    Returns (h, gi_x, gi_y, gi_theta, gj_x, gj_y, gj_theta); speed does not enter.
    """
    a = geom[2]
    b = geom[3]
    e = geom[4]
    ci = math.cos(ti)
    si = math.sin(ti)
    cj = math.cos(tj)
    sj = math.sin(tj)
    dx = xi + o * ci - xj - e * cj
    dy = yi + o * si - yj - e * sj
    xi_ = cj * dx + sj * dy          # along j's heading
    eta = -sj * dx + cj * dy         # across j's heading
    n = math.sqrt((xi_ / a) ** 2 + (eta / b) ** 2)
    if n > 1e-9:
        g_xi = xi_ / (a * a * n)
        g_eta = eta / (b * b * n)
    else:  # coincident centres: push along j's heading
        g_xi = 1.0 / a
        g_eta = 0.0
    gdx = g_xi * cj - g_eta * sj
    gdy = g_xi * sj + g_eta * cj
    h = a * (n - 1.0 - geom[5])
    gi_t = o * (-si * gdx + ci * gdy)
    gj_t = e * (sj * gdx - cj * gdy) + g_xi * eta - g_eta * xi_
    return h, a * gdx, a * gdy, a * gi_t, -a * gdx, -a * gdy, a * gj_t


@njit(cache=True)
def pair_rows_into(zi, zj, geom, coef_i, coef_j, bound):
    """Linearise the 4 rows of pair (i, j) at steps 1..H.

    zi, zj: (H+1, 4) trajectories. Writes coef_i, coef_j (H, 4, 4) (row gradients w.r.t. each state, speed column 0)
    and bound (H, 4) = -h, so that the linearised rows read coef_i . dz_i + coef_j . dz_j >= bound.
    """
    H = zi.shape[0] - 1
    for k in range(H):
        for r in range(4):
            ego_is_i = r < 2
            o = geom[r % 2]
            if ego_is_i:
                h, a0, a1, a2, b0, b1, b2 = circle_vs_ellipse(zi[k + 1, 0], zi[k + 1, 1], zi[k + 1, 2],
                                                              zj[k + 1, 0], zj[k + 1, 1], zj[k + 1, 2], o, geom)
            else:
                h, b0, b1, b2, a0, a1, a2 = circle_vs_ellipse(zj[k + 1, 0], zj[k + 1, 1], zj[k + 1, 2],
                                                              zi[k + 1, 0], zi[k + 1, 1], zi[k + 1, 2], o, geom)
            coef_i[k, r, 0] = a0
            coef_i[k, r, 1] = a1
            coef_i[k, r, 2] = a2
            coef_i[k, r, 3] = 0.0
            coef_j[k, r, 0] = b0
            coef_j[k, r, 1] = b1
            coef_j[k, r, 2] = b2
            coef_j[k, r, 3] = 0.0
            bound[k, r] = -h


@njit(cache=True)
def pair_min_value(zi, zj, geom):
    """Smallest row value h [m] of pair (i, j) over steps 1..H (negative: violated)."""
    best = np.inf
    for k in range(1, zi.shape[0]):
        for r in range(4):
            o = geom[r % 2]
            if r < 2:
                h = circle_vs_ellipse(zi[k, 0], zi[k, 1], zi[k, 2], zj[k, 0], zj[k, 1], zj[k, 2], o, geom)[0]
            else:
                h = circle_vs_ellipse(zj[k, 0], zj[k, 1], zj[k, 2], zi[k, 0], zi[k, 1], zi[k, 2], o, geom)[0]
            best = min(best, h)
    return best


@njit(cache=True)
def pair_violation(zi, zj, geom):
    """Sum of row violations max(0, -h) [m] of pair (i, j) over steps 1..H (the l1 merit term)."""
    total = 0.0
    for k in range(1, zi.shape[0]):
        for r in range(4):
            o = geom[r % 2]
            if r < 2:
                h = circle_vs_ellipse(zi[k, 0], zi[k, 1], zi[k, 2], zj[k, 0], zj[k, 1], zj[k, 2], o, geom)[0]
            else:
                h = circle_vs_ellipse(zj[k, 0], zj[k, 1], zj[k, 2], zi[k, 0], zi[k, 1], zi[k, 2], o, geom)[0]
            if h < 0.0:
                total -= h
    return total
