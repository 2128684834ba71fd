"""The stretch of each vehicle's route ahead of it, as flat arrays for the stop-line kernels.

Why. The stop-line kernels (sim/leader_kernel.py, sim/junction_kernel.py) run over every vehicle at every re-plan,
and what they read of a route is the stretch from the vehicle's progress index on: to locate it (Route.locate
searches LOCATE_WINDOW_M ahead) and to look for its leader. So each vehicle's window of its route is copied in once,
when it gets the route, and again only when it has outrun the window: a cycle copies a few windows, not the
fleet's routes (on the `city-13` district a route between random points has some 2,000 points).
"""

from __future__ import annotations

import numpy as np
from numba import njit

X, Y, S, HEADING = 0, 1, 2, 3    # columns of a route row
LOCATE_WINDOW_M = 30.0           # Route.locate's search window, which the kernels use too [m]
SPARE_M = 150.0                  # a window reaches this much beyond what is needed, so it lasts a few cycles [m]


class PerVehicle:
    """Per-vehicle blocks of rows of one width and dtype in one array: vehicle i's block is
    rows[first[i]:first[i] + size[i]] (size 0: none). A new block is appended; when the array is full, the live
    blocks are copied into one half as large again as they are (dead blocks dropped), so replacing k rows costs
    O(k) amortised."""

    def __init__(self, n: int, width: int, dtype=np.float64):
        self.rows = np.zeros((0, width), dtype)
        self.first = np.zeros(n, np.int64)
        self.size = np.zeros(n, np.int64)
        self._used = 0            # rows in use, live or dead

    def set(self, i: int, block: np.ndarray) -> None:
        """Make block (K, width) vehicle i's (K = 0: none)."""
        self.set_columns(i, block)

    def set_columns(self, i: int, *columns: np.ndarray) -> None:
        """Make the rows that `columns` give side by side vehicle i's: each (K,) or (K, c), their widths summing to
        the rows' (what np.column_stack of them would give, without building it: a window is copied once)."""
        k = len(columns[0])
        self.size[i] = 0
        if self._used + k > len(self.rows):
            self._compact(k)
        block, c = self.rows[self._used:self._used + k], 0
        for column in columns:
            if column.ndim == 1:
                block[:, c] = column
                c += 1
            else:
                block[:, c:c + column.shape[1]] = column
                c += column.shape[1]
        self.first[i], self.size[i] = self._used, k
        self._used += k

    def _compact(self, room: int) -> None:
        live = np.flatnonzero(self.size)
        rows = np.zeros(((int(self.size.sum()) + room) * 3 // 2, self.rows.shape[1]), self.rows.dtype)
        used = 0
        for i in live:
            k = self.size[i]
            rows[used:used + k] = self.rows[self.first[i]:self.first[i] + k]
            self.first[i] = used
            used += k
        self.rows, self._used = rows, used


class RoutePack(PerVehicle):
    """A window of each vehicle's route (routing.Route) as rows [x m, y m, s m, heading rad]: vehicle i's rows are its
    route's points lo[i] to lo[i] + size[i] - 1, from its progress index to more than ahead_m [m] beyond it, or to
    the route's end (whole[i]).

    ahead_m: what the kernels read beyond the progress index [m] (locating: LOCATE_WINDOW_M; leaders: their look-ahead
    from there); spare_m: how much further a new window reaches [m]."""

    def __init__(self, n: int, ahead_m: float = LOCATE_WINDOW_M + 1.0, spare_m: float = SPARE_M):
        super().__init__(n, 4)
        self.ahead_m, self.spare_m = float(ahead_m), float(spare_m)
        self.lo = np.zeros(n, np.int64)
        self.whole = np.ones(n, bool)
        self.routes: list = [None] * n

    def update(self, routes: list, progress: np.ndarray) -> list[int]:
        """Bring the windows up to date with the routes (N,) (None: none) and progress indices (N,); returns the ids
        of the vehicles whose window moved (a new route, or one outrun)."""
        progress = np.asarray(progress, np.int64)
        outrun = np.flatnonzero(outrun_windows(progress, self.lo, self.first, self.size, self.whole, self.rows,
                                               self.ahead_m)).tolist()
        moved = [i for i, (new, old) in enumerate(zip(routes, self.routes)) if new is not old]
        if outrun:
            moved = sorted(set(moved).union(outrun))
        for i in moved:
            route = self.routes[i] = routes[i]
            if route is None:
                self.set(i, np.zeros((0, 4)))
                self.lo[i], self.whole[i] = 0, True
                continue
            m = len(route.s)
            lo = min(max(int(progress[i]), 0), m - 1)
            hi = min(int(route.s.searchsorted(route.s[lo] + self.ahead_m + self.spare_m, side="right")) + 1, m)
            self.set_columns(i, route.xy[lo:hi], route.s[lo:hi], route.heading[lo:hi])
            self.lo[i], self.whole[i] = lo, hi == m
        return moved


@njit(cache=True)
def outrun_windows(progress, lo, first, size, whole, rows, ahead_m):
    """(N,) bool: the vehicles with a window (size > 0) whose progress index (N,) is outside it, or whose window
    ends, short of its route's end, within ahead_m [m] of the progress point. lo, first, size, whole: (N,) RoutePack
    fields; rows: (M, 4) its rows."""
    n = progress.shape[0]
    out = np.zeros(n, np.bool_)
    for i in range(n):
        out[i] = size[i] > 0 and outruns(i, progress, lo, first, size, whole, rows, S, ahead_m)
    return out


@njit(cache=True)
def outruns(i, progress, lo, first, size, whole, rows, s_column, ahead_m):
    """Whether vehicle i's window (size[i] > 0) misses its progress index, or ends, short of its route's end,
    within ahead_m [m] of the progress point; rows[:, s_column]: the rows' arc length [m]."""
    local = progress[i] - lo[i]
    if local < 0 or local >= size[i]:
        return True
    return not whole[i] and not (rows[first[i] + size[i] - 1, s_column] > rows[first[i] + local, s_column] + ahead_m)
