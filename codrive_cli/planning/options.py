"""Validated options of every planner, keyed by planner name (light: no numba, so the scenario schema can import it).

`scenario.planner.options` is checked against `PLANNER_OPTIONS[scenario.planner.name]` at load time. The options
are grouped into sections, the same in the YAML:

    planner:
      name: admm
      options:
        tracking: {Q: [1, 1, 20, 2]}     # the cost and the per-vehicle iLQR
        collision: {brake_normal: closest}
        admm: {rho: 20.0}                # the dual consensus ADMM and its re-linearisation loop
        creep: {after_s: 4.0}            # one section per traffic mechanism (docs/planner.md)
        backoff: {after_s: 10.0, distance_m: 10.0}

Weights are per-component diagonals; the cost is the authors' sum_k ||z_k - zref_k||^2_Q + ||u_k||^2_R. The keys
of the former flat form (e.g. `creep_after_s`) are rejected with their new place (`FLAT_KEYS`, `nest_options`).
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from codrive_cli.core.states import STANDING_SPEED


class _Options(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Tracking(_Options):
    """Tracking cost and the per-vehicle box-DDP iLQR (admm/ilqr.py)."""

    Q: tuple[float, float, float, float] = Field(
        (1.0, 1.0, 0.0, 0.1), description="diagonal weights on [x m, y m, theta rad, v m/s] (with frame 'path': "
        "[along, across, theta, v]) [1/unit^2]; default the authors' (1, 1, 0, 0.1)")
    R: tuple[float, float] = Field((10.0, 0.1), description="diagonal weights on [delta rad, a m/s^2] [1/unit^2]; "
                                   "default the authors' (10, 0.1)")
    frame: Literal["world", "path"] = Field(
        "world", description="frame of Q's position weights: world x and y (the authors', default), or along and "
        "across the reference heading, where an across weight above the along one makes falling behind (yielding) "
        "cheaper than leaving the lane (admm/ilqr.py)")
    max_iterations: int = Field(30, ge=1, le=1000, description="iLQR iteration cap per vehicle [-]; default 30")
    tolerance: float = Field(1e-6, gt=0, description="stop when the relative cost decrease is below this [-]; "
                             "default 1e-6")

    @property
    def path_frame(self) -> bool:
        return self.frame == "path"


class Collision(_Options):
    """The authors' collision model: ego as two circles, the other vehicle as an ellipse (admm/collision.py), and our
    braking envelope of the terminal states."""

    circle_offsets: tuple[float, float] = Field((2.68, -0.28), description="ego circle centres along the heading "
                                                "from the rear axle [m]; default (2.68, -0.28)")
    ellipse_semi_axes: tuple[float, float] = Field((4.275, 2.375), description="the other's ellipse (long, lat) "
                                                   "[m]; default (4.275, 2.375)")
    ellipse_offset: float | None = Field(
        None, description="the other's ellipse centre along its heading from its rear axle [m]; default (null) "
        "wheelbase / 2")
    safety_margin: float = Field(0.2, ge=0, description="required ||S R (p - p_j)|| - 1 [-]; default 0.2 (the "
                                 "authors' 0.1 misses oblique box overlaps, tests/planning/test_collision.py)")
    brake_decel: float = Field(4.0, ge=0, description="braking envelope of the terminal state [m/s^2]; 0 = off; "
                               "default 4")
    brake_samples: int = Field(5, ge=0, le=50, description="braking times checked by the envelope [-]; 0 = off; "
                               "default 5")
    brake_normal: Literal["terminal", "closest"] = Field(
        "terminal", description="the envelope's separating lines: normal to the ellipse at the terminal states "
        "(default), or at the braking paths' closest approach when that clears it (braking past a car parked "
        "alongside is then no conflict; admm/collision.py)")


class Admm(_Options):
    """The dual consensus ADMM (admm/consensus.py) inside the re-linearisation loop (admm/sqp.py), per interaction
    component."""

    rho: float = Field(20.0, gt=0, description="ADMM penalty on the coupling (collision) rows [1/m^2]; default 20")
    rho_input: float = Field(20.0, gt=0, description="ADMM penalty on the input-bound rows [-]; default 20")
    sigma: float = Field(1.0, ge=0, description="proximal weight on state steps (trust region; grows on failed "
                         "steps) [1/unit^2]; default 1")
    relaxation: float = Field(1.6, ge=1.0, lt=2.0, description="ADMM over-relaxation factor [-]; default 1.6")
    adapt_every: int = Field(25, ge=0, description="rebalance rho every this many ADMM iterations [-]; 0 = fixed "
                             "rho; default 25")
    iterations: int = Field(200, ge=1, le=100000, description="ADMM iteration cap per re-linearisation [-] (an "
                            "inexact inner solve: the line search and the next linearisation correct it); "
                            "default 200 (preset city: 50)")
    outer_iterations: int = Field(12, ge=1, le=1000, description="re-linearisation cap [-]; default 12")
    large_component: int = Field(8, ge=1, description="components with more moving vehicles than this are large "
                                 "[vehicles]; default 8")
    large_outer_iterations: int = Field(6, ge=1, le=1000, description="re-linearisation cap of large components "
                                        "[-] (dense queues; what they leave violated the safety net brakes); "
                                        "default 6")
    large_iterations: int = Field(50, ge=1, le=100000, description="ADMM iteration cap of large components [-]; "
                                  "default 50")
    stall_iterations: int = Field(3, ge=0, le=1000, description="stop re-linearising after this many iterations "
                                  "in a row that do not lower the worst row violation by 5 % while it exceeds "
                                  "violation_tolerance [-]; 0 = off; default 3")
    primal_tolerance: float = Field(1e-3, gt=0, description="stop ADMM when the max row residual is below this "
                                    "[m]; default 1e-3")
    dual_tolerance: float = Field(1e-3, gt=0, description="... and the max change of the row shares is below this "
                                  "[m]; default 1e-3")
    cost_tolerance: float = Field(1e-3, gt=0, description="stop re-linearising when the relative cost change is "
                                  "below this [-]; default 1e-3")
    violation_tolerance: float = Field(0.02, gt=0, description="... and the worst collision-row violation below "
                                       "this [m] (of a safety margin of ~0.85 m); default 0.02")
    violation_penalty: float = Field(1e4, gt=0, description="exact l1 penalty M per metre of row violation [1/m]; "
                                     "default 1e4")
    pair_cutoff: float = Field(15.0, gt=0, description="pairs get collision rows once within this distance [m]; "
                               "default 15")
    row_activation: float = Field(5.0, gt=0, description="rows clearer than this at the linearisation are off "
                                  "[m]; default 5")
    keep_feasible: bool = Field(True, description="a component whose iLQR plans violate none of its collision "
                                "rows keeps them without a solve: each is its own vehicle's optimum, so together "
                                "they are the component's (to the iLQR's tolerance); default true")
    interaction_distance: float = Field(
        20.0, gt=0, description="a subgraph is solved per component of warm-start plans this close at one step "
        "[m] (pairs across components are checked by the safety net); default 20")
    parallel: Literal["threads", "serial"] = Field("threads", description="solve components on all cores "
                                                   "(default) or one")


class Hold(_Options):
    """Held vehicles (traffic/safety.py): standing ones whose own plan is blocked hold still as obstacles for the
    cycle."""

    speed: float = Field(STANDING_SPEED, ge=0, description="a vehicle slower than this whose own plan is blocked "
                         f"holds still [m/s]; 0 = only parked ones; default {STANDING_SPEED}")


class Creep(_Options):
    """Creep (traffic/creep.py): a vehicle locked by standing ones edges past them at body clearance. Off by default."""

    after_s: float | None = Field(None, ge=0, description="a vehicle standing this long whose own plan is blocked "
                                  "only by standing vehicles creeps [s]; default null = off (the paper)")
    clearance: float = Field(0.5, gt=0, description="box gap a creeping (or backing) vehicle keeps to standing "
                             "ones [m]; default 0.5")
    plan: Literal["pursuit", "tracking"] = Field("pursuit", description="what a creeping vehicle drives: pure "
                                                 "pursuit of its path (default), or its tracking plan")
    speed: float = Field(2.0, gt=0, description="pursuit: top creeping speed [m/s]; default 2")
    accel: float = Field(1.0, gt=0, description="pursuit: creeping acceleration [m/s^2]; default 1")


class Backoff(_Options):
    """Back-off (traffic/backoff.py): a vehicle whose body blocks a locked partner reverses straight to let it through,
    with the cars queued behind it, then yields. Off by default: no vehicle reverses."""

    after_s: float | None = Field(None, ge=0, description="a vehicle standing this long whose body blocks a "
                                  "locked partner backs off [s]; default null = off (the paper)")
    distance_m: float = Field(5.0, gt=0, description="most a vehicle reverses per lock [m]; default 5")
    queue: int = Field(3, ge=1, le=10, description="most vehicles that reverse together: the one backing off and "
                       "the cars queued straight behind it, where its way back runs into them [vehicles]; 1 = "
                       "alone; default 3")
    speed: float = Field(1.0, gt=0, description="top reversing speed [m/s]; default 1")
    accel: float = Field(2.0, gt=0, description="acceleration and braking while reversing [m/s^2]; default 2")
    yield_s: float = Field(6.0, ge=0, description="after backing off a vehicle stands this long (it may neither "
                           "drive on nor creep), so the one it made room for goes first [s]; default 6")


class YieldStart(_Options):
    """The yielding start of the re-linearisation loop (traffic/starts.py)."""

    enabled: bool = Field(False, description="where tracking plans conflict, also solve from a start in which one "
                          "car of every conflicting pair gives way (the follower, else the later to arrive), and "
                          "keep the better result: symmetric pairs otherwise stay symmetric; default false")


class GroupConflicts(_Options):
    """Conflicting tracking plans share a subgraph (cooperative.py)."""

    enabled: bool = Field(False, description="two moving vehicles whose tracking plans violate their collision "
                          "rows (braking envelope included) share a subgraph, whatever the rule grouping says; "
                          "default false")


class SafetyNet(_Options):
    """The safety net after planning (traffic/safety.py)."""

    enabled: bool = Field(True, description="brake the vehicles of pairs still violated after planning, and union "
                          "external (VLM) groupings with the rule grouping; default true")
    tolerance: float = Field(0.05, gt=0, description="row violation beyond which the net brakes [m]; default 0.05")


class RuleNet(_Options):
    """The rule grouping under external ones (grouping.with_rule_net)."""

    enabled: bool = Field(True, description="union external (VLM) groupings with the rule grouping; default true")


class Ipopt(_Options):
    """The centralized reference solve: CasADi + IPOPT per interaction component (centralized.py)."""

    interaction_distance: float = Field(30.0, gt=0, description="as for admm: solve per interaction component "
                                        "[m]; default 30")
    pair_cutoff: float = Field(30.0, gt=0, description="pairs whose warm starts come this close get rows [m]; "
                               "default 30")
    max_iter: int = Field(500, ge=1, description="IPOPT iteration cap [-]; default 500")
    tol: float = Field(1e-6, gt=0, description="IPOPT tolerance [-]; default 1e-6")


_TRACKING = {"Q": "tracking.Q", "R": "tracking.R", "tracking_frame": "tracking.frame",
             "max_iterations": "tracking.max_iterations", "tolerance": "tracking.tolerance"}
_COLLISION = {key: f"collision.{key}" for key in ("circle_offsets", "ellipse_semi_axes", "ellipse_offset",
                                                   "safety_margin", "brake_decel", "brake_samples", "brake_normal")}
FLAT_KEYS: dict[str, dict[str, str]] = {
    "independent": _TRACKING,
    "admm": {
        **_TRACKING, **_COLLISION,
        **{key: f"admm.{key}" for key in ("rho", "rho_input", "sigma", "relaxation", "adapt_every",
                                           "outer_iterations", "large_component", "large_outer_iterations",
                                           "stall_iterations", "primal_tolerance", "dual_tolerance",
                                           "cost_tolerance", "violation_tolerance", "violation_penalty",
                                           "pair_cutoff", "row_activation", "interaction_distance", "parallel")},
        "admm_iterations": "admm.iterations", "large_admm_iterations": "admm.large_iterations",
        "hold_speed": "hold.speed",
        "creep_after_s": "creep.after_s", "creep_clearance": "creep.clearance", "creep_plan": "creep.plan",
        "creep_speed": "creep.speed", "creep_accel": "creep.accel",
        "backoff_after_s": "backoff.after_s", "backoff_m": "backoff.distance_m", "backoff_queue": "backoff.queue",
        "backoff_speed": "backoff.speed", "backoff_accel": "backoff.accel", "backoff_yield_s": "backoff.yield_s",
        "yield_start": "yield_start.enabled", "group_conflicts": "group_conflicts.enabled",
        "safety_net": "safety_net.enabled", "fallback_tolerance": "safety_net.tolerance",
    },
    "centralized": {
        **_TRACKING, **_COLLISION,
        "interaction_distance": "ipopt.interaction_distance", "pair_cutoff": "ipopt.pair_cutoff",
        "ipopt_max_iter": "ipopt.max_iter", "ipopt_tol": "ipopt.tol", "safety_net": "safety_net.enabled",
    },
}
"""The keys of the former flat options, per planner, and their places in the sections (planner.options.<place>).
A key that names a section now (`safety_net`) is flat only where its value is not a mapping."""


def flat_keys(planner: str, options: dict) -> dict[str, str]:
    """The keys of `options` (a planner's options mapping) in the former flat form, each with its new place."""
    table = FLAT_KEYS.get(planner, {})
    return {key: table[key] for key, value in options.items()
            if key in table and not (table[key].split(".")[0] == key and isinstance(value, dict))}


def nest_options(planner: str, options: dict) -> dict:
    """Options in the former flat form (or partly so) rewritten into their sections, e.g. {"creep_after_s": 4.0}
    -> {"creep": {"after_s": 4.0}}; keys already in sections are kept."""
    moved = flat_keys(planner, options)
    out: dict[str, Any] = {key: (dict(value) if isinstance(value, dict) else value)
                           for key, value in options.items() if key not in moved}
    for key, place in moved.items():
        section, field = place.split(".")
        out.setdefault(section, {})[field] = options[key]
    return out


class _PlannerOptions(_Options):
    planner: ClassVar[str]

    @model_validator(mode="before")
    @classmethod
    def _no_flat_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            moved = flat_keys(cls.planner, data)
            if moved:
                raise ValueError("options are grouped into sections: " + "; ".join(
                    f"planner.options.{key} is now planner.options.{place}" for key, place in moved.items()))
        return data


class IndependentOptions(_PlannerOptions):
    """`independent`: each vehicle tracks its own reference, no coordination (the baseline)."""

    planner: ClassVar[str] = "independent"
    tracking: Tracking = Field(default_factory=Tracking, description="tracking cost and the per-vehicle iLQR")


class AdmmOptions(_PlannerOptions):
    """`admm`: per-subgraph dual consensus ADMM on the linearised OCP, inside a re-linearisation loop, behind the
    traffic mechanisms (hold, creep, backoff, yield_start, group_conflicts, safety_net)."""

    planner: ClassVar[str] = "admm"
    tracking: Tracking = Field(default_factory=Tracking, description="tracking cost and the per-vehicle iLQR")
    collision: Collision = Field(default_factory=Collision, description="the collision model and braking envelope")
    admm: Admm = Field(default_factory=Admm, description="the dual consensus ADMM and its re-linearisation loop")
    hold: Hold = Field(default_factory=Hold, description="standing, blocked vehicles hold still")
    creep: Creep = Field(default_factory=Creep, description="locked vehicles creep past standing ones (off)")
    backoff: Backoff = Field(default_factory=Backoff, description="locking vehicles back off (off)")
    yield_start: YieldStart = Field(default_factory=YieldStart, description="the yielding start (off)")
    group_conflicts: GroupConflicts = Field(default_factory=GroupConflicts,
                                            description="conflicting plans share a subgraph (off)")
    safety_net: SafetyNet = Field(default_factory=SafetyNet, description="brake what planning left violated (on)")


class CentralizedOptions(_PlannerOptions):
    """`centralized`: one CasADi + IPOPT solve of each subgraph's OCP (reference solver; needs casadi)."""

    planner: ClassVar[str] = "centralized"
    tracking: Tracking = Field(default_factory=Tracking, description="tracking cost and the iLQR warm start")
    collision: Collision = Field(default_factory=Collision, description="the collision model and braking envelope")
    ipopt: Ipopt = Field(default_factory=Ipopt, description="the IPOPT solve per interaction component")
    safety_net: RuleNet = Field(default_factory=RuleNet, description="the rule grouping under external ones (on)")


PLANNER_OPTIONS: dict[str, type[_PlannerOptions]] = {
    "independent": IndependentOptions,
    "admm": AdmmOptions,
    "centralized": CentralizedOptions,
}


def collision_options(planner) -> Collision:
    """The collision model of a scenario's `planner` section (its planner's defaults where it has none)."""
    options = PLANNER_OPTIONS[planner.name].model_validate(dict(planner.options or {}))
    return getattr(options, "collision", Collision())
