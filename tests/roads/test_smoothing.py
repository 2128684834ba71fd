"""The polyline kernels of roads/smoothing.py against the NumPy / SciPy code they replace: equal to the last bit."""

import math

import numpy as np
import pytest
from scipy.signal import savgol_coeffs, savgol_filter

from codrive_cli.roads import make_route
from codrive_cli.roads.smoothing import (arc_length, densify, drop_duplicates, gradient, savgol_design, savgol_interp,
                                         unwrap)


def _reference_densify(points, step_m):
    seg = np.diff(points, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    pieces = np.maximum(1, np.ceil(seg_len / step_m - 1e-9).astype(np.int64))
    if np.all(pieces == 1):
        return points
    seg_of = np.repeat(np.arange(len(pieces)), pieces)
    k = np.arange(len(seg_of)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    t = ((k + 1) / pieces[seg_of])[:, None]
    return np.vstack((points[:1], points[seg_of] + t * seg[seg_of]))


def _reference_make_route(points, step_m, window, order):
    """make_route as NumPy and scipy.signal.savgol_filter compute it: (xy, heading, s)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    keep = np.ones(pts.shape[0], dtype=bool)
    keep[1:] = np.hypot(*np.diff(pts, axis=0).T) > 1e-9
    pts = _reference_densify(pts[keep], step_m)
    m = pts.shape[0]
    win = min(window, m - 1)
    if win % 2 == 0:
        win -= 1
    poly = min(order, win - 1)
    if win >= 3 and poly >= 1:
        smooth = savgol_filter(pts, win, poly, axis=0)
        smooth[0], smooth[-1] = pts[0], pts[-1]
        pts = _reference_densify(smooth, step_m)
    seg = np.diff(pts, axis=0)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))))
    if pts.shape[0] == 1:
        return pts, np.zeros(1), s
    heading = np.unwrap(np.arctan2(np.gradient(pts[:, 1]), np.gradient(pts[:, 0])))
    heading -= 2 * math.pi * round(heading[0] / (2 * math.pi))
    return pts, heading, s


def _random_polyline(rng, count):
    """A wandering polyline far from the origin (map coordinates), with long and repeated segments."""
    steps = rng.normal(size=(count, 2)) * rng.choice([0.3, 1.0, 4.0], size=(count, 1))
    points = rng.uniform(-3000.0, 3000.0, 2) + np.cumsum(steps, axis=0)
    repeat = rng.random(count) < 0.05
    points[1:][repeat[1:]] = points[:-1][repeat[1:]]
    return points


@pytest.mark.parametrize("window, order", [(3, 1), (5, 2), (7, 3), (15, 3), (21, 4), (31, 6)])
def test_savgol_design_is_scipys_filter(window, order):
    design = savgol_design(window, order)
    assert np.array_equal(design.taps, savgol_coeffs(window, order)[::-1])


def test_savgol_interp_equals_scipy_savgol_filter():
    rng = np.random.default_rng(5)
    loops = set()
    for trial in range(300):
        window = int(rng.choice([3, 5, 7, 9, 15, 21, 31]))
        order = int(rng.integers(1, min(window - 1, 6) + 1))
        points = _random_polyline(rng, int(rng.integers(window, 4 * window + 40)))
        design = savgol_design(window, order)
        loops.add(design.symmetry)
        got = savgol_interp(points, *design)
        assert np.array_equal(got, savgol_filter(points, window, order, axis=0)), (trial, window, order)
    assert loops == {1, -1, 0}  # scipy.ndimage's three loops: symmetric, antisymmetric (K = W - 1), neither


def test_densify_and_drop_duplicates_equal_the_numpy_code():
    rng = np.random.default_rng(6)
    for _ in range(300):
        points = _random_polyline(rng, int(rng.integers(1, 60)))
        step = float(rng.choice([0.5, 1.0, 2.5]))
        keep = np.ones(len(points), dtype=bool)
        keep[1:] = np.hypot(*np.diff(points, axis=0).T) > 1e-9
        assert np.array_equal(drop_duplicates(points), points[keep])
        assert np.array_equal(densify(points[keep], step), _reference_densify(points[keep], step))


def test_arc_length_gradient_and_unwrap_equal_numpy():
    rng = np.random.default_rng(7)
    for trial in range(500):
        points = _random_polyline(rng, int(rng.integers(2, 80)))
        seg = np.diff(points, axis=0)
        assert np.array_equal(arc_length(points), np.concatenate(([0.0], np.cumsum(np.hypot(*seg.T)))))
        assert np.array_equal(gradient(points[:, 0]), np.gradient(points[:, 0]))
        if trial % 2:  # headings that wrap, and steps of exactly +-pi (np.unwrap's ambiguous boundary)
            angles = np.cumsum(rng.choice([math.pi, -math.pi, 2 * math.pi, 0.5, -0.0], size=len(points)))
        else:
            angles = np.arctan2(seg[:, 1], seg[:, 0])
        got, expected = unwrap(angles), np.unwrap(angles)
        assert np.array_equal(got, expected) and np.array_equal(np.signbit(got), np.signbit(expected))


def test_make_route_equals_the_scipy_pipeline_bit_for_bit():
    rng = np.random.default_rng(8)
    for trial in range(300):
        points = _random_polyline(rng, int(rng.integers(1, 120)))
        step = float(rng.choice([0.5, 1.0, 2.0]))
        window, order = [(15, 3), (5, 2), (9, 4)][trial % 3]
        route = make_route(points, step_m=step, window=window, order=order)
        xy, heading, s = _reference_make_route(points, step, window, order)
        assert np.array_equal(route.xy, xy) and np.array_equal(route.s, s), trial
        if len(xy) > 1:
            assert np.array_equal(route.heading, heading), trial
