"""The paper's cooperative planner: a dual consensus ADMM on the linearised multi-vehicle OCP, inside a
re-linearisation loop, warm-started by per-vehicle iLQR.

The optimal control problem of one subgraph (vehicles i = 1..n, horizon H steps of dt, states
z = [x, y, theta, v] at the rear axle, inputs u = [delta, a]):

    min  sum_i sum_{tau=1..H} ||z_{i,tau} - zref_{i,tau}||^2_Q  +  sum_i sum_{tau=0..H-1} ||u_{i,tau}||^2_R
    s.t. z_{i,tau+1} = f(z_{i,tau}, u_{i,tau})          the exact discrete kinematic bicycle
         u_min <= u_{i,tau} <= u_max                     input bounds
         h_{ij,r}(z_{i,tau}, z_{j,tau}) >= 0             every pair (i, j) and collision row r

with Q = diag(Q), R = diag(R) (options.Tracking), f the bicycle of core/bicycle.step_state (`dynamics.py`: its
Jacobians A = df/dz, B = df/du), and h the rows of the authors' collision model, ego circles against the other's
ellipse (`collision.py`: h = a (||S R_j (c_o - q_j)|| - 1 - margin), in metres).

Consensus formulation. Around the current trajectories the problem is linearised (dz, du: deviations): each
vehicle's cost is a quadratic LQ_i(dz_i, du_i) (plus the proximal term sigma ||dz_i||^2, a trust region) with
dz_{i,tau+1} = A dz_{i,tau} + B du_{i,tau}, and each collision row p of a pair (i, j) becomes linear,

    c_{p,i}' dz_i + c_{p,j}' dz_j >= beta_p.

Every row is shared by its two vehicles: vehicle i owns a share y_{p,i} of it and a scaled multiplier u_{p,i}
(lambda_{p,i} = rho t_p, the copies kept in consensus), and the input bounds are split off the same way
(w_i, m_i with penalty rho_u). One ADMM iteration, in synchronous rounds, each vehicle reading only its own rows
and its neighbours' messages:

    1. local LQR   dz_i = argmin LQ_i + rho/2 sum_p (c_{p,i}' dz_i - y_{p,i} + u_{p,i})^2 + rho_u/2 |du_i - w_i + m_i|^2
    2. message     v_{p,i} = relax c_{p,i}' dz_i + (1 - relax) y_{p,i} + u_{p,i}
    3. local prox  t_p = clip((beta_p - v_{p,i} - v_{p,j}) / 2, 0, M / rho),   y_{p,i} = v_{p,i} + t_p
    4. local dual  u_{p,i} = -t_p;   w_i = clip(du_i + m_i, lo, hi),  m_i += du_i - w_i

(M: the exact l1 penalty per metre of row violation, `violation_penalty`; rho rebalanced every `adapt_every`
iterations). The outer loop re-linearises, line-searches the exact rollout on the merit J + M sum max(0, -h) and
shrinks the trust region (sigma) where no step is accepted.

Which function implements which:
  - f, A, B: `dynamics.linearize` (Jacobians of core/bicycle.step_state; `dynamics.step_jacobians` steps and
    linearises at once), input bounds `dynamics.steer_limit`, `dynamics.accel_floor`;
  - the warm start, each vehicle's own box-constrained iLQR on the tracking cost: `ilqr.solve_tracking`;
  - the collision rows h and their linearisation (c, beta), with our braking envelope: `collision.pair_values`,
    `collision.pair_rows_into` (record `collision.Geometry`);
  - step 1, the Riccati factorisation once per re-linearisation and the affine pass per iteration:
    `lqr.lqr_factor_into`, `lqr.bicycle_affine_into` (the Riccati step shared with the iLQR:
    `lqr.bicycle_q_expansion`; `lqr.lqr_affine_into` and `lqr.q_expansion` for any A, B);
  - steps 1-4: `consensus.admm_solve` (over the rows switched on: `consensus.active_rows`);
  - the re-linearisation loop (linearise, ADMM, line search, trust region, stopping): `sqp.relinearize`
    (record `sqp.AdmmParams`).

The traffic mechanisms that grew round this core (held vehicles, creep, back-off, the yielding and braking starts,
the safety net) are in planning/traffic/; the planner that composes them is planning/cooperative.py, and
docs/planner.md tells the story.
"""
