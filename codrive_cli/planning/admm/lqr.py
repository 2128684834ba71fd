"""Time-varying LQR in deviation coordinates, split into a cached factorisation and a cheap affine pass.

Problem (one vehicle, horizon H, n = 4 states, m = 2 controls), with dx_0 = 0 fixed:

    min  sum_{k=1..H} 1/2 dx_k' W_k dx_k + w_k' dx_k  +  sum_{k=0..H-1} 1/2 du_k' R du_k + r_k' du_k
    s.t. dx_{k+1} = A_k dx_k + B_k du_k

`lqr_factor` runs the Riccati recursion on the quadratic part (W, R, A, B) and stores the feedback gains K_k and
Quu_k^-1; `lqr_solve_affine` then solves for any linear terms (w, r) with one backward and one forward sweep. The
dual consensus ADMM changes only the linear terms between its iterations, so each vehicle factors once per
re-linearisation and runs the ~2.8 kflop affine pass per iteration (~1.6 for the bicycle: `bicycle_affine_into`).

The Riccati step's products (`q_expansion`) are shared with the box-DDP backward pass of ilqr.py, which differs
only in how it takes the gains (a box QP per step, so its value update takes the general form, for any gains,
where this one takes the optimal-gain form).

Arrays: A (H, 4, 4), B (H, 4, 2), W (H+1, 4, 4) (row 0 unused), R (2, 2), w (H+1, 4) (row 0 unused), r (H, 2).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class LQRFactor(NamedTuple):
    K: np.ndarray        # (H, 2, 4) feedback gains, du_k = K_k dx_k + kff_k
    Quu_inv: np.ndarray  # (H, 2, 2) inverse control Hessians of the Q-function
    P: np.ndarray        # (H+1, 4, 4) value Hessians (P_0 unused by the affine pass, kept for tests)


class LQRSolution(NamedTuple):
    du: np.ndarray       # (H, 2) optimal control deviations
    dx: np.ndarray       # (H+1, 4) resulting state deviations, dx_0 = 0
    kff: np.ndarray      # (H, 2) feed-forward terms


@njit(cache=True, inline="always")
def q_expansion(V, A, B, r00, r01, r11, VA, VB, Qux):
    """The products of one Riccati step with value Hessian V (4, 4) of the next state, A (4, 4), B (4, 2): writes
    VA = V A (4, 4), VB = V B (4, 2) and Qux = B' V A (2, 4); returns Quu = R + B' V B as (q00, q01, q11), from
    R's entries r00, r01, r11."""
    for i in range(4):
        for j in range(4):
            s = 0.0
            for l in range(4):
                s += V[i, l] * A[l, j]
            VA[i, j] = s
        for j in range(2):
            s = 0.0
            for l in range(4):
                s += V[i, l] * B[l, j]
            VB[i, j] = s
    q00 = r00
    q01 = r01
    q11 = r11
    for l in range(4):
        q00 += B[l, 0] * VB[l, 0]
        q01 += B[l, 0] * VB[l, 1]
        q11 += B[l, 1] * VB[l, 1]
    for i in range(2):
        for j in range(4):
            s = 0.0
            for l in range(4):
                s += B[l, i] * VA[l, j]
            Qux[i, j] = s
    return q00, q01, q11


@njit(cache=True, inline="always")
def bicycle_q_expansion(V, A, B, r00, r01, r11, VA, VB, Qux):
    """q_expansion for the bicycle's Jacobians (the structure of `bicycle_affine_into`): the same products in the
    same order, less the terms multiplied by 0 or 1, so the same values (up to the sign of an exact zero)."""
    a02 = A[0, 2]
    a03 = A[0, 3]
    a12 = A[1, 2]
    a13 = A[1, 3]
    a23 = A[2, 3]
    b00 = B[0, 0]
    b10 = B[1, 0]
    b20 = B[2, 0]
    b31 = B[3, 1]
    for i in range(4):
        VA[i, 0] = V[i, 0]
        VA[i, 1] = V[i, 1]
        VA[i, 2] = V[i, 0] * a02 + V[i, 1] * a12 + V[i, 2]
        VA[i, 3] = V[i, 0] * a03 + V[i, 1] * a13 + V[i, 2] * a23 + V[i, 3]
        VB[i, 0] = V[i, 0] * b00 + V[i, 1] * b10 + V[i, 2] * b20
        VB[i, 1] = V[i, 3] * b31
    q00 = r00 + b00 * VB[0, 0] + b10 * VB[1, 0] + b20 * VB[2, 0]
    q01 = r01 + b00 * VB[0, 1] + b10 * VB[1, 1] + b20 * VB[2, 1]
    q11 = r11 + b31 * VB[3, 1]
    for j in range(4):
        Qux[0, j] = b00 * VA[0, j] + b10 * VA[1, j] + b20 * VA[2, j]
        Qux[1, j] = b31 * VA[3, j]
    return q00, q01, q11


@njit(cache=True)
def lqr_factor_into(A, B, W, R, K, Quu_inv, P):
    """Riccati recursion; writes K (H, 2, 4), Quu_inv (H, 2, 2), P (H+1, 4, 4). No temporaries in the loop."""
    H = A.shape[0]
    for i in range(4):
        for j in range(4):
            P[H, i, j] = W[H, i, j]
    PA = np.empty((4, 4))
    PB = np.empty((4, 2))
    Qux = np.empty((2, 4))
    for k in range(H - 1, -1, -1):
        Ak = A[k]
        # Quu = R + B' P B, Qux = B' P A
        q00, q01, q11 = q_expansion(P[k + 1], Ak, B[k], R[0, 0], R[0, 1], R[1, 1], PA, PB, Qux)
        det = q00 * q11 - q01 * q01
        i00 = q11 / det
        i01 = -q01 / det
        i11 = q00 / det
        Quu_inv[k, 0, 0] = i00
        Quu_inv[k, 0, 1] = i01
        Quu_inv[k, 1, 0] = i01
        Quu_inv[k, 1, 1] = i11
        for j in range(4):
            K[k, 0, j] = -(i00 * Qux[0, j] + i01 * Qux[1, j])
            K[k, 1, j] = -(i01 * Qux[0, j] + i11 * Qux[1, j])
        # P_k = W_k + A' P A + Qux' K  (the optimal-gain form of the Riccati update), symmetrised
        for i in range(4):
            for j in range(i, 4):
                s = W[k, i, j]
                for l in range(4):
                    s += Ak[l, i] * PA[l, j]
                s += Qux[0, i] * K[k, 0, j] + Qux[1, i] * K[k, 1, j]
                P[k, i, j] = s
        for i in range(4):
            for j in range(i):
                P[k, i, j] = P[k, j, i]


@njit(cache=True)
def lqr_affine_into(A, B, K, Quu_inv, w, r, kff, du, dx):
    """Affine pass for cached gains; writes kff (H, 2), du (H, 2), dx (H+1, 4). p_k = w_k + A'p + K' Qu."""
    H = A.shape[0]
    p0 = w[H, 0]
    p1 = w[H, 1]
    p2 = w[H, 2]
    p3 = w[H, 3]
    for k in range(H - 1, -1, -1):
        Ak = A[k]
        Bk = B[k]
        qu0 = r[k, 0] + Bk[0, 0] * p0 + Bk[1, 0] * p1 + Bk[2, 0] * p2 + Bk[3, 0] * p3
        qu1 = r[k, 1] + Bk[0, 1] * p0 + Bk[1, 1] * p1 + Bk[2, 1] * p2 + Bk[3, 1] * p3
        kff[k, 0] = -(Quu_inv[k, 0, 0] * qu0 + Quu_inv[k, 0, 1] * qu1)
        kff[k, 1] = -(Quu_inv[k, 1, 0] * qu0 + Quu_inv[k, 1, 1] * qu1)
        n0 = (w[k, 0] + Ak[0, 0] * p0 + Ak[1, 0] * p1 + Ak[2, 0] * p2 + Ak[3, 0] * p3
              + K[k, 0, 0] * qu0 + K[k, 1, 0] * qu1)
        n1 = (w[k, 1] + Ak[0, 1] * p0 + Ak[1, 1] * p1 + Ak[2, 1] * p2 + Ak[3, 1] * p3
              + K[k, 0, 1] * qu0 + K[k, 1, 1] * qu1)
        n2 = (w[k, 2] + Ak[0, 2] * p0 + Ak[1, 2] * p1 + Ak[2, 2] * p2 + Ak[3, 2] * p3
              + K[k, 0, 2] * qu0 + K[k, 1, 2] * qu1)
        n3 = (w[k, 3] + Ak[0, 3] * p0 + Ak[1, 3] * p1 + Ak[2, 3] * p2 + Ak[3, 3] * p3
              + K[k, 0, 3] * qu0 + K[k, 1, 3] * qu1)
        p0, p1, p2, p3 = n0, n1, n2, n3
    for i in range(4):
        dx[0, i] = 0.0
    for k in range(H):
        for c in range(2):
            s = kff[k, c]
            for i in range(4):
                s += K[k, c, i] * dx[k, i]
            du[k, c] = s
        for i in range(4):
            s = 0.0
            for j in range(4):
                s += A[k, i, j] * dx[k, j]
            dx[k + 1, i] = s + B[k, i, 0] * du[k, 0] + B[k, i, 1] * du[k, 1]


@njit(cache=True)
def bicycle_affine_into(A, B, K, Quu_inv, w, r, kff, du, dx):
    """lqr_affine_into for the bicycle's Jacobians (dynamics.write_jacobians), reading only their entries that are
    not 0 or 1 by construction: A = I except A[0:2, 2:4] and A[2, 3]; B = 0 except B[0:3, 0] and B[3, 1]. The
    sums keep lqr_affine_into's order, less its terms multiplied by 0 or 1, so the result is the same (up to the
    sign of an exact zero) in two thirds of the time; the ADMM runs it once per vehicle and iteration."""
    H = A.shape[0]
    p0 = w[H, 0]
    p1 = w[H, 1]
    p2 = w[H, 2]
    p3 = w[H, 3]
    for k in range(H - 1, -1, -1):
        Ak = A[k]
        Bk = B[k]
        qu0 = r[k, 0] + Bk[0, 0] * p0 + Bk[1, 0] * p1 + Bk[2, 0] * p2
        qu1 = r[k, 1] + Bk[3, 1] * p3
        kff[k, 0] = -(Quu_inv[k, 0, 0] * qu0 + Quu_inv[k, 0, 1] * qu1)
        kff[k, 1] = -(Quu_inv[k, 1, 0] * qu0 + Quu_inv[k, 1, 1] * qu1)
        n0 = w[k, 0] + p0 + K[k, 0, 0] * qu0 + K[k, 1, 0] * qu1
        n1 = w[k, 1] + p1 + K[k, 0, 1] * qu0 + K[k, 1, 1] * qu1
        n2 = w[k, 2] + Ak[0, 2] * p0 + Ak[1, 2] * p1 + p2 + K[k, 0, 2] * qu0 + K[k, 1, 2] * qu1
        n3 = (w[k, 3] + Ak[0, 3] * p0 + Ak[1, 3] * p1 + Ak[2, 3] * p2 + p3
              + K[k, 0, 3] * qu0 + K[k, 1, 3] * qu1)
        p0, p1, p2, p3 = n0, n1, n2, n3
    x0 = 0.0
    x1 = 0.0
    x2 = 0.0
    x3 = 0.0
    for i in range(4):
        dx[0, i] = 0.0
    for k in range(H):
        d0 = kff[k, 0] + K[k, 0, 0] * x0 + K[k, 0, 1] * x1 + K[k, 0, 2] * x2 + K[k, 0, 3] * x3
        d1 = kff[k, 1] + K[k, 1, 0] * x0 + K[k, 1, 1] * x1 + K[k, 1, 2] * x2 + K[k, 1, 3] * x3
        du[k, 0] = d0
        du[k, 1] = d1
        n0 = x0 + A[k, 0, 2] * x2 + A[k, 0, 3] * x3 + B[k, 0, 0] * d0
        n1 = x1 + A[k, 1, 2] * x2 + A[k, 1, 3] * x3 + B[k, 1, 0] * d0
        n2 = x2 + A[k, 2, 3] * x3 + B[k, 2, 0] * d0
        n3 = x3 + B[k, 3, 1] * d1
        x0, x1, x2, x3 = n0, n1, n2, n3
        dx[k + 1, 0] = x0
        dx[k + 1, 1] = x1
        dx[k + 1, 2] = x2
        dx[k + 1, 3] = x3


def lqr_factor(A: np.ndarray, B: np.ndarray, W: np.ndarray, R: np.ndarray) -> LQRFactor:
    """Allocate and factor. Shapes as in the module docstring."""
    H = A.shape[0]
    K = np.empty((H, 2, 4))
    Quu_inv = np.empty((H, 2, 2))
    P = np.zeros((H + 1, 4, 4))
    lqr_factor_into(A, B, W, R, K, Quu_inv, P)
    return LQRFactor(K, Quu_inv, P)


def lqr_solve_affine(A: np.ndarray, B: np.ndarray, factor: LQRFactor, w: np.ndarray, r: np.ndarray) -> LQRSolution:
    """Solve for linear terms w (H+1, 4), r (H, 2) with a cached factorisation."""
    H = A.shape[0]
    kff = np.empty((H, 2))
    du = np.empty((H, 2))
    dx = np.empty((H + 1, 4))
    lqr_affine_into(A, B, factor.K, factor.Quu_inv, w, r, kff, du, dx)
    return LQRSolution(du, dx, kff)
