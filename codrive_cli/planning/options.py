"""Validated options of every planner, keyed by planner name (light: no numba, so the scenario schema can import it).

`scenario.planner.options` is checked against `PLANNER_OPTIONS[scenario.planner.name]` at load time. Weights are
per-component diagonals; the cost is the authors' sum_k ||z_k - zref_k||^2_Q + ||u_k||^2_R.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from codrive_cli.core.states import STANDING_SPEED


class _Options(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class TrackingOptions(_Options):
    """Tracking cost and the per-vehicle iLQR."""

    Q: tuple[float, float, float, float] = Field((1.0, 1.0, 0.0, 0.1), description="diag weights on [x, y, theta, v]"
                                                 " (with tracking_frame 'path': [along, across, theta, v])")
    tracking_frame: Literal["world", "path"] = Field(
        "world", description="frame of Q's position weights: world x and y (the authors'), or along and across the "
        "reference heading, where an across weight above the along one makes falling behind (yielding) cheaper "
        "than leaving the lane (ilqr.py)")
    R: tuple[float, float] = Field((10.0, 0.1), description="diag weights on [delta, a]")
    max_iterations: int = Field(30, ge=1, le=1000, description="iLQR iteration cap per vehicle")
    tolerance: float = Field(1e-6, gt=0, description="stop when the relative cost decrease is below this")

    @property
    def path_frame(self) -> bool:
        return self.tracking_frame == "path"


class IndependentOptions(TrackingOptions):
    """`independent`: each vehicle tracks its own reference, no coordination (baseline)."""


class CollisionOptions(_Options):
    """The authors' collision model: ego as two circles, the other vehicle as an ellipse (DESIGN §2)."""

    circle_offsets: tuple[float, float] = Field((2.68, -0.28), description="ego circle centres along heading [m]")
    ellipse_semi_axes: tuple[float, float] = Field((4.275, 2.375), description="other's ellipse [m] (long, lat)")
    ellipse_offset: float | None = Field(
        None, description="other's ellipse centre along its heading from its rear axle [m]; default wheelbase / 2")
    safety_margin: float = Field(0.2, ge=0, description="required ||S R (p - p_j)|| - 1 [-]; the authors' 0.1 "
                                 "misses oblique box overlaps (tests/planning/test_collision.py)")
    brake_decel: float = Field(4.0, ge=0, description="braking envelope of the terminal state [m/s^2]; 0 = off")
    brake_samples: int = Field(5, ge=0, le=50, description="braking times checked by the envelope; 0 = off")
    brake_normal: Literal["terminal", "closest"] = Field(
        "terminal", description="the envelope's separating lines: normal to the ellipse at the terminal states, or "
        "at the braking paths' closest approach when that clears it (braking past a car parked alongside is then "
        "no conflict; collision.py)")


class AdmmOptions(TrackingOptions, CollisionOptions):
    """`admm`: per-subgraph dual consensus ADMM on the linearised OCP, inside a re-linearisation loop."""

    rho: float = Field(20.0, gt=0, description="ADMM penalty on the coupling (collision) rows")
    rho_input: float = Field(20.0, gt=0, description="ADMM penalty on the input-bound rows")
    sigma: float = Field(1.0, ge=0, description="proximal weight on state steps (trust region; grows on failed steps)")
    relaxation: float = Field(1.6, ge=1.0, lt=2.0, description="ADMM over-relaxation factor")
    adapt_every: int = Field(25, ge=0, description="rebalance rho every this many ADMM iterations; 0 = fixed rho")
    admm_iterations: int = Field(200, ge=1, le=100000, description="ADMM iteration cap per re-linearisation (an "
                                 "inexact inner solve: the line search and the next linearisation correct it)")
    outer_iterations: int = Field(12, ge=1, le=1000, description="re-linearisation cap")
    large_component: int = Field(8, ge=1, description="components with more moving vehicles than this are large")
    large_outer_iterations: int = Field(6, ge=1, le=1000, description="re-linearisation cap of large components "
                                        "(dense queues; what they leave violated the safety net brakes)")
    large_admm_iterations: int = Field(50, ge=1, le=100000, description="ADMM iteration cap of large components")
    stall_iterations: int = Field(3, ge=0, le=1000, description="stop re-linearising after this many iterations "
                                  "in a row that do not lower the worst row violation by 5 % while it exceeds "
                                  "violation_tolerance; 0 = off")
    primal_tolerance: float = Field(1e-3, gt=0, description="stop ADMM when max row residual is below this [m]")
    dual_tolerance: float = Field(1e-3, gt=0, description="... and the max change of the row shares is below this [m]")
    cost_tolerance: float = Field(1e-3, gt=0, description="stop re-linearising when the relative cost change < this")
    violation_tolerance: float = Field(0.02, gt=0, description="... and the worst collision-row violation < this [m] "
                                       "(of a safety margin of ~0.85 m)")
    violation_penalty: float = Field(1e4, gt=0, description="exact l1 penalty M per metre of row violation")
    pair_cutoff: float = Field(15.0, gt=0, description="pairs get collision rows once within this distance [m]")
    row_activation: float = Field(5.0, gt=0, description="rows clearer than this at the linearisation are off [m]")
    group_conflicts: bool = Field(False, description="two moving vehicles whose tracking plans violate their "
                                  "collision rows (braking envelope included) share a subgraph, whatever the rule "
                                  "grouping says")
    interaction_distance: float = Field(
        20.0, gt=0, description="a subgraph is solved per component of warm-start plans this close at one step [m] "
        "(pairs across components are checked by the safety net)")
    yield_start: bool = Field(False, description="where tracking plans conflict, also solve from a start in which one "
                              "car of every conflicting pair gives way (the follower, else the later to arrive), and "
                              "keep the better result: symmetric pairs otherwise stay symmetric (sqp.py)")
    parallel: Literal["threads", "serial"] = Field("threads", description="solve subgraphs on all cores or one")
    hold_speed: float = Field(STANDING_SPEED, ge=0, description="a vehicle slower than this [m/s] whose own plan is blocked "
                              "holds still as an obstacle for the cycle (safety.py); 0 = only parked ones")
    safety_net: bool = Field(True, description="brake the vehicles of pairs still violated after planning, and "
                             "union external (VLM) groupings with the rule grouping")
    fallback_tolerance: float = Field(0.05, gt=0, description="row violation [m] beyond which the net brakes")
    creep_after_s: float | None = Field(None, ge=0, description="a vehicle standing this long [s] whose own plan "
                                        "is blocked only by standing vehicles edges past them at body clearance "
                                        "(creep.py); null = off (the paper)")
    creep_clearance: float = Field(0.5, gt=0, description="box gap [m] a creeping vehicle keeps to standing ones")
    creep_plan: Literal["pursuit", "tracking"] = Field("pursuit", description="what a creeping vehicle drives: "
                                                      "pure pursuit of its path, or its tracking plan (creep.py)")
    creep_speed: float = Field(2.0, gt=0, description="pursuit: top creeping speed [m/s]")
    creep_accel: float = Field(1.0, gt=0, description="pursuit: creeping acceleration [m/s^2]")
    backoff_after_s: float | None = Field(None, ge=0, description="a vehicle standing this long [s] whose body "
                                          "blocks a locked partner backs off straight to let it through "
                                          "(backoff.py); null = off: no vehicle reverses (the paper)")
    backoff_m: float = Field(5.0, gt=0, description="most a vehicle reverses per lock [m]")
    backoff_queue: int = Field(3, ge=1, le=10, description="most vehicles that reverse together: the one backing "
                               "off and the cars queued straight behind it, where its way back runs into them "
                               "(backoff.py); 1 = alone")
    backoff_speed: float = Field(1.0, gt=0, description="top reversing speed [m/s]")
    backoff_accel: float = Field(2.0, gt=0, description="acceleration and braking while reversing [m/s^2]")
    backoff_yield_s: float = Field(6.0, ge=0, description="after backing off a vehicle stands for this long "
                                   "[s] (it may neither drive on nor creep), so the one it made room for goes first")


class CentralizedOptions(TrackingOptions, CollisionOptions):
    """`centralized`: one CasADi + IPOPT solve of each subgraph's OCP (reference solver; needs casadi)."""

    interaction_distance: float = Field(30.0, gt=0, description="as for admm: solve per interaction component [m]")
    pair_cutoff: float = Field(30.0, gt=0, description="pairs whose warm starts come this close get rows [m]")
    safety_net: bool = Field(True, description="union external (VLM) groupings with the rule grouping")
    ipopt_max_iter: int = Field(500, ge=1)
    ipopt_tol: float = Field(1e-6, gt=0)


PLANNER_OPTIONS: dict[str, type[_Options]] = {
    "independent": IndependentOptions,
    "admm": AdmmOptions,
    "centralized": CentralizedOptions,
}
