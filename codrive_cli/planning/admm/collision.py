"""The authors' collision model and its Gauss-Newton linearisation, plus a braking envelope.

Ego vehicle i is covered by two circles with centres c_o = p_i + o [cos theta_i, sin theta_i], o in `offsets`
(+2.68 m, -0.28 m from the rear axle). The other vehicle j is an ellipse with semi-axes (a, b) = (4.275, 2.375) m
centred at q_j = p_j + e [cos theta_j, sin theta_j] (e: `ellipse_offset`, default wheelbase / 2, the body centre)
and aligned with theta_j. With S = diag(1/a, 1/b) and R_j the rotation into j's frame, the constraint is

    h = a (||S R_j (c_o - q_j)|| - 1 - margin) >= 0

Scaling by a expresses h in metres: moving c_o by |h| metres along the gradient restores the constraint to first
order (||grad|| >= 1 / a), so a violation in these units bounds the position error from above.

Rows. Every pair (i, j) has, per block, four rows: i's two circles against j's ellipse (rows 0, 1) and j's two
circles against i's ellipse (rows 2, 3). Blocks k = 0..H-1 constrain the states at step k + 1.

Braking envelope (our addition), blocks H..H+M-1. The plan is executed for a whole horizon before the next
re-plan (T_e = T_p), so a plan that ends just short of a conflict at speed leaves the next plan no room to brake.
These blocks require that, if both vehicles brake at d_brake from the terminal states, they stay clear: at braking
times tau_m = m T_b / M (T_b the pair's longer stopping time at the linearisation point) each vehicle is moved
forward by s(v, tau) = v tau - d tau^2 / 2 (v^2 / 2d once stopped). The ellipse test would let a braking
vehicle "escape" through the far side of an obstacle it overlaps, so these rows use the separating line of the
terminal states instead: with n the unit normal of the row's ellipse level set at tau = 0 (held fixed, as in
Gauss-Newton), h = n . (c_o(tau) - q(tau)) - (1 + margin) sqrt((a n_lon)^2 + (b n_lat)^2), i.e. the circle
centre must stay beyond the tangent line of the inflated ellipse that faces it. Same-speed followers are not
affected (both shift alike) and a parked vehicle stays put (v = 0).

A vehicle's reach (our addition for human drivers). `reach` (N, 2) holds per vehicle [t_r s, d_r m/s^2]: over the
envelope it may stop as short as braking at d_brake, or reach as far as driving on at its terminal speed for t_r,
then braking at d_r (a driver's perception-reaction time and comfortable deceleration, as the RSS rules bound the
other car). With the normal held fixed, a row is linear in each vehicle's shift, so its worst case over that
interval is an end of it: per row, the ego's shortest stop where moving forward clears the line (n . heading_e >
0) and its longest reach where it closes it, and the other way round for the ellipse's owner. A driver ahead of a
taxi is thus taken to stop short, and one whose path a taxi crosses to come on late. That holds where the terminal
headings cross (more than 30 degrees apart, and from the opposite); along one road, the same way or opposite ways,
each brakes as planned: there a driver's car-following (IDM) is what brakes it for the vehicle ahead, and a fixed
normal would turn the reach of a driver passing a taxi in the next lane into a conflict (measured with the reach
everywhere but behind a leader in its lane: on `city-200-mixed` seeds 0-5, 61-85 % served against 76-84 %, with
up to 250 safety fallbacks and 3 collisions). A cooperative vehicle brakes as planned, [0, d_brake]
(`nominal_reach`): both ends coincide and the rows are the single-profile ones above. T_b is the pair's longest
time to rest, t_r + v / d_r.

Normal at the closest approach (`brake_normal: closest`, Geometry.closest_normals). The terminal normal is
conservative for a vehicle that would brake past another alongside: a car at 10 m/s whose plan ends 5 m short of a
taxi parked at the kerb (3.05 m to the side, 1.25 m of box gap) has the taxi ahead-right at tau = 0, so the normal
points mostly along its path, and braking straight on crosses the tangent line although it never comes within the
ellipse; the planner answered by swerving away from every parked car it passed (up to 1.3 m, at the grip limit). Any
one normal shared by a row's samples certifies a straight braking path past a parked vehicle between the samples too
(the segments between them lie in the same half-plane), so the choice is how conservative it is. When the braking
paths' closest approach (golden section over tau) clears the inflated ellipse, the row takes the normal there: abeam
a parked car it points across the road, and braking past is no conflict. Otherwise it takes the terminal one, which
never points through the obstacle. (The ellipse test at each sample instead let braking vehicles "escape" forward
through obstacles: 1 collision in the first 350 s of `city-1000` on each of two seeds.) The normals are fixed at the
linearisation point, with the braking times (normal_shifts).

The norm is convex in c_o - q_j (and the braking rows are half-planes), so for fixed headings and speeds each
linearised row is an inner approximation.

geom: a `Geometry` record (built by `make_geometry` / `geometry_for`); trajectories (H+1, 4) [x, y, theta, v].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class Geometry(NamedTuple):
    """The collision model the kernels take (the module docstring's symbols)."""

    front_offset: float     # o of the ego's front circle along its heading from the rear axle [m]
    rear_offset: float      # o of its rear circle [m]
    semi_major: float       # a: the other's ellipse along its heading [m]
    semi_minor: float       # b: ... across it [m]
    ellipse_offset: float   # e: the ellipse centre along the other's heading from its rear axle [m]
    margin: float           # required ||S R (c_o - q_j)|| - 1 [-]
    brake_decel: float      # d_brake of the braking envelope [m/s^2]
    brake_samples: int      # M braking times (0: no envelope)
    closest_normals: bool   # the braking rows' normals at the closest approach (False: at the terminal states)


def make_geometry(offsets, semi_axes, ellipse_offset, margin, brake_decel=0.0, brake_samples=0,
                  brake_normal="terminal") -> Geometry:
    """The collision model's record: offsets (front, rear) [m], semi_axes (a, b) [m], ellipse_offset e [m],
    margin [-], the envelope's brake_decel [m/s^2] and brake_samples (off unless both are positive), and its
    brake_normal ("terminal" or "closest")."""
    return Geometry(front_offset=float(offsets[0]), rear_offset=float(offsets[1]), semi_major=float(semi_axes[0]),
                    semi_minor=float(semi_axes[1]), ellipse_offset=float(ellipse_offset), margin=float(margin),
                    brake_decel=float(brake_decel), brake_samples=int(brake_samples) if brake_decel > 0 else 0,
                    closest_normals=brake_normal == "closest")


@njit(cache=True, inline="always")
def circle_offset(geom, r):
    """o of the circle of row r [m]: the front one for rows 0 and 2, the rear one for rows 1 and 3."""
    return geom.front_offset if r % 2 == 0 else geom.rear_offset


@njit(cache=True)
def n_blocks(geom, horizon):
    """Row blocks per pair: H steps plus M braking samples."""
    return horizon + geom.brake_samples


@njit(cache=True, inline="always")
def circle_vs_ellipse(xi, yi, ti, xj, yj, tj, o, e, geom):
    """Row value h [m] of ego circle offset o against the ellipse centred e ahead of j, and its gradients.

    Returns (h, dh/dx_i, dh/dy_i, dh/dtheta_i, dh/do, dh/dx_j, dh/dy_j, dh/dtheta_j, dh/de).
    """
    return circle_vs_ellipse_cs(xi, yi, math.cos(ti), math.sin(ti), xj, yj, math.cos(tj), math.sin(tj), o, e, geom)


@njit(cache=True, inline="always")
def circle_vs_ellipse_cs(xi, yi, ci, si, xj, yj, cj, sj, o, e, geom):
    """circle_vs_ellipse with the headings given by their cosines and sines (ci, si of i's; cj, sj of j's): a
    pair's rows share them, and the trigonometry was most of a row's cost."""
    a = geom.semi_major
    b = geom.semi_minor
    lon, lat, n = _ellipse_frame(xi, yi, ci, si, xj, yj, cj, sj, o, e, geom)
    if n > 1e-9:
        g_lon = lon / (a * a * n)
        g_lat = lat / (b * b * n)
    else:  # coincident centres: push along j's heading
        g_lon = 1.0 / a
        g_lat = 0.0
    gdx = a * (g_lon * cj - g_lat * sj)
    gdy = a * (g_lon * sj + g_lat * cj)
    h = a * (n - 1.0 - geom.margin)
    gi_t = o * (-si * gdx + ci * gdy)
    gi_o = ci * gdx + si * gdy
    gj_t = e * (sj * gdx - cj * gdy) + a * (g_lon * lat - g_lat * lon)
    gj_e = -(cj * gdx + sj * gdy)
    return h, gdx, gdy, gi_t, gi_o, -gdx, -gdy, gj_t, gj_e


@njit(cache=True, inline="always")
def _ellipse_frame(xi, yi, ci, si, xj, yj, cj, sj, o, e, geom):
    """(lon, lat) [m] of ego circle o's centre in the frame of the ellipse centred e ahead of j, and its scaled
    norm ||S R_j (c_o - q_j)|| [-] (circle_vs_ellipse_cs's arguments)."""
    dx = xi + o * ci - xj - e * cj
    dy = yi + o * si - yj - e * sj
    lon = cj * dx + sj * dy          # along j's heading
    lat = -sj * dx + cj * dy         # across j's heading
    return lon, lat, math.sqrt((lon / geom.semi_major) ** 2 + (lat / geom.semi_minor) ** 2)


@njit(cache=True, inline="always")
def ellipse_value(xi, yi, ci, si, xj, yj, cj, sj, o, e, geom):
    """circle_vs_ellipse_cs's row value h [m] alone, by the same operations: the golden sections and the merits
    read no gradient, and without the gradient's divisions a value costs about a fifth less."""
    return geom.semi_major * (_ellipse_frame(xi, yi, ci, si, xj, yj, cj, sj, o, e, geom)[2] - 1.0 - geom.margin)


@njit(cache=True, inline="always")
def _braking(v, tau, decel):
    """Distance [m] covered braking from speed v for time tau at decel, and its derivative w.r.t. v."""
    if v <= 0.0:
        return 0.0, 0.0
    if v > decel * tau:
        return v * tau - 0.5 * decel * tau * tau, tau
    return 0.5 * v * v / decel, v / decel


@njit(cache=True, inline="always")
def _reaching(v, tau, reaction, decel):
    """Distance [m] covered in tau [s] driving on at speed v for `reaction` [s], then braking at decel, and its
    derivative w.r.t. v (the module docstring's longest reach)."""
    if v <= 0.0:
        return 0.0, 0.0
    if tau <= reaction:
        return v * tau, tau
    s, ds = _braking(v, tau - reaction, decel)
    return v * reaction + s, reaction + ds


def nominal_reach(n: int, geom) -> np.ndarray:
    """(n, 2) [t_r s, d_r m/s^2] of vehicles that brake as planned: no reaction, the envelope's deceleration."""
    out = np.zeros((n, 2))
    out[:, 1] = geom.brake_decel
    return out


@njit(cache=True, inline="always")
def nominal(geom):
    """(2,) the reach of one vehicle that brakes as planned (nominal_reach)."""
    return np.array([0.0, geom.brake_decel])


@njit(cache=True, inline="always")
def reach_distance(v, reach):
    """The longest distance [m] a vehicle at speed v [m/s] covers before rest under its reach [t_r, d_r]."""
    v = max(v, 0.0)
    return v * reach[0] + 0.5 * v * v / reach[1]


@njit(cache=True, inline="always")
def _row(zi, zj, r, ci, si, cj, sj, geom):
    """Step row r of pair (i, j) at states zi, zj (4,) with headings' cosines and sines ci, si, cj, sj: (h,
    gradient w.r.t. zi (4), gradient w.r.t. zj (4))."""
    e = geom.ellipse_offset
    o = circle_offset(geom, r)
    if r < 2:  # ego i, ellipse j
        h, a0, a1, a2, _, b0, b1, b2, _ = circle_vs_ellipse_cs(zi[0], zi[1], ci, si, zj[0], zj[1], cj, sj, o, e, geom)
    else:
        h, b0, b1, b2, _, a0, a1, a2, _ = circle_vs_ellipse_cs(zj[0], zj[1], cj, sj, zi[0], zi[1], ci, si, o, e, geom)
    return h, a0, a1, a2, 0.0, b0, b1, b2, 0.0


@njit(cache=True, inline="always")
def _row_value(zi, zj, r, ci, si, cj, sj, geom):
    """_row's value h [m] alone (ellipse_value)."""
    e = geom.ellipse_offset
    o = circle_offset(geom, r)
    if r < 2:
        return ellipse_value(zi[0], zi[1], ci, si, zj[0], zj[1], cj, sj, o, e, geom)
    return ellipse_value(zj[0], zj[1], cj, sj, zi[0], zi[1], ci, si, o, e, geom)


@njit(cache=True)
def stopping_time(zi, zj, geom, ri=None, rj=None):
    """T_b [s]: the pair's longest time to rest from its terminal speeds under the reaches ri, rj [t_r, d_r] (both
    or neither: default as planned; 0 without an envelope)."""
    if ri is None:
        return _stopping_time(zi, zj, geom, nominal(geom), nominal(geom))
    return _stopping_time(zi, zj, geom, ri, rj)


@njit(cache=True, inline="always")
def _stopping_time(zi, zj, geom, ri, rj):
    if geom.brake_samples <= 0:
        return 0.0
    H = zi.shape[0] - 1
    return max(ri[0] + max(zi[H, 3], 0.0) / ri[1], rj[0] + max(zj[H, 3], 0.0) / rj[1])


@njit(cache=True, inline="always")
def _separating_normal(ze, zo, ce, sne, co, sno, o, ne, no, geom):
    """The separating line of ego circle o (ego ze) against the owner's ellipse (zo), headings' cosines and sines
    ce, sne (ego) and co, sno (owner) given: the ellipse level-set unit normal (nx, ny) of the configuration with
    the ego moved ne and the owner no forward (0, 0: the terminal one; normal_shifts), and the inflated ellipse's
    support along it [m]. A row's braking samples share it (it is held fixed, as in Gauss-Newton)."""
    a = geom.semi_major
    b = geom.semi_minor
    g = circle_vs_ellipse_cs(ze[0], ze[1], ce, sne, zo[0], zo[1], co, sno, o + ne, geom.ellipse_offset + no, geom)
    norm = math.sqrt(g[1] * g[1] + g[2] * g[2])
    nx, ny = (g[1] / norm, g[2] / norm) if norm > 1e-12 else (co, sno)
    n_lon = co * nx + sno * ny
    n_lat = -sno * nx + co * ny
    support = (1.0 + geom.margin) * math.sqrt((a * n_lon) ** 2 + (b * n_lat) ** 2)
    return nx, ny, support


@njit(cache=True, inline="always")
def _separating_row(ze, zo, ce, sne, co, sno, o, se, dse, so, dso, nx, ny, support, geom):
    """Braking row of ego circle o (ego ze moved se forward) against the owner's ellipse (zo moved so forward),
    on the separating line (nx, ny, support) of `_separating_normal`. Returns (h, gradient w.r.t. ze (4),
    gradient w.r.t. zo (4)) with the normal held fixed."""
    oe = o + se
    oo = geom.ellipse_offset + so
    dx = ze[0] + oe * ce - zo[0] - oo * co
    dy = ze[1] + oe * sne - zo[1] - oo * sno
    h = nx * dx + ny * dy - support
    ge_t = oe * (-sne * nx + ce * ny)
    ge_v = dse * (ce * nx + sne * ny)
    go_t = -oo * (-sno * nx + co * ny)
    go_v = -dso * (co * nx + sno * ny)
    return h, nx, ny, ge_t, ge_v, -nx, -ny, go_t, go_v


CLOSEST_ITERATIONS = 30  # golden-section steps for the closest approach of a braking path (t_stop / 1e6)


@njit(cache=True, inline="always")
def _braked_row(ze, zo, ce, sne, co, sno, o, tau, geom):
    """Step-row value h [m] of ego circle o against the owner's ellipse once both braked for tau [s] (straight
    ahead: the headings' cosines and sines ce, sne, co, sno stay), and the distances [m] they moved."""
    se = _braking(ze[3], tau, geom.brake_decel)[0]
    so = _braking(zo[3], tau, geom.brake_decel)[0]
    h = ellipse_value(ze[0], ze[1], ce, sne, zo[0], zo[1], co, sno, o + se, geom.ellipse_offset + so, geom)
    return h, se, so


@njit(cache=True)
def normal_shifts(zi, zj, geom, t_stop):
    """(4, 2) [ego, owner] distances [m] moved forward in the configuration whose ellipse normal each braking row
    r takes (ego i for rows 0, 1, ego j for rows 2, 3): (0, 0), the terminal one; with closest-approach normals
    (geom.closest_normals) the closest approach of the braking paths to the ellipse (golden section over
    [0, t_stop]), where it clears the ellipse."""
    out = np.zeros((4, 2))
    if not geom.closest_normals or geom.brake_samples <= 0 or t_stop <= 0.0:
        return out
    H = zi.shape[0] - 1
    ratio = 0.5 * (math.sqrt(5.0) - 1.0)
    ci, si, cj, sj = math.cos(zi[H, 2]), math.sin(zi[H, 2]), math.cos(zj[H, 2]), math.sin(zj[H, 2])
    for r in range(4):
        if r < 2:
            ze, zo, ce, sne, co, sno = zi[H], zj[H], ci, si, cj, sj
        else:
            ze, zo, ce, sne, co, sno = zj[H], zi[H], cj, sj, ci, si
        o = circle_offset(geom, r)
        lo, hi = 0.0, t_stop
        for _ in range(CLOSEST_ITERATIONS):
            a = hi - ratio * (hi - lo)
            b = lo + ratio * (hi - lo)
            if (_braked_row(ze, zo, ce, sne, co, sno, o, a, geom)[0]
                    < _braked_row(ze, zo, ce, sne, co, sno, o, b, geom)[0]):
                hi = b
            else:
                lo = a
        best, se, so = _braked_row(ze, zo, ce, sne, co, sno, o, 0.5 * (lo + hi), geom)
        for tau in (0.0, t_stop):          # the closest approach may be at either end
            h, e0, e1 = _braked_row(ze, zo, ce, sne, co, sno, o, tau, geom)
            if h < best:
                best, se, so = h, e0, e1
        if best > 0.0:
            out[r, 0] = se
            out[r, 1] = so
    return out


@njit(cache=True, inline="always")
def _step_trig(zi, zj, k):
    """Cosines and sines of both headings at step k: (ci, si, cj, sj)."""
    return math.cos(zi[k, 2]), math.sin(zi[k, 2]), math.cos(zj[k, 2]), math.sin(zj[k, 2])


@njit(cache=True, inline="always")
def _separating_normals(zi, zj, geom, shifts, trig):
    """(4, 3) [nx, ny, support] of the four braking rows (`_separating_normal`) at the terminal states, whose
    headings' trig (ci, si, cj, sj) is given."""
    H = zi.shape[0] - 1
    ci, si, cj, sj = trig
    out = np.empty((4, 3))
    for r in range(4):
        o = circle_offset(geom, r)
        if r < 2:
            out[r, 0], out[r, 1], out[r, 2] = _separating_normal(zi[H], zj[H], ci, si, cj, sj, o, shifts[r, 0],
                                                                 shifts[r, 1], geom)
        else:
            out[r, 0], out[r, 1], out[r, 2] = _separating_normal(zj[H], zi[H], cj, sj, ci, si, o, shifts[r, 0],
                                                                 shifts[r, 1], geom)
    return out


CROSSING_COS = 0.866  # terminal headings within 30 degrees of each other or of the opposite run along one road


@njit(cache=True, inline="always")
def _pair_reaches(geom, ri, rj, trig):
    """The reaches the pair's braking rows take: their own where the terminal headings (trig: ci, si, cj, sj)
    cross, as planned where they run along one road, the same way or opposite ways (module docstring)."""
    ci, si, cj, sj = trig
    if abs(ci * cj + si * sj) > CROSSING_COS:
        return nominal(geom), nominal(geom)
    return ri, rj


@njit(cache=True, inline="always")
def _shift(v, tau, decel, reach, longest):
    """A vehicle's shift [m] at braking time tau and its derivative w.r.t. v: its shortest stop (braking at decel)
    or its longest reach (`_reaching` under reach [t_r, d_r])."""
    if longest:
        return _reaching(v, tau, reach[0], reach[1])
    return _braking(v, tau, decel)


@njit(cache=True, inline="always")
def _braking_row(zi, zj, k, r, H, geom, t_stop, trig, normals, ri, rj):
    """Braking row r of block k >= H: (h, gradient w.r.t. zi (4 values), gradient w.r.t. zj (4 values)), each
    vehicle at the end of its reach interval that is worse for the row (module docstring)."""
    decel = geom.brake_decel
    tau = (k - H + 1) * t_stop / geom.brake_samples
    o = circle_offset(geom, r)
    ci, si, cj, sj = trig
    nx, ny, support = normals[r, 0], normals[r, 1], normals[r, 2]
    along_i = nx * ci + ny * si > 0.0   # i moving forward clears the line (i is the ego of rows 0, 1)
    along_j = nx * cj + ny * sj > 0.0
    if r < 2:
        si_, dsi = _shift(zi[H, 3], tau, decel, ri, not along_i)
        sj_, dsj = _shift(zj[H, 3], tau, decel, rj, along_j)
        return _separating_row(zi[H], zj[H], ci, si, cj, sj, o, si_, dsi, sj_, dsj, nx, ny, support, geom)
    si_, dsi = _shift(zi[H, 3], tau, decel, ri, along_i)
    sj_, dsj = _shift(zj[H, 3], tau, decel, rj, not along_j)
    h, b0, b1, b2, b3, a0, a1, a2, a3 = _separating_row(zj[H], zi[H], cj, sj, ci, si, o, sj_, dsj, si_, dsi, nx, ny,
                                                        support, geom)
    return h, a0, a1, a2, a3, b0, b1, b2, b3


@njit(cache=True)
def pair_rows_into(zi, zj, geom, coef_i, coef_j, bound, ri=None, rj=None):
    """Linearise every row of pair (i, j) (braking times and separating normals from the linearisation point,
    then held fixed).

    zi, zj: (H+1, 4) trajectories; ri, rj: their reaches [t_r s, d_r m/s^2] (module docstring; both or neither:
    default as planned). Writes coef_i, coef_j (H+M, 4, 4) (row gradients w.r.t. the state of the
    block's step, min(k + 1, H)) and bound (H+M, 4) = -h, so that the linearised rows read
    coef_i . dz_i + coef_j . dz_j >= bound.
    """
    if ri is None:
        _pair_rows_into(zi, zj, geom, nominal(geom), nominal(geom), coef_i, coef_j, bound)
    else:
        _pair_rows_into(zi, zj, geom, ri, rj, coef_i, coef_j, bound)


@njit(cache=True)
def _pair_rows_into(zi, zj, geom, ri, rj, coef_i, coef_j, bound):
    pair_rows_with(zi, zj, geom, ri, rj, pair_shifts(zi, zj, geom, ri, rj), coef_i, coef_j, bound)


@njit(cache=True)
def pair_shifts(zi, zj, geom, ri, rj):
    """(4, 2) the normals' shifts (normal_shifts) of pair (i, j) under reaches ri, rj, at the pair's braking time:
    what pair_values and pair_rows_into take from the terminal states (H, 4) alone, and the golden sections that
    find them were two thirds of those kernels' work; pair_values_with and pair_rows_with take them given."""
    ri, rj = _pair_reaches(geom, ri, rj, _step_trig(zi, zj, zi.shape[0] - 1))
    return normal_shifts(zi, zj, geom, _stopping_time(zi, zj, geom, ri, rj))


@njit(cache=True)
def pair_rows_with(zi, zj, geom, ri, rj, shifts, coef_i, coef_j, bound):
    """pair_rows_into with the pair's shifts (4, 2) given (pair_shifts of the same zi, zj, ri, rj)."""
    ri, rj = _pair_reaches(geom, ri, rj, _step_trig(zi, zj, zi.shape[0] - 1))
    t_stop = _stopping_time(zi, zj, geom, ri, rj)
    _rows_at_braking_time(zi, zj, geom, t_stop, shifts, coef_i, coef_j, bound, ri, rj)


@njit(cache=True, inline="always")
def _store_row(row, k, r, coef_i, coef_j, bound):
    h, a0, a1, a2, a3, b0, b1, b2, b3 = row
    coef_i[k, r, 0] = a0
    coef_i[k, r, 1] = a1
    coef_i[k, r, 2] = a2
    coef_i[k, r, 3] = a3
    coef_j[k, r, 0] = b0
    coef_j[k, r, 1] = b1
    coef_j[k, r, 2] = b2
    coef_j[k, r, 3] = b3
    bound[k, r] = -h


@njit(cache=True)
def rows_at_braking_time(zi, zj, geom, t_stop, shifts, coef_i, coef_j, bound, ri=None, rj=None):
    """pair_rows_into with the braking times tau_m = m t_stop / M and the normals' shifts (4, 2) given."""
    if ri is None:
        _rows_at_braking_time(zi, zj, geom, t_stop, shifts, coef_i, coef_j, bound, nominal(geom), nominal(geom))
    else:
        _rows_at_braking_time(zi, zj, geom, t_stop, shifts, coef_i, coef_j, bound, ri, rj)


@njit(cache=True)
def _rows_at_braking_time(zi, zj, geom, t_stop, shifts, coef_i, coef_j, bound, ri, rj):
    H = zi.shape[0] - 1
    for k in range(min(H, coef_i.shape[0])):
        ci, si, cj, sj = _step_trig(zi, zj, k + 1)
        for r in range(4):
            _store_row(_row(zi[k + 1], zj[k + 1], r, ci, si, cj, sj, geom), k, r, coef_i, coef_j, bound)
    if coef_i.shape[0] > H:
        trig = _step_trig(zi, zj, H)
        normals = _separating_normals(zi, zj, geom, shifts, trig)
        ri, rj = _pair_reaches(geom, ri, rj, trig)
        for k in range(H, coef_i.shape[0]):
            for r in range(4):
                _store_row(_braking_row(zi, zj, k, r, H, geom, t_stop, trig, normals, ri, rj), k, r, coef_i, coef_j,
                           bound)


@njit(cache=True)
def pair_values(zi, zj, geom, ri=None, rj=None):
    """(smallest row value h [m], sum of violations max(0, -h) [m]) of pair (i, j) over all blocks; ri, rj: their
    reaches [t_r s, d_r m/s^2] (both or neither: default as planned)."""
    if ri is None:
        return _pair_values(zi, zj, geom, nominal(geom), nominal(geom))
    return _pair_values(zi, zj, geom, ri, rj)


@njit(cache=True)
def _pair_values(zi, zj, geom, ri, rj):
    if geom.brake_samples > 0:
        return pair_values_with(zi, zj, geom, ri, rj, pair_shifts(zi, zj, geom, ri, rj))
    return pair_values_with(zi, zj, geom, ri, rj, np.zeros((4, 2)))


@njit(cache=True)
def pair_values_with(zi, zj, geom, ri, rj, shifts):
    """pair_values with the pair's shifts (4, 2) given (pair_shifts of the same zi, zj, ri, rj; unread without a
    braking envelope)."""
    H = zi.shape[0] - 1
    best = np.inf
    total = 0.0
    for k in range(H):
        ci, si, cj, sj = _step_trig(zi, zj, k + 1)
        for r in range(4):
            h = _row_value(zi[k + 1], zj[k + 1], r, ci, si, cj, sj, geom)
            best = min(best, h)
            if h < 0.0:
                total -= h
    if geom.brake_samples > 0:
        trig = _step_trig(zi, zj, H)
        ri, rj = _pair_reaches(geom, ri, rj, trig)
        t_stop = _stopping_time(zi, zj, geom, ri, rj)
        normals = _separating_normals(zi, zj, geom, shifts, trig)
        for k in range(H, H + geom.brake_samples):
            for r in range(4):
                h = _braking_row(zi, zj, k, r, H, geom, t_stop, trig, normals, ri, rj)[0]
                best = min(best, h)
                if h < 0.0:
                    total -= h
    return best, total


def geometry_for(options, wheelbase: float):
    """The collision geometry a planner's `collision` options section describes (options.Collision)."""
    o = options
    offset = o.ellipse_offset if o.ellipse_offset is not None else 0.5 * wheelbase
    return make_geometry(o.circle_offsets, o.ellipse_semi_axes, offset, o.safety_margin, o.brake_decel, o.brake_samples,
                         o.brake_normal)
