"""Box-constrained iLQR (box-DDP) tracking one reference per vehicle, batched over vehicles on numba's threads.

Cost of one vehicle (authors' form, no 1/2):
    J = sum_{k=1..H} (z_k - zref_k)' Q_k (z_k - zref_k) + sum_{k=0..H-1} u_k' R u_k
with R = diag(R), subject to the exact bicycle and u_min <= u_k <= u_max. Q_k = diag(Q) in the world frame (the
authors'); in the path frame (`path_frame`) the position block is Rot(th)' diag(Q[0], Q[1]) Rot(th) at the
reference heading th = zref_k[2], so that Q[0] weighs the error along the path (lagging behind, as a yielding car
does) and Q[1] the error across it (leaving the lane); `position_weights`.

Speed floor: the acceleration is bounded below by a_k >= (v_min - v_k) / dt (dynamics.accel_floor), so braking
ends at v_min (0: no reversing); the backward pass takes this bound at the current trajectory's speeds, the forward
pass at the rolled-out ones, so every returned plan keeps v >= v_min.

Grip: likewise the steering bound falls with speed, |delta_k| <= atan(b grip / v_k^2) (dynamics.steer_limit), so
the lateral acceleration v^2 tan(delta) / b stays within the tyres' grip (inf: steer_max at any speed, the paper).

Input bounds: box-DDP (Tassa, Mansard & Todorov 2014). At every step of the backward pass the 2-D box QP
    min_du 1/2 du' Quu du + Qu' du,  u_min - u_k <= du <= u_max - u_k
is solved exactly (interior point, else the best of the four edge minimisers), and the feedback gains act on the
free controls only. Compared with clamping in the forward pass, the gains stay consistent with the bounds (a
saturated brake does not get feedback it cannot apply); compared with an augmented Lagrangian, there is no outer
multiplier loop and the iterates are always feasible. The forward pass rolls out the exact dynamics with
u = u_k + alpha kff_k + K_k (z - z_k), clamped, alpha in {1, 1/2, ..., 1/256}; Levenberg-Marquardt regularisation
mu on Quu grows when no step decreases the cost. Stops when the relative cost decrease is below `tolerance`.

Arrays: states (N, 4) [x m, y m, theta rad, v m/s]; references (N, H+1, 4) with theta unwrapped so that
references[i, 0, 2] is within pi of states[i, 2]; controls (N, H, 2) [delta rad, a m/s^2].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import get_num_threads, njit, prange

from codrive_cli.planning.admm.dynamics import accel_floor, step_jacobians, steer_limit
from codrive_cli.planning.admm.lqr import bicycle_q_expansion
from codrive_cli.core.bicycle import step_state
from codrive_cli.core.threads import fetch_add


class ILQRResult(NamedTuple):
    controls: np.ndarray    # (N, H, 2) [rad, m/s^2], within bounds
    states: np.ndarray      # (N, H+1, 4) exact rollout of controls
    gains: np.ndarray       # (N, H, 2, 4) feedback gains at the returned trajectory (0 rows for saturated inputs)
    cost: np.ndarray        # (N,) tracking cost J
    iterations: np.ndarray  # (N,) accepted iLQR steps


# not inline="always": numba's own inlining of this branch into state_cost and the add_state_* helpers made
# tracking_cost 13x and the iLQR warm starts 1.7x slower (captured Helsinki-200 cycles); LLVM inlines it anyway
@njit(cache=True)
def position_weights(Q, heading, path_frame):
    """(qxx, qxy, qyy): the position block of Q_k at reference heading [rad]; diag(Q[0], Q[1]) in the world frame."""
    if not path_frame:
        return Q[0], 0.0, Q[1]
    c = np.cos(heading)
    s = np.sin(heading)
    return Q[0] * c * c + Q[1] * s * s, (Q[0] - Q[1]) * c * s, Q[0] * s * s + Q[1] * c * c


@njit(cache=True, inline="always")
def state_cost(z, zref, Q, path_frame):
    """(z - zref)' Q_k (z - zref) of one step. z, zref (4,)."""
    qxx, qxy, qyy = position_weights(Q, zref[2], path_frame)
    ex = z[0] - zref[0]
    ey = z[1] - zref[1]
    return (qxx * ex * ex + 2.0 * qxy * ex * ey + qyy * ey * ey + Q[2] * (z[2] - zref[2]) ** 2
            + Q[3] * (z[3] - zref[3]) ** 2)


@njit(cache=True, inline="always")
def add_state_gradient(z, zref, Q, path_frame, grad):
    """Add the gradient of state_cost at z (4,) to grad (4,)."""
    qxx, qxy, qyy = position_weights(Q, zref[2], path_frame)
    ex = z[0] - zref[0]
    ey = z[1] - zref[1]
    grad[0] += 2.0 * (qxx * ex + qxy * ey)
    grad[1] += 2.0 * (qxy * ex + qyy * ey)
    grad[2] += 2.0 * Q[2] * (z[2] - zref[2])
    grad[3] += 2.0 * Q[3] * (z[3] - zref[3])


@njit(cache=True, inline="always")
def add_state_hessian(zref, Q, path_frame, hess, sigma):
    """Add the Hessian of state_cost (constant: it depends on the reference heading only), plus sigma on its
    diagonal (a proximal term), to hess (4, 4)."""
    qxx, qxy, qyy = position_weights(Q, zref[2], path_frame)
    hess[0, 0] += 2.0 * qxx + sigma
    hess[0, 1] += 2.0 * qxy
    hess[1, 0] += 2.0 * qxy
    hess[1, 1] += 2.0 * qyy + sigma
    hess[2, 2] += 2.0 * Q[2] + sigma
    hess[3, 3] += 2.0 * Q[3] + sigma


@njit(cache=True)
def tracking_cost(states, controls, ref, Q, R, path_frame):
    """J of one vehicle. states (H+1, 4), controls (H, 2), ref (H+1, 4), Q (4,), R (2,)."""
    c = 0.0
    for k in range(controls.shape[0]):
        c += R[0] * controls[k, 0] ** 2 + R[1] * controls[k, 1] ** 2 + state_cost(states[k + 1], ref[k + 1], Q,
                                                                                  path_frame)
    return c


@njit(cache=True)
def tracking_costs(states, controls, refs, Q, R, path_frame):
    """(N,) J of every vehicle. states (N, H+1, 4), controls (N, H, 2), refs (N, H+1, 4)."""
    out = np.empty(states.shape[0])
    for n in range(states.shape[0]):
        out[n] = tracking_cost(states[n], controls[n], refs[n], Q, R, path_frame)
    return out


@njit(cache=True, inline="always")
def _quad2(H00, H01, H11, g0, g1, d0, d1):
    return 0.5 * (H00 * d0 * d0 + 2.0 * H01 * d0 * d1 + H11 * d1 * d1) + g0 * d0 + g1 * d1


@njit(cache=True)
def box_qp2(H00, H01, H11, g0, g1, lo0, hi0, lo1, hi1):
    """Exact minimiser of 1/2 d'Hd + g'd over lo <= d <= hi for SPD 2x2 H.

    Returns (d0, d1, free0, free1): the minimiser and whether each coordinate is strictly inside its bounds.
    """
    det = H00 * H11 - H01 * H01
    d0 = (-H11 * g0 + H01 * g1) / det
    d1 = (H01 * g0 - H00 * g1) / det
    if lo0 <= d0 <= hi0 and lo1 <= d1 <= hi1:
        return d0, d1, True, True
    best = np.inf
    b0 = 0.0
    b1 = 0.0
    for e in range(4):
        if e < 2:  # coordinate 0 on a bound, coordinate 1 minimised along the edge
            c0 = lo0 if e == 0 else hi0
            c1 = min(max(-(g1 + H01 * c0) / H11, lo1), hi1)
        else:
            c1 = lo1 if e == 2 else hi1
            c0 = min(max(-(g0 + H01 * c1) / H00, lo0), hi0)
        val = _quad2(H00, H01, H11, g0, g1, c0, c1)
        if val < best:
            best = val
            b0 = c0
            b1 = c1
    return b0, b1, lo0 < b0 < hi0, lo1 < b1 < hi1


@njit(cache=True)
def backward_pass(states, controls, ref, Q, R, path_frame, A, B, umin, umax, v_min, grip, dt, b, mu, kff, K):
    """Box-DDP backward sweep; writes kff (H, 2), K (H, 2, 4). Returns the expected decrease terms (d1, d2)."""
    H = controls.shape[0]
    Vx = np.empty(4)
    Vxx = np.zeros((4, 4))
    VA = np.empty((4, 4))
    VB = np.empty((4, 2))
    Qx = np.empty(4)
    Qxx = np.empty((4, 4))
    Qux = np.empty((2, 4))
    Vx[:] = 0.0
    add_state_gradient(states[H], ref[H], Q, path_frame, Vx)
    add_state_hessian(ref[H], Q, path_frame, Vxx, 0.0)
    exp1 = 0.0
    exp2 = 0.0
    symmetric = -umin[0] == umax[0]   # then the steering bounds are -hi, hi: one grip limit per step
    for k in range(H - 1, -1, -1):
        Ak = A[k]
        Bk = B[k]
        # Quu (regularised by mu) and Qux: the Riccati step shared with lqr.py, for the bicycle's A and B
        # (lqr.bicycle_q_expansion); Qx = A' Vx and Qxx = A' V A likewise, without the terms multiplied by 0 or 1
        h00, h01, h11 = bicycle_q_expansion(Vxx, Ak, Bk, 2.0 * R[0] + mu, 0.0, 2.0 * R[1] + mu, VA, VB, Qux)
        Qx[0] = Vx[0]
        Qx[1] = Vx[1]
        Qx[2] = Ak[0, 2] * Vx[0] + Ak[1, 2] * Vx[1] + Vx[2]
        Qx[3] = Ak[0, 3] * Vx[0] + Ak[1, 3] * Vx[1] + Ak[2, 3] * Vx[2] + Vx[3]
        for j in range(4):
            Qxx[0, j] = VA[0, j]
            Qxx[1, j] = VA[1, j]
            Qxx[2, j] = Ak[0, 2] * VA[0, j] + Ak[1, 2] * VA[1, j] + VA[2, j]
            Qxx[3, j] = Ak[0, 3] * VA[0, j] + Ak[1, 3] * VA[1, j] + Ak[2, 3] * VA[2, j] + VA[3, j]
        qu0 = 2.0 * R[0] * controls[k, 0] + Bk[0, 0] * Vx[0] + Bk[1, 0] * Vx[1] + Bk[2, 0] * Vx[2]
        qu1 = 2.0 * R[1] * controls[k, 1] + Bk[3, 1] * Vx[3]
        v = states[k, 3]
        hi = steer_limit(v, umax[0], grip, b)
        lo = -hi if symmetric else -steer_limit(v, -umin[0], grip, b)
        d0, d1, f0, f1 = box_qp2(h00, h01, h11, qu0, qu1, lo - controls[k, 0], hi - controls[k, 0],
                                 accel_floor(states[k, 3], v_min, dt, umin[1], umax[1]) - controls[k, 1],
                                 umax[1] - controls[k, 1])
        kff[k, 0] = d0
        kff[k, 1] = d1
        det = h00 * h11 - h01 * h01
        for j in range(4):
            if f0 and f1:
                K[k, 0, j] = -(h11 * Qux[0, j] - h01 * Qux[1, j]) / det
                K[k, 1, j] = -(-h01 * Qux[0, j] + h00 * Qux[1, j]) / det
            else:
                K[k, 0, j] = -Qux[0, j] / h00 if f0 else 0.0
                K[k, 1, j] = -Qux[1, j] / h11 if f1 else 0.0
        exp1 += d0 * qu0 + d1 * qu1
        exp2 += 0.5 * (h00 * d0 * d0 + 2.0 * h01 * d0 * d1 + h11 * d1 * d1)
        # V = Q + K'Quu k + K'Qu + Qux'k (x part), Vxx = Qxx + K'Quu K + K'Qux + Qux'K, plus the state cost of step k
        hk0 = h00 * d0 + h01 * d1
        hk1 = h01 * d0 + h11 * d1
        for i in range(4):
            Vx[i] = (Qx[i] + K[k, 0, i] * (hk0 + qu0) + K[k, 1, i] * (hk1 + qu1)
                     + Qux[0, i] * d0 + Qux[1, i] * d1)
        for i in range(4):
            hK0 = h00 * K[k, 0, i] + h01 * K[k, 1, i]
            hK1 = h01 * K[k, 0, i] + h11 * K[k, 1, i]
            for j in range(4):
                Vxx[i, j] = (Qxx[i, j] + hK0 * K[k, 0, j] + hK1 * K[k, 1, j]
                             + K[k, 0, i] * Qux[0, j] + K[k, 1, i] * Qux[1, j]
                             + Qux[0, i] * K[k, 0, j] + Qux[1, i] * K[k, 1, j])
        for i in range(4):
            for j in range(i):
                m = 0.5 * (Vxx[i, j] + Vxx[j, i])
                Vxx[i, j] = m
                Vxx[j, i] = m
        if k > 0:
            add_state_gradient(states[k], ref[k], Q, path_frame, Vx)
            add_state_hessian(ref[k], Q, path_frame, Vxx, 0.0)
    return exp1, exp2


@njit(cache=True)
def forward_pass(states, controls, kff, K, alpha, umin, umax, v_min, grip, dt, b, new_states, new_controls, A, B):
    """Closed-loop rollout u = u_k + alpha kff_k + K_k (z - z_k), clamped to the box and the speed floor; writes
    new_states, new_controls and the Jacobians A (H, 4, 4), B (H, 4, 2) along them (dynamics.step_jacobians: the
    next backward pass linearises there if the step is taken). With alpha = 0 and K = 0 it projects `controls`
    onto the bounds."""
    H = controls.shape[0]
    symmetric = -umin[0] == umax[0]   # then the steering bounds are -hi, hi: one grip limit per step
    for i in range(4):
        new_states[0, i] = states[0, i]
    for k in range(H):
        v = new_states[k, 3]
        hi = steer_limit(v, umax[0], grip, b)
        lo = -hi if symmetric else -steer_limit(v, -umin[0], grip, b)
        for c in range(2):
            u = controls[k, c] + alpha * kff[k, c]
            for i in range(4):
                u += K[k, c, i] * (new_states[k, i] - states[k, i])
            if c == 0:
                new_controls[k, c] = min(max(u, lo), hi)
            else:
                new_controls[k, c] = min(max(u, accel_floor(v, v_min, dt, umin[1], umax[1])), umax[1])
        x, y, th, v1 = step_jacobians(new_states[k, 0], new_states[k, 1], new_states[k, 2], v,
                                      new_controls[k, 0], new_controls[k, 1], dt, b, A[k], B[k])
        new_states[k + 1, 0] = x
        new_states[k + 1, 1] = y
        new_states[k + 1, 2] = th
        new_states[k + 1, 3] = v1


@njit(cache=True)
def ilqr_solve(state, ref, controls, Q, R, path_frame, umin, umax, v_min, grip, dt, b, max_iter, tol, states_out,
               K_out):
    """iLQR for one vehicle from the initial guess `controls` (H, 2), updated in place.

    Writes the final rollout into states_out (H+1, 4) and gains into K_out (H, 2, 4). Returns (cost, iterations).
    The Jacobians of the current trajectory (A, B) come from the rollout that made it (forward_pass): a line
    search's candidates write theirs into (A_new, B_new), swapped in when one is taken.
    """
    H = controls.shape[0]
    A = np.empty((H, 4, 4))
    B = np.empty((H, 4, 2))
    A_new = np.empty((H, 4, 4))
    B_new = np.empty((H, 4, 2))
    kff = np.empty((H, 2))
    new_states = np.empty((H + 1, 4))
    new_controls = np.empty((H, 2))
    for i in range(4):
        states_out[:, i] = state[i]
    kff[:] = 0.0
    K_out[:] = 0.0
    forward_pass(states_out, controls, kff, K_out, 0.0, umin, umax, v_min, grip, dt, b, new_states, controls, A, B)
    states_out[:] = new_states
    cost = tracking_cost(states_out, controls, ref, Q, R, path_frame)
    mu = 0.0
    iters = 0
    gains_final = False   # K_out holds the unregularised gains at the returned trajectory
    for _ in range(max_iter):
        exp1, exp2 = backward_pass(states_out, controls, ref, Q, R, path_frame, A, B, umin, umax, v_min, grip, dt,
                                   b, mu, kff, K_out)
        if -exp1 < tol * (cost + 1e-12):  # predicted decrease negligible: stationary for the box QP
            gains_final = mu == 0.0
            break
        accepted = False
        alpha = 1.0
        new_cost = cost
        for _ls in range(9):
            forward_pass(states_out, controls, kff, K_out, alpha, umin, umax, v_min, grip, dt, b, new_states,
                         new_controls, A_new, B_new)
            new_cost = tracking_cost(new_states, new_controls, ref, Q, R, path_frame)
            if new_cost < cost:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            mu = 1e-3 if mu == 0.0 else mu * 10.0
            if mu > 1e6:
                break
            continue
        iters += 1
        mu = 0.0
        states_out[:] = new_states
        controls[:] = new_controls
        A, A_new = A_new, A
        B, B_new = B_new, B
        done = cost - new_cost < tol * cost
        cost = new_cost
        if done:
            break
    if not gains_final:   # (else this pass would repeat the last one, bit for bit)
        backward_pass(states_out, controls, ref, Q, R, path_frame, A, B, umin, umax, v_min, grip, dt, b, 0.0, kff,
                      K_out)
    return cost, iters


@njit(cache=True)
def _batch_result(init_controls, H):
    """An ILQRResult to fill, the controls starting from init_controls (N, H, 2)."""
    N = init_controls.shape[0]
    return ILQRResult(init_controls.copy(), np.empty((N, H + 1, 4)), np.empty((N, H, 2, 4)), np.empty(N),
                      np.empty(N, dtype=np.int64))


@njit(cache=True)
def _solve_vehicle(n, states, refs, Q, R, path_frame, umin, umax, v_min, grip, dt, b, max_iter, tol, controls,
                   out_states, gains, cost, iterations):
    """Vehicle n of a batch, into the arrays of its ILQRResult (a parallel loop takes arrays, not the record)."""
    c, it = ilqr_solve(states[n], refs[n], controls[n], Q, R, path_frame, umin, umax, v_min, grip, dt, b,
                       max_iter, tol, out_states[n], gains[n])
    cost[n] = c
    iterations[n] = it


@njit(cache=True, parallel=True)
def ilqr_batch(states, refs, init_controls, Q, R, path_frame, umin, umax, v_min, grip, dt, b, max_iter, tol, threads):
    """iLQR for N independent vehicles on `threads` of numba's threads, each taking the next vehicle as it comes
    free (core/threads.py: a vehicle's iterations vary from 1 to max_iter, and a thread the machine holds back
    leaves its share to the others): an ILQRResult. Shapes in the module docstring; init_controls (N, H, 2)."""
    out = _batch_result(init_controls, refs.shape[1] - 1)
    controls, out_states, gains, cost, iterations = out
    N = states.shape[0]
    taken = np.zeros(1, np.int64)   # vehicles handed out so far
    for _ in prange(threads):
        while True:
            n = fetch_add(taken, 0, 1)
            if n >= N:
                break
            _solve_vehicle(n, states, refs, Q, R, path_frame, umin, umax, v_min, grip, dt, b, max_iter, tol,
                           controls, out_states, gains, cost, iterations)
    return out


@njit(cache=True)
def ilqr_serial(states, refs, init_controls, Q, R, path_frame, umin, umax, v_min, grip, dt, b, max_iter, tol):
    """ilqr_batch on one thread (small fleets: a parallel launch costs more than it saves, and much more on
    shared cores)."""
    out = _batch_result(init_controls, refs.shape[1] - 1)
    controls, out_states, gains, cost, iterations = out
    for n in range(states.shape[0]):
        _solve_vehicle(n, states, refs, Q, R, path_frame, umin, umax, v_min, grip, dt, b, max_iter, tol, controls,
                       out_states, gains, cost, iterations)
    return out


PARALLEL_FROM = 64  # vehicles; below this the batch runs on one thread


def solve_tracking(states, refs, Q, R, umin, umax, dt, b, max_iter=30, tol=1e-6, init_controls=None,
                   v_min=0.0, parallel=True, grip=np.inf, path_frame=False) -> ILQRResult:
    """Typed entry point: see the module docstring for shapes; init_controls default zeros; v_min [m/s]; grip
    [m/s^2]: the steering bound falls with speed (dynamics.steer_limit); parallel: threads from PARALLEL_FROM
    vehicles on; path_frame: Q's position weights along and across the reference heading."""
    N, H1, _ = refs.shape
    if init_controls is None:
        init_controls = np.zeros((N, H1 - 1, 2))
    args = (np.ascontiguousarray(states, dtype=np.float64), np.ascontiguousarray(refs, dtype=np.float64),
            np.ascontiguousarray(init_controls, dtype=np.float64), np.asarray(Q, float), np.asarray(R, float),
            bool(path_frame), np.asarray(umin, float), np.asarray(umax, float), float(v_min), float(grip),
            float(dt), float(b), int(max_iter), float(tol))
    threads = get_num_threads()
    if parallel and N >= PARALLEL_FROM and threads > 1:
        return ilqr_batch(*args, threads)
    return ilqr_serial(*args)
