"""Polyline kernels of `make_route` (roads/routing.py), numba-compiled: densify, Savitzky-Golay smoothing, arc length.

Each kernel repeats, operation for operation, the NumPy / SciPy code it replaces, so routes come out bit-identical:
`savgol_interp` is `scipy.signal.savgol_filter(points, W, K, axis=0, mode="interp")`, i.e. scipy.ndimage's
correlation loop on the interior (no fused multiply-adds, the same summation order) and, on the first and last
W // 2 points, the polynomial fit of the first and last windows (`polyfit`: the same column-scaled Vandermonde
matrix and LAPACK gelsd least squares, then Horner's rule). The filter design depends only on (W, K) and is
computed once (`savgol_design`). Headings stay in NumPy (np.arctan2 may use vendor SIMD code that numba's libm
call would not match).

Shapes: points (M, 2) float64 [m]; step_m [m].
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numba import njit

DUPLICATE_M = 1e-9   # consecutive points closer than this are one point [m]


class SavgolDesign(NamedTuple):
    """The filter of window W (odd) and polynomial order K, as scipy applies it.

    taps: (W,) float64 correlation weights (savgol_coeffs reversed, as scipy.ndimage.convolve1d passes them on);
    symmetry: which of scipy.ndimage's loops they take, by its test to machine epsilon: 1 symmetric, -1
    antisymmetric (the exact fits K = W - 1, whose taps are zero but for the middle one), 0 neither;
    edge_lhs: (W, K + 1) polyfit's Vandermonde matrix of 0..W-1 (highest power first) with unit-norm columns;
    edge_scale: (K + 1,) the column norms it divided by; rcond: polyfit's singular-value cut-off (W x machine
    epsilon).
    """

    taps: np.ndarray
    symmetry: int
    edge_lhs: np.ndarray
    edge_scale: np.ndarray
    rcond: float


@lru_cache(maxsize=None)
def savgol_design(window: int, order: int) -> SavgolDesign:
    """The cached SavgolDesign of an odd window and order < window.

    The coefficients are scipy.signal.savgol_coeffs(window, order) computed as it does (the least-squares
    solution of a Vandermonde system by scipy.linalg.lstsq), without importing scipy.signal (a few seconds).
    """
    from scipy.linalg import lstsq

    half = window // 2
    eps = np.finfo(np.float64).eps
    offsets = np.arange(-half, window - half, dtype=np.float64)[::-1]
    vander = offsets ** np.arange(order + 1, dtype=np.float64).reshape(-1, 1)
    unit = np.zeros(order + 1)
    unit[0] = 1.0
    coeffs = lstsq(vander, unit, cond=eps * window)[0]
    taps = np.ascontiguousarray(coeffs[::-1])
    if all(abs(taps[half + i] - taps[half - i]) <= eps for i in range(1, half + 1)):
        symmetry = 1
    elif all(abs(taps[half + i] + taps[half - i]) <= eps for i in range(1, half + 1)):
        symmetry = -1
    else:
        symmetry = 0
    x = np.arange(window, dtype=np.float64)
    lhs = x[:, None] ** np.arange(order, -1, -1, dtype=np.float64)[None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    for a in (taps, lhs, scale):
        a.flags.writeable = False
    return SavgolDesign(taps, symmetry, lhs, scale, float(window * eps))


@njit(cache=True)
def densify(points, step_m):
    """Points inserted on straight segments so consecutive points are at most step_m apart: (M, 2) -> (M', 2).

    The original points are kept; segment i gets ceil(length / step_m) pieces, its point k (1-based) at fraction
    k / pieces (np.diff, np.hypot and p + t * (q - p), as NumPy computes them). Returns `points` itself when no
    segment is too long.
    """
    m = points.shape[0]
    pieces = np.ones(max(m - 1, 0), dtype=np.int64)
    total = 1
    for i in range(m - 1):
        length = np.hypot(points[i + 1, 0] - points[i, 0], points[i + 1, 1] - points[i, 1])
        count = np.ceil(length / step_m - 1e-9)
        if count > 1.0:
            pieces[i] = np.int64(count)
        total += pieces[i]
    if total == m:
        return points
    out = np.empty((total, 2))
    out[0, 0], out[0, 1] = points[0, 0], points[0, 1]
    j = 1
    for i in range(m - 1):
        dx = points[i + 1, 0] - points[i, 0]
        dy = points[i + 1, 1] - points[i, 1]
        n = pieces[i]
        for k in range(n):
            t = (k + 1) / n
            out[j, 0] = points[i, 0] + t * dx
            out[j, 1] = points[i, 1] + t * dy
            j += 1
    return out


@njit(cache=True)
def drop_duplicates(points):
    """points (M, 2) without each point within DUPLICATE_M [m] of the point before it (in the input)."""
    m = points.shape[0]
    keep = np.ones(m, dtype=np.bool_)
    for i in range(1, m):
        keep[i] = np.hypot(points[i, 0] - points[i - 1, 0], points[i, 1] - points[i - 1, 1]) > DUPLICATE_M
    return points[keep]


@njit(cache=True)
def _fit_edge(points, start, first, count, lhs, scale, rcond, out):
    """out[first:first + count] = the order-K least-squares polynomial through points[start:start + W] (one per
    column, x = 0..W-1), evaluated at x = first - start, ...: scipy's _fit_edge."""
    window = lhs.shape[0]
    coeffs = np.linalg.lstsq(lhs, np.ascontiguousarray(points[start:start + window]), rcond)[0]
    for k in range(coeffs.shape[0]):
        for c in range(2):
            coeffs[k, c] = coeffs[k, c] / scale[k]
    for r in range(count):
        x = np.float64(first - start + r)
        for c in range(2):
            y = 0.0
            for k in range(coeffs.shape[0]):
                y = y * x + coeffs[k, c]
            out[first + r, c] = y


@njit(cache=True)
def savgol_interp(points, taps, symmetry, lhs, scale, rcond):
    """Savitzky-Golay filtered copy of points (M, 2), M >= W, both columns: scipy.signal.savgol_filter(points, W,
    K, axis=0, mode='interp') with the design (taps, symmetry, lhs, scale, rcond) of savgol_design(W, K)."""
    m = points.shape[0]
    window = taps.shape[0]
    half = window // 2
    out = np.empty((m, 2))
    acc = np.empty(m - 2 * half)   # the interior: scipy.ndimage's correlation loop, edges refitted below
    for c in range(2):
        line = np.ascontiguousarray(points[:, c])
        # Tap by tap over all outputs (vectorised) rather than output by output: each output sees the same
        # operations in the same order.
        if symmetry != 0:
            for i in range(acc.shape[0]):
                acc[i] = line[half + i] * taps[half]
            for j in range(-half, 0):
                tap = taps[half + j]
                if symmetry > 0:
                    for i in range(acc.shape[0]):
                        acc[i] += (line[half + i + j] + line[half + i - j]) * tap
                else:
                    for i in range(acc.shape[0]):
                        acc[i] += (line[half + i + j] - line[half + i - j]) * tap
        else:
            for i in range(acc.shape[0]):
                acc[i] = line[2 * half + i] * taps[window - 1]
            for j in range(-half, half):
                tap = taps[half + j]
                for i in range(acc.shape[0]):
                    acc[i] += line[half + i + j] * tap
        out[half:m - half, c] = acc
    _fit_edge(points, 0, 0, half, lhs, scale, rcond, out)
    _fit_edge(points, m - window, m - half, half, lhs, scale, rcond, out)
    return out


@njit(cache=True)
def arc_length(points):
    """Cumulative arc length (M,) [m] of points (M, 2), s[0] = 0 (np.cumsum of the segment lengths)."""
    m = points.shape[0]
    s = np.empty(m)
    s[0] = 0.0
    for i in range(1, m):
        s[i] = s[i - 1] + np.hypot(points[i, 0] - points[i - 1, 0], points[i, 1] - points[i - 1, 1])
    return s


@njit(cache=True)
def gradient(values):
    """np.gradient of values (M,), M >= 2, unit spacing: central differences inside, one-sided at the ends."""
    m = values.shape[0]
    out = np.empty(m)
    out[0] = values[1] - values[0]
    out[m - 1] = values[m - 1] - values[m - 2]
    for i in range(1, m - 1):
        out[i] = (values[i + 1] - values[i - 1]) / 2.0
    return out


@njit(cache=True)
def unwrap(angles):
    """np.unwrap of angles (M,) [rad] (period 2 pi): each step's jump beyond pi replaced by its 2 pi complement,
    the corrections summed along the sequence (np.mod's remainder, np.cumsum's order)."""
    m = angles.shape[0]
    out = np.empty(m)
    if m == 0:
        return out
    out[0] = angles[0]
    correction = 0.0
    for i in range(1, m):
        step = angles[i] - angles[i - 1]
        fix = 0.0
        if not abs(step) < np.pi:
            wrapped = np.fmod(step + np.pi, 2 * np.pi)   # np.mod: the remainder takes the divisor's sign
            if wrapped != 0.0:
                if wrapped < 0.0:
                    wrapped += 2 * np.pi
            else:
                wrapped = 0.0
            wrapped -= np.pi
            if wrapped == -np.pi and step > 0:
                wrapped = np.pi
            fix = wrapped - step
        correction += fix
        out[i] = angles[i] + correction
    return out
