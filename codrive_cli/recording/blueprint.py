"""The viewer layout an episode recording opens with: map | BEV images, dialogues, logs | metric plots."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

# entity roots, shared with the recorder
MAP_ROOT = "world"
BEV_ROOT = "bev"
DIALOGUE_ROOT = "dialogue"
LOG_ROOT = "log"
METRICS_ROOT = "metrics"
PLANNER_ROOT = "planner"
RATE_METRICS = ("response_rate", "completion_rate")
ROUTE_RADIUS_M = 0.3   # line strips without their own radii (the routes) are drawn this wide


def episode_blueprint(bounds: tuple[float, float, float, float]) -> rrb.Blueprint:
    """bounds: (xmin, ymin, xmax, ymax) [m] of the map; the map view starts looking straight down on it."""
    xmin, ymin, xmax, ymax = bounds
    cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
    height = 1.1 * max(xmax - xmin, ymax - ymin, 10.0)
    top_down = rrb.EyeControls3D(position=(cx, cy - 0.05 * height, height), look_target=(cx, cy, 0.0),
                                 eye_up=(0.0, 0.0, 1.0))
    rates = [f"+ {METRICS_ROOT}/{name}" for name in RATE_METRICS]
    others = [f"+ {METRICS_ROOT}/**"] + [f"- {METRICS_ROOT}/{name}" for name in RATE_METRICS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=MAP_ROOT, name="Map", eye_controls=top_down, line_grid=False,
                              defaults=[rr.LineStrips3D.from_fields(radii=ROUTE_RADIUS_M)]),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.Spatial2DView(origin=f"{BEV_ROOT}/dispatch", name="BEV dispatch"),
                    rrb.Spatial2DView(origin=f"{BEV_ROOT}/grouping", name="BEV grouping"),
                ),
                rrb.Tabs(
                    rrb.TextDocumentView(origin=f"{DIALOGUE_ROOT}/dispatch", name="Dispatch dialogue"),
                    rrb.TextDocumentView(origin=f"{DIALOGUE_ROOT}/grouping", name="Grouping dialogue"),
                    rrb.TextLogView(origin=LOG_ROOT, name="Events"),
                ),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin="/", contents=rates, name="RR(t), CR(t)"),
                    rrb.TimeSeriesView(origin="/", contents=others, name="Metrics"),
                    rrb.TimeSeriesView(origin=PLANNER_ROOT, name="Planner"),
                ),
                row_shares=[2, 2, 1.5],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )
