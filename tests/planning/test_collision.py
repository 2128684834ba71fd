"""The collision rows: closed-form values, gradients, and the inner-approximation property of the linearisation."""

import numpy as np
import pytest

from codrive_cli.planning.admm.collision import (_braking, circle_vs_ellipse, make_geometry, normal_shifts,
                                            pair_rows_into, pair_values, rows_at_braking_time, stopping_time)

A_LONG, B_LAT, MARGIN = 4.275, 2.375, 0.1
GEOM = make_geometry((2.68, -0.28), (A_LONG, B_LAT), 1.4, MARGIN)
BRAKING = make_geometry((2.68, -0.28), (A_LONG, B_LAT), 1.4, MARGIN, brake_decel=4.0, brake_samples=5)
PER_SAMPLE = make_geometry((2.68, -0.28), (A_LONG, B_LAT), 1.4, MARGIN, brake_decel=4.0, brake_samples=5,
                           brake_normal="closest")


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.0])
def test_circle_on_the_ellipse_boundary_violates_by_the_margin(heading):
    """A circle centre exactly on j's ellipse (no inflation) has h = -a * margin, ahead or beside."""
    c, s = np.cos(heading), np.sin(heading)
    centre = np.array([1.4 * c, 1.4 * s])  # j's ellipse centre, j's rear axle at the origin
    for lon, lat in ((A_LONG, 0.0), (0.0, B_LAT), (-A_LONG, 0.0)):
        p = centre + lon * np.array([c, s]) + lat * np.array([-s, c])
        h = circle_vs_ellipse(p[0], p[1], 0.3, 0.0, 0.0, heading, 0.0, 1.4, GEOM)[0]
        assert h == pytest.approx(-A_LONG * MARGIN, abs=1e-12)


def test_gradients_match_central_differences():
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(20):
        z = rng.uniform([-8, -8, -3, 0, -8, -8, -3, 0, -1, 0], [8, 8, 3, 12, 8, 8, 3, 12, 3, 2])
        args = lambda v: (v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], GEOM)  # noqa: E731
        out = circle_vs_ellipse(*args(z))
        grads = [out[1], out[2], out[3], out[5], out[6], out[7], out[4], out[8]]
        for g, idx in zip(grads, [0, 1, 2, 4, 5, 6, 8, 9]):
            e = np.zeros(10)
            e[idx] = eps
            fd = (circle_vs_ellipse(*args(z + e))[0] - circle_vs_ellipse(*args(z - e))[0]) / (2 * eps)
            assert g == pytest.approx(fd, abs=1e-6)


def _trajectories(rng, H=6):
    zi = np.cumsum(rng.normal(0, 1, (H + 1, 4)), axis=0) + np.array([0, 0, 0, 8.0])
    zj = zi + rng.normal(0, 3, (H + 1, 4)) + np.array([3.0, 4.0, 1.0, 0.0])
    zi[:, 3] = np.abs(zi[:, 3])
    zj[:, 3] = np.abs(zj[:, 3])
    return zi, zj


@pytest.mark.parametrize("geom", [GEOM, BRAKING, PER_SAMPLE])
def test_row_gradients_match_differences(geom):
    """Step rows: the exact gradient. Braking rows: exact in the speeds (braking times fixed); their separating
    normal is frozen (Gauss-Newton), so in positions the two sides' gradients are opposite unit vectors."""
    rng = np.random.default_rng(4)
    H = 6
    nb = H + geom.brake_samples
    eps = 1e-6
    for _ in range(5):
        zi, zj = _trajectories(rng, H)
        t_stop = stopping_time(zi, zj, geom)
        shifts = normal_shifts(zi, zj, geom, t_stop)
        ci, cj, beta = np.empty((nb, 4, 4)), np.empty((nb, 4, 4)), np.empty((nb, 4))
        pair_rows_into(zi, zj, geom, ci, cj, beta)
        scratch = np.empty((nb, 4, 4))
        for k in range(nb):
            step = min(k + 1, H)
            for side, coef in ((0, ci), (1, cj)):
                for c in range(4) if k < H else (3,):
                    bounds = []
                    for sign in (1, -1):
                        z = [zi.copy(), zj.copy()]
                        z[side][step, c] += sign * eps
                        b = np.empty((nb, 4))
                        rows_at_braking_time(z[0], z[1], geom, t_stop, shifts, scratch, scratch.copy(), b)
                        bounds.append(b[k])
                    np.testing.assert_allclose(coef[k, :, c], -(bounds[0] - bounds[1]) / (2 * eps), atol=1e-5)
            if k >= H:
                np.testing.assert_allclose(ci[k, :, :2], -cj[k, :, :2], atol=1e-12)
                np.testing.assert_allclose(np.hypot(ci[k, :, 0], ci[k, :, 1]), 1.0, atol=1e-12)


@pytest.mark.parametrize("geom", [BRAKING, PER_SAMPLE])
def test_braking_rows_stop_a_follower_behind_a_parked_vehicle(geom):
    """Behind a parked car: the braking rows are violated when the stopping distance reaches the car, and
    lowering the terminal speed is what helps (no escape through the obstacle)."""
    H = 2
    zi = np.array([[0.0, 0, 0, 10], [1.0, 0, 0, 10], [2.0, 0, 0, 10]])
    zj = np.array([[14.0, 0, 0, 0]] * 3)  # parked 12 m ahead of i's terminal rear axle
    nb = H + geom.brake_samples
    ci, cj, beta = np.empty((nb, 4, 4)), np.empty((nb, 4, 4)), np.empty((nb, 4))
    pair_rows_into(zi, zj, geom, ci, cj, beta)
    assert np.all(beta[:H] < 0)       # the steps themselves are clear
    assert beta[H:].max() > 0         # braking from 10 m/s at 4 m/s^2 takes 12.5 m: too far
    violated = beta[H:] > 0
    assert np.all(ci[H:, :, 3][violated] < 0)  # slower is safer, for every violated braking row
    h, _ = pair_values(np.array([[0.0, 0, 0, 10], [1.0, 0, 0, 10], [2.0, 0, 0, 4.0]]), zj, geom)
    assert h > 0                      # from 4 m/s the car stops in 2 m: clear


def test_per_sample_braking_rows_let_a_car_brake_past_one_parked_alongside():
    """A car at 10 m/s whose plan ends 5 m short of a car parked 3.05 m to its side (1.25 m of box gap) would
    brake past it clear of its ellipse: per-sample normals see that; the terminal normal flags it."""
    H = 2
    zi = np.array([[31.0, 0, 0, 10], [33.0, 0, 0, 10], [35.0, 0, 0, 10]])
    zj = np.array([[40.0, -3.05, 0, 0]] * 3)
    wide = make_geometry((2.68, -0.28), (A_LONG, B_LAT), 1.4, 0.2, brake_decel=4.0, brake_samples=5)
    sample = make_geometry((2.68, -0.28), (A_LONG, B_LAT), 1.4, 0.2, brake_decel=4.0, brake_samples=5,
                           brake_normal="closest")
    assert pair_values(zi, zj, wide)[0] < -1.0
    assert pair_values(zi, zj, sample)[0] > 0.0


@pytest.mark.parametrize("geom", [BRAKING, PER_SAMPLE])
def test_clear_braking_rows_certify_braking_past_a_parked_vehicle(geom):
    """Every row >= 0 with a parked vehicle j: i braking straight on from its terminal state stays outside j's
    inflated ellipse at every time, not only at the samples (brute force over sampled configurations)."""
    rng = np.random.default_rng(6)
    H, certified = 1, 0
    nb = H + geom.brake_samples
    for _ in range(3000):
        zi, zj = _trajectories(rng, H)
        zj[:, 3] = 0.0
        zj[1] = zj[0]
        t_stop = stopping_time(zi, zj, geom)
        ci, cj, beta = np.empty((nb, 4, 4)), np.empty((nb, 4, 4)), np.empty((nb, 4))
        pair_rows_into(zi, zj, geom, ci, cj, beta)
        if beta.max() > 0:               # the step rows hold the terminal state outside, the braking rows the rest
            continue
        certified += 1
        for tau in np.linspace(0.0, t_stop, 200):
            s = [_braking(v, tau, geom.brake_decel)[0] for v in (zi[H, 3], zj[H, 3])]
            for ego, other, se, so in ((zi, zj, s[0], s[1]), (zj, zi, s[1], s[0])):
                for o in (geom.front_offset, geom.rear_offset):
                    assert circle_vs_ellipse(*ego[H, :3], *other[H, :3], o + se, 1.4 + so, geom)[0] >= -1e-9
    assert certified > 300


def test_linearised_row_is_an_inner_approximation_for_translations():
    """||.|| is convex in the centre difference: moving positions only, h(z + d) >= h(z) + grad . d."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        zi, zj = _trajectories(rng, 1)
        ci, cj, beta = np.empty((1, 4, 4)), np.empty((1, 4, 4)), np.empty((1, 4))
        pair_rows_into(zi, zj, GEOM, ci, cj, beta)
        d = rng.normal(0, 2, (2, 4)) * np.array([1, 1, 0, 0])
        zi2, zj2 = zi.copy(), zj.copy()
        zi2[1] += d[0]
        zj2[1] += d[1]
        ci2, cj2, beta2 = np.empty((1, 4, 4)), np.empty((1, 4, 4)), np.empty((1, 4))
        pair_rows_into(zi2, zj2, GEOM, ci2, cj2, beta2)
        linear = -beta[0] + ci[0] @ d[0] + cj[0] @ d[1]
        assert np.all(-beta2[0] >= linear - 1e-9)


def test_pair_values_report_the_worst_row_and_total_violation():
    zi = np.array([[0.0, 0, 0, 0], [0.0, 0, 0, 0]])
    zj = np.array([[30.0, 0, np.pi, 0], [30.0, 0, np.pi, 0]])
    h, viol = pair_values(zi, zj, GEOM)
    assert h > 0 and viol == 0.0
    zj[1, 0] = 5.0  # j's body centre 3.6 m from the origin: deep overlap
    h, viol = pair_values(zi, zj, GEOM)
    assert h < -3.0 and viol > -h


def test_default_margin_covers_every_oriented_box_overlap():
    """With the default margin, two 4.7 m x 1.8 m boxes (centred wheelbase / 2 ahead of the rear axle) that
    overlap always violate a row; the authors' 0.1 misses oblique overlaps (found by the same sampling)."""
    from codrive_cli.metrics.boxes import pair_geometry
    from codrive_cli.planning.options import Collision

    rng = np.random.default_rng(7)
    poses = np.column_stack([rng.uniform(-7, 7, 40000), rng.uniform(-5, 5, 40000), rng.uniform(-np.pi, np.pi, 40000)])

    def worst_overlapping_row(margin):
        geom = make_geometry((2.68, -0.28), (A_LONG, B_LAT), 1.4, margin)
        worst = -np.inf
        for x, y, th in poses:
            pair = np.array([[0.0, 0.0, 0.0, 0.0], [x, y, th, 0.0]])
            if len(pair_geometry(pair, 4.7, 1.8, 1.4).overlaps):
                worst = max(worst, pair_values(pair[[0, 0]], pair[[1, 1]], geom)[0])
        return worst

    assert worst_overlapping_row(Collision().safety_margin) < -0.1
    assert worst_overlapping_row(0.1) > 0


# ---- a human driver's reach ---------------------------------------------------------------------------------

DRIVER = np.array([1.0, 2.0])   # reacts after 1 s, then brakes at 2 m/s^2


def _standing(x, y, heading, H=2):
    return np.array([[x, y, heading, 0.0]] * (H + 1))


def _driving(x, y, heading, v, H=2, dt=0.5):
    """Straight on at v [m/s] over H steps of dt, ending at (x, y)."""
    c, s = np.cos(heading), np.sin(heading)
    return np.array([[x - (H - k) * dt * v * c, y - (H - k) * dt * v * s, heading, v] for k in range(H + 1)])


def test_the_nominal_reach_gives_the_single_profile_rows():
    rng = np.random.default_rng(7)
    nominal = np.array([0.0, PER_SAMPLE.brake_decel])
    for _ in range(20):
        zi, zj = _trajectories(rng)
        assert pair_values(zi, zj, PER_SAMPLE, nominal, nominal) == pair_values(zi, zj, PER_SAMPLE)


def test_a_taxi_standing_across_a_drivers_path_must_clear_its_reach_not_only_its_stop():
    """A driver at 5 m/s whose prediction ends 14 m short of a taxi standing across its lane stops in 3.1 m at
    4 m/s^2, but after 1 s of reaction at 2 m/s^2 it covers 11.25 m: into the taxi."""
    taxi = _standing(0.0, 0.0, 0.0)
    human = _driving(0.0, -14.0, np.pi / 2, 5.0)
    cooperative = np.array([0.0, BRAKING.brake_decel])
    assert pair_values(taxi, human, BRAKING)[0] > 0.0
    assert pair_values(taxi, human, BRAKING, cooperative, DRIVER)[0] < 0.0
    assert pair_values(human, taxi, BRAKING, DRIVER, cooperative)[0] < 0.0     # either order
    assert pair_values(taxi, _driving(0.0, -25.0, np.pi / 2, 5.0), BRAKING, cooperative, DRIVER)[0] > 0.0


def test_along_one_road_a_driver_brakes_as_planned():
    """Behind a taxi standing in its lane, or passing one in the next lane, the reach is not the driver's: its
    car-following brakes it, and the rows are the single-profile ones."""
    cooperative = np.array([0.0, PER_SAMPLE.brake_decel])
    for taxi in (_standing(0.0, 0.0, np.pi / 2), _standing(3.5, 0.0, -np.pi / 2)):
        human = _driving(0.0, -14.0, np.pi / 2, 5.0)
        assert pair_values(taxi, human, PER_SAMPLE, cooperative, DRIVER) == pair_values(taxi, human, PER_SAMPLE)


def test_reach_rows_gradients_in_the_speeds_match_differences():
    """The braking rows' speed derivatives with a driver's reach, both ends of its interval."""
    rng = np.random.default_rng(11)
    H, eps = 4, 1e-6
    nb = H + BRAKING.brake_samples
    cooperative = np.array([0.0, BRAKING.brake_decel])
    for _ in range(10):
        zi, zj = _trajectories(rng, H)
        t_stop = stopping_time(zi, zj, BRAKING, cooperative, DRIVER)
        shifts = normal_shifts(zi, zj, BRAKING, t_stop)
        ci, cj, beta = np.empty((nb, 4, 4)), np.empty((nb, 4, 4)), np.empty((nb, 4))
        rows_at_braking_time(zi, zj, BRAKING, t_stop, shifts, ci, cj, beta, cooperative, DRIVER)
        for side, coef in ((0, ci), (1, cj)):
            bounds = []
            for sign in (1, -1):
                z = [zi.copy(), zj.copy()]
                z[side][H, 3] += sign * eps
                b = np.empty((nb, 4))
                scratch = np.empty((nb, 4, 4))
                rows_at_braking_time(z[0], z[1], BRAKING, t_stop, shifts, scratch, scratch.copy(), b, cooperative,
                                     DRIVER)
                bounds.append(b[H:])
            np.testing.assert_allclose(coef[H:, :, 3], -(bounds[0] - bounds[1]) / (2 * eps), atol=1e-5)


def test_row_values_alone_are_the_rows_values_bit_for_bit():
    """ellipse_value and _row_value (the merits' and golden sections' values, without the gradients) against
    circle_vs_ellipse_cs and _row, on random configurations, coincident centres included."""
    from codrive_cli.planning.admm.collision import _row, _row_value, circle_vs_ellipse_cs, ellipse_value

    rng = np.random.default_rng(3)
    for _ in range(2000):
        zi, zj = np.r_[rng.uniform(-12, 12, 2), rng.uniform(-4, 4), 0.0], np.r_[rng.uniform(-12, 12, 2), 0.0, 0.0]
        zj[2] = rng.uniform(-4, 4) if rng.random() < 0.9 else zi[2]
        if rng.random() < 0.05:
            zj[:2] = zi[:2]
        ci, si, cj, sj = np.cos(zi[2]), np.sin(zi[2]), np.cos(zj[2]), np.sin(zj[2])
        o, e = rng.uniform(-1, 4, 2)
        assert (ellipse_value(zi[0], zi[1], ci, si, zj[0], zj[1], cj, sj, o, e, GEOM)
                == circle_vs_ellipse_cs(zi[0], zi[1], ci, si, zj[0], zj[1], cj, sj, o, e, GEOM)[0])
        for r in range(4):
            assert _row_value(zi, zj, r, ci, si, cj, sj, GEOM) == _row(zi, zj, r, ci, si, cj, sj, GEOM)[0]
