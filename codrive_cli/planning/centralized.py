"""Centralized reference solver: CasADi + IPOPT on the same OCP (optional: needs `casadi`).

Two uses: `solve_lq` solves one linearised subproblem (sqp.LinearizedOCP) with hard rows, the ground truth for
the ADMM; `solve_ocp` solves a subgraph's nonlinear OCP (exact bicycle, bounds, every pair's four collision rows
at every step) from a warm start, which is the planner `centralized` and the IPOPT column of the benchmark.
"""

from __future__ import annotations

import time

import numpy as np

from codrive_cli.planning.admm.collision import geometry_for, normal_shifts
from codrive_cli.planning.admm.ilqr import solve_tracking
from codrive_cli.planning.base import Bounds, Grouping, PlanningProblem, PlanResult
from codrive_cli.planning.cooperative import interaction_blocks
from codrive_cli.planning.grouping import merge_groups, with_rule_net
from codrive_cli.planning.options import CentralizedOptions
from codrive_cli.planning.traffic.safety import candidate_pairs, close_mask


def _casadi():
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - optional dependency
        raise ImportError("the centralized planner needs casadi: pip install 'codrive[reference]'") from exc
    return casadi


def _ipopt(opti, max_iter: int, tol: float) -> None:
    opti.solver("ipopt", {"print_time": False},
                {"max_iter": max_iter, "tol": tol, "print_level": 0, "sb": "yes", "acceptable_tol": 100 * tol,
                 "acceptable_iter": 5})


def solve_lq(ocp, max_iter: int = 500, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray, float]:
    """Solve a LinearizedOCP centrally. Returns du (n, H, 2), dz (n, H+1, 4) and the model objective."""
    ca = _casadi()
    n, H = ocp.r.shape[:2]
    opti = ca.Opti()
    du = [opti.variable(H, 2) if ocp.moving[i] else ca.DM.zeros(H, 2) for i in range(n)]
    dz = []
    obj = 0
    for i in range(n):
        rows = [ca.DM.zeros(1, 4)]
        if ocp.moving[i]:
            for k in range(H):
                rows.append((ca.DM(ocp.A[i, k]) @ rows[-1].T + ca.DM(ocp.B[i, k]) @ du[i][k, :].T).T)
            opti.subject_to(opti.bounded(ca.DM(ocp.lo[i]), du[i], ca.DM(ocp.hi[i])))
            Z = ca.vertcat(*rows[1:])
            obj += sum(0.5 * Z[k - 1, :] @ ca.DM(ocp.W[i, k]) @ Z[k - 1, :].T for k in range(1, H + 1))
            obj += ca.sum1(ca.sum2(ca.DM(ocp.w[i, 1:]) * Z))
            obj += ca.sum1(ca.sum2(0.5 * du[i] ** 2 @ ca.diag(ca.DM(ocp.Rd)) + ca.DM(ocp.r[i]) * du[i]))
        else:
            rows += [ca.DM.zeros(1, 4)] * H
        dz.append(ca.vertcat(*rows))
    for p, (i, j) in enumerate(ocp.pair_veh):
        for k in range(ocp.beta.shape[1]):
            step = min(k + 1, H)  # blocks beyond H are the braking envelope of the terminal state
            lhs = ca.DM(ocp.coef[p, 0, k]) @ dz[i][step, :].T + ca.DM(ocp.coef[p, 1, k]) @ dz[j][step, :].T
            opti.subject_to(lhs >= ca.DM(ocp.beta[p, k]))
    opti.minimize(obj)
    _ipopt(opti, max_iter, tol)
    sol = opti.solve()
    du_v = np.stack([np.asarray(sol.value(d)).reshape(H, 2) if ocp.moving[i] else np.zeros((H, 2))
                     for i, d in enumerate(du)])
    dz_v = np.stack([np.asarray(sol.value(z)).reshape(H + 1, 4) if ocp.moving[i] else np.zeros((H + 1, 4))
                     for i, z in enumerate(dz)])
    return du_v, dz_v, float(sol.value(obj))


def _row(ca, zi, zj, o, e, geom):
    """Step row h [m] (collision.circle_vs_ellipse) of ego circle offset o against j's ellipse offset e."""
    a, b, margin = geom.semi_major, geom.semi_minor, geom.margin
    dx = zi[0] + o * ca.cos(zi[2]) - zj[0] - e * ca.cos(zj[2])
    dy = zi[1] + o * ca.sin(zi[2]) - zj[1] - e * ca.sin(zj[2])
    lon = ca.cos(zj[2]) * dx + ca.sin(zj[2]) * dy
    lat = -ca.sin(zj[2]) * dx + ca.cos(zj[2]) * dy
    return a * (ca.sqrt((lon / a) ** 2 + (lat / b) ** 2 + 1e-12) - 1.0 - margin)


def _separating_row(ca, ze, zo, o, se, so, ne, no, geom):
    """Braking row (collision._separating_row): beyond the inflated ellipse's tangent line facing the circle in
    the configuration moved ne, no forward (collision.normal_shifts)."""
    a, b, e, margin = geom.semi_major, geom.semi_minor, geom.ellipse_offset, geom.margin
    ce, sne, co, sno = ca.cos(ze[2]), ca.sin(ze[2]), ca.cos(zo[2]), ca.sin(zo[2])
    dx, dy = ze[0] + (o + ne) * ce - zo[0] - (e + no) * co, ze[1] + (o + ne) * sne - zo[1] - (e + no) * sno
    lon, lat = co * dx + sno * dy, -sno * dx + co * dy
    g_lon, g_lat = lon / a ** 2, lat / b ** 2  # level-set gradient in the owner frame (up to a positive factor)
    gx, gy = co * g_lon - sno * g_lat, sno * g_lon + co * g_lat
    norm = ca.sqrt(gx ** 2 + gy ** 2 + 1e-12)
    nx, ny = gx / norm, gy / norm
    support = (1 + margin) * ca.sqrt((a * (co * nx + sno * ny)) ** 2 + (b * (-sno * nx + co * ny)) ** 2)
    sx = ze[0] + (o + se) * ce - zo[0] - (e + so) * co
    sy = ze[1] + (o + se) * sne - zo[1] - (e + so) * sno
    return nx * sx + ny * sy - support


def _braking(ca, v, tau, decel):
    """collision._braking: distance covered braking from v for tau seconds (v^2 / 2d once stopped)."""
    v = ca.fmax(v, 0)
    return ca.if_else(v > decel * tau, v * tau - 0.5 * decel * tau ** 2, v ** 2 / (2 * decel))


def _pair_rows(ca, Zi, Zj, geom, t_stop, shifts):
    """All rows of a pair (collision.pair_rows_into); t_stop [s] fixes the braking times and shifts (4, 2) [m] the
    separating normals (collision.normal_shifts), as the linearisation does."""
    H = Zi.shape[0] - 1
    e = geom.ellipse_offset
    offsets = (geom.front_offset, geom.rear_offset)
    rows = []
    for k in range(1, H + 1):
        for o in offsets:
            rows += [_row(ca, Zi[k, :], Zj[k, :], o, e, geom), _row(ca, Zj[k, :], Zi[k, :], o, e, geom)]
    samples = geom.brake_samples
    for m in range(1, samples + 1):
        tau = m * t_stop / samples
        si, sj = _braking(ca, Zi[H, 3], tau, geom.brake_decel), _braking(ca, Zj[H, 3], tau, geom.brake_decel)
        for q, o in enumerate(offsets):
            rows += [_separating_row(ca, Zi[H, :], Zj[H, :], o, si, sj, shifts[q, 0], shifts[q, 1], geom),
                     _separating_row(ca, Zj[H, :], Zi[H, :], o, sj, si, shifts[2 + q, 0], shifts[2 + q, 1], geom)]
    return ca.vertcat(*rows)


def _model(ca, H, dt, b, Q, R, geom):
    """SX building blocks, evaluated per vehicle and pair so the NLP graph stays small."""
    z, u = ca.SX.sym("z", 4), ca.SX.sym("u", 2)
    g = z[3] * dt * ca.sin(u[0])
    f = b + z[3] * dt * ca.cos(u[0]) - ca.sqrt(b * b - g * g)
    step = ca.Function("step", [z, u], [ca.vertcat(z[0] + f * ca.cos(z[2]), z[1] + f * ca.sin(z[2]),
                                                   z[2] + ca.asin(g / b), z[3] + dt * u[1])])
    zi, zj, t_stop = ca.SX.sym("zi", H + 1, 4), ca.SX.sym("zj", H + 1, 4), ca.SX.sym("t_stop")
    shifts = ca.SX.sym("shifts", 4, 2)
    rows = ca.Function("rows", [zi, zj, t_stop, shifts], [_pair_rows(ca, zi, zj, geom, t_stop, shifts)])
    return step, rows


def solve_ocp(states, refs, controls0, traj0, moving, Q, R, umin, umax, dt, b, geom, max_iter=500, tol=1e-6,
              pair_cutoff=30.0, v_min=0.0, grip=np.inf, path_frame=False):
    """Nonlinear OCP of one subgraph from a warm start (arrays as in admm/ilqr.py); rows for every pair whose warm
    start comes within pair_cutoff [m]; speeds v_k >= v_min [m/s] for k >= 1 (the planners' speed floor); lateral
    acceleration |v_k^2 tan(delta_k) / b| <= grip [m/s^2] when finite (the planners' steering bound); path_frame:
    Q's position weights along and across the reference heading (admm/ilqr.py).
    Returns (controls, states, solve_time_s, success)."""
    from codrive_cli.planning.admm.sqp import come_close

    ca = _casadi()
    n, H = controls0.shape[:2]
    step, rows = _model(ca, H, dt, b, Q, R, geom)
    opti = ca.Opti()
    U = [opti.variable(H, 2) if moving[i] else ca.DM(controls0[i]) for i in range(n)]
    Z = [opti.variable(H + 1, 4) if moving[i] else ca.DM(traj0[i]) for i in range(n)]
    obj = 0
    for i in np.flatnonzero(moving):
        opti.subject_to(Z[i][0, :] == ca.DM(states[i]).T)
        opti.subject_to(opti.bounded(ca.repmat(ca.DM(umin).T, H, 1), U[i], ca.repmat(ca.DM(umax).T, H, 1)))
        if states[i, 3] >= v_min:  # (a vehicle already below the floor may not reach it within one step)
            opti.subject_to(Z[i][1:, 3] >= v_min)
        if np.isfinite(grip):
            opti.subject_to(opti.bounded(-grip * b, Z[i][:-1, 3] ** 2 * ca.tan(U[i][:, 0]), grip * b))
        for k in range(H):
            opti.subject_to(Z[i][k + 1, :].T == step(Z[i][k, :].T, U[i][k, :].T))
        err = Z[i][1:, :] - ca.DM(refs[i, 1:])
        heading = refs[i, 1:, 2] if path_frame else np.zeros(H)
        c, s = ca.DM(np.cos(heading)), ca.DM(np.sin(heading))
        along, across = c * err[:, 0] + s * err[:, 1], c * err[:, 1] - s * err[:, 0]
        obj += (Q[0] * ca.sumsqr(along) + Q[1] * ca.sumsqr(across) + ca.sum1(err[:, 2:] ** 2 @ ca.DM(Q[2:]))
                + ca.sum1(U[i] ** 2 @ ca.DM(R)))
        opti.set_initial(U[i], controls0[i])
        opti.set_initial(Z[i], traj0[i])
    for i in range(n):
        for j in range(i + 1, n):
            if (moving[i] or moving[j]) and come_close(traj0[i], traj0[j], pair_cutoff):
                t_stop = (max(traj0[i, -1, 3], traj0[j, -1, 3], 0.0) / geom.brake_decel if geom.brake_samples > 0
                          else 0.0)
                shifts = normal_shifts(traj0[i], traj0[j], geom, t_stop)
                opti.subject_to(rows(Z[i], Z[j], t_stop, ca.DM(shifts)) >= 0)
    opti.minimize(obj)
    _ipopt(opti, max_iter, tol)
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        ok, value = True, sol.value
    except RuntimeError:  # IPOPT failed: report and return its last iterate
        ok, value = False, opti.debug.value
    elapsed = time.perf_counter() - t0
    controls = np.stack([np.asarray(value(U[i])).reshape(H, 2) if moving[i] else controls0[i] for i in range(n)])
    traj = np.stack([np.asarray(value(Z[i])).reshape(H + 1, 4) if moving[i] else traj0[i] for i in range(n)])
    return np.clip(controls, umin, umax), traj, elapsed, ok


class CentralizedPlanner:
    """Planner `centralized`: IPOPT per subgraph, warm-started by the iLQR plans (slow; a reference)."""

    name = "centralized"

    def __init__(self, options: CentralizedOptions, bounds: Bounds, vehicle, timing, grouping: Grouping | None = None):
        self.options = options
        self.bounds = bounds
        self.grouping = with_rule_net(grouping, timing, options.safety_net.enabled)
        self.geometry = geometry_for(options.collision, bounds.wheelbase)

    def plan(self, problem: PlanningProblem) -> PlanResult:
        from codrive_cli.core.bicycle import rollout

        t0 = time.perf_counter()
        tr, ip, bnd = self.options.tracking, self.options.ipopt, self.bounds
        refs = problem.unwrapped_references()
        warm = solve_tracking(problem.states, refs, tr.Q, tr.R, bnd.umin, bnd.umax, problem.dt, bnd.wheelbase,
                              tr.max_iterations, tr.tolerance, v_min=bnd.v_min, grip=bnd.grip,
                              path_frame=tr.path_frame)
        moving = ~problem.parked()
        groups = merge_groups(problem.vehicle_ids, self.grouping.groups(problem))
        controls, states = warm.controls.copy(), warm.states.copy()
        ipopt_s, failures = 0.0, 0
        near = candidate_pairs(warm.states, ip.interaction_distance)
        near = near[close_mask(warm.states, near, ip.interaction_distance)]
        for g in interaction_blocks(groups, near, moving):
            c, _, elapsed, ok = solve_ocp(problem.states[g], refs[g], warm.controls[g], warm.states[g], moving[g],
                                          np.asarray(tr.Q), np.asarray(tr.R), bnd.umin, bnd.umax, problem.dt,
                                          bnd.wheelbase, self.geometry, ip.max_iter, ip.tol,
                                          ip.pair_cutoff, bnd.v_min, bnd.grip, tr.path_frame)
            ipopt_s += elapsed
            failures += not ok
            own = moving[g]  # obstacle copies keep their plans
            controls[g[own]] = c[own]
            states[g[own]] = np.stack([rollout(problem.states[i], c[m], problem.dt, bnd.wheelbase)
                                       for m, i in enumerate(g) if own[m]])
        ids = problem.vehicle_ids
        stats = {"solve_time_s": time.perf_counter() - t0, "ipopt_time_s": ipopt_s, "ipopt_failures": failures,
                 "groups": len(groups)}
        # IPOPT gives no feedback law: zero gains (open loop), which the closed loop applies as such
        return PlanResult(controls, states, np.zeros(warm.gains.shape), tuple(tuple(int(ids[m]) for m in g)
                                                                                 for g in groups), stats)
