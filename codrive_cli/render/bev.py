"""Bird's-eye-view images for the VLM agents (OpenCV): a dispatch view and a grouping view.

World frame: the map's planar frame [m], x right, y up. Image frame: pixels, y down. A view has a fixed
scale (px_per_m); it centres on the action (the objects that matter for the question) and zooms out only
when the action would not fit. Vehicle states are rear-axle poses [x m, y m, theta rad, v m/s]; the box is
drawn `box_offset` metres ahead of the rear axle (half the wheelbase, as in the collision metric).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from codrive_cli.render import palette

FONT = cv2.FONT_HERSHEY_SIMPLEX
MIN_LANE_PX_FOR_LINES = 10     # lane markings and centrelines only when a lane is at least this wide [px]
MIN_VEHICLE_PX = (14.0, 7.0)   # vehicles stay visible when zoomed out: at least this long and wide [px]


@dataclass(frozen=True)
class View:
    """Affine map world [m] -> image [px]: u = (x - cx) s + W/2, v = H/2 - (y - cy) s."""

    center: tuple[float, float]  # [m]
    px_per_m: float
    width: int                   # [px]
    height: int                  # [px]

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """xy: (K, 2) [m] -> (K, 2) int32 [px]."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        u = (xy[:, 0] - self.center[0]) * self.px_per_m + 0.5 * self.width
        v = 0.5 * self.height - (xy[:, 1] - self.center[1]) * self.px_per_m
        return np.round(np.column_stack((u, v))).astype(np.int32)

    def world_bounds(self) -> tuple[float, float, float, float]:
        half_w, half_h = 0.5 * self.width / self.px_per_m, 0.5 * self.height / self.px_per_m
        return (self.center[0] - half_w, self.center[1] - half_h, self.center[0] + half_w, self.center[1] + half_h)


def fit_view(points: np.ndarray, size_px: tuple[int, int], px_per_m: float, margin_m: float = 20.0) -> View:
    """A view centred on the bounding box of `points` (K, 2) [m], at px_per_m unless the box does not fit."""
    width, height = int(size_px[0]), int(size_px[1])
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)]
    if not len(points):
        return View((0.0, 0.0), float(px_per_m), width, height)
    low, high = points.min(axis=0) - margin_m, points.max(axis=0) + margin_m
    span = np.maximum(high - low, 1e-6)
    scale = min(float(px_per_m), width / span[0], height / span[1])
    center = 0.5 * (low + high)
    return View((float(center[0]), float(center[1])), scale, width, height)


# --- layers -------------------------------------------------------------------------------------------------

def _offset_polyline(line: np.ndarray, offset: float) -> np.ndarray:
    """The polyline shifted `offset` metres to its left (K, 2)."""
    tangent = np.gradient(line, axis=0)
    norm = np.hypot(tangent[:, 0], tangent[:, 1])
    norm[norm == 0] = 1.0
    normal = np.column_stack((-tangent[:, 1], tangent[:, 0])) / norm[:, None]
    return line + offset * normal


def draw_roads(image: np.ndarray, view: View, lanes) -> None:
    """Grey lane surfaces, white lane markings outside junctions, thin centrelines (1 px)."""
    x0, y0, x1, y1 = view.world_bounds()
    visible = []
    for lane in lanes:
        line = np.asarray(lane.centerline, dtype=np.float64)
        pad = lane.width
        if len(line) < 2 or line[:, 0].max() < x0 - pad or line[:, 0].min() > x1 + pad \
                or line[:, 1].max() < y0 - pad or line[:, 1].min() > y1 + pad:
            continue
        visible.append((lane, line))
    for lane, line in visible:
        thickness = max(1, int(round(lane.width * view.px_per_m)))
        cv2.polylines(image, [view.to_px(line)], False, palette.ROAD, thickness, cv2.LINE_8)
    lane_px = min((lane.width for lane, _ in visible), default=0.0) * view.px_per_m
    if lane_px >= MIN_LANE_PX_FOR_LINES:  # zoomed far out, lines would bury the lanes
        for lane, line in visible:
            if not lane.in_junction:
                for side in (-0.5, 0.5):
                    edge = view.to_px(_offset_polyline(line, side * lane.width))
                    cv2.polylines(image, [edge], False, palette.LANE_MARKING, 1, cv2.LINE_8)
        for _, line in visible:
            cv2.polylines(image, [view.to_px(line)], False, palette.CENTRELINE, 1, cv2.LINE_8)


def _label(image: np.ndarray, text: str, anchor: tuple[int, int], scale: float) -> None:
    """White text with a black outline, centred above `anchor` (legible on any background)."""
    (w, h), _ = cv2.getTextSize(text, FONT, scale, 1)
    org = (int(anchor[0] - w / 2), int(anchor[1] - 4))
    cv2.putText(image, text, org, FONT, scale, palette.TEXT_OUTLINE, 3, cv2.LINE_AA)
    cv2.putText(image, text, org, FONT, scale, palette.TEXT, 1, cv2.LINE_AA)


def _text_height(scale: float) -> int:
    return cv2.getTextSize("V0", FONT, scale, 1)[0][1]


def draw_vehicle(image: np.ndarray, view: View, state: np.ndarray, length: float, width: float,
                 box_offset: float, colour: tuple[int, int, int], label: str, font_scale: float) -> None:
    """Oriented box, heading arrow and id label. state: (4,) [x m, y m, theta rad, v m/s]."""
    x, y, theta = float(state[0]), float(state[1]), float(state[2])
    length = max(length, MIN_VEHICLE_PX[0] / view.px_per_m)
    width = max(width, MIN_VEHICLE_PX[1] / view.px_per_m)
    heading = np.array([math.cos(theta), math.sin(theta)])
    normal = np.array([-heading[1], heading[0]])
    center = np.array([x, y]) + box_offset * heading
    corners = np.array([center + sl * 0.5 * length * heading + sw * 0.5 * width * normal
                        for sl, sw in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
    px = view.to_px(corners)
    cv2.fillConvexPoly(image, px, colour, cv2.LINE_8)
    cv2.polylines(image, [px], True, palette.TEXT_OUTLINE, 1, cv2.LINE_8)
    # heading arrow from the box centre past the front bumper
    tail, tip = view.to_px(np.array([center, center + (0.5 * length + max(0.6 * length, 10.0 / view.px_per_m))
                                     * heading]))
    cv2.arrowedLine(image, (int(tail[0]), int(tail[1])), (int(tip[0]), int(tip[1])), palette.ARROW, 2,
                    cv2.LINE_8, tipLength=0.4)
    # the label goes above the box, or below it when the arrow points up and would be hidden
    u = int(view.to_px(center)[0, 0])
    if heading[1] > 0.7:
        _label(image, label, (u, int(px[:, 1].max()) + _text_height(font_scale) + 6), font_scale)
    else:
        _label(image, label, (u, int(min(px[:, 1].min(), tip[1]))), font_scale)


def draw_request(image: np.ndarray, view: View, xy: np.ndarray, label: str, font_scale: float) -> None:
    """Red square (3 m, at least 10 px) with its id label."""
    half = max(1.5 * view.px_per_m, 5.0)
    u, v = view.to_px(xy)[0]
    corners = (int(u - half), int(v - half)), (int(u + half), int(v + half))
    cv2.rectangle(image, *corners, palette.REQUEST, -1, cv2.LINE_8)
    cv2.rectangle(image, *corners, palette.TEXT_OUTLINE, 1, cv2.LINE_8)
    _label(image, label, (int(u), int(v - half)), font_scale)


def draw_scale_bar(image: np.ndarray, view: View) -> None:
    """A bar of a round length in the bottom-left corner, so distances can be read off the image."""
    target_m = 0.2 * view.width / view.px_per_m
    length_m = max(m for m in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000) if m <= max(target_m, 1))
    u0, v0 = 15, view.height - 15
    u1 = u0 + int(round(length_m * view.px_per_m))
    cv2.line(image, (u0, v0), (u1, v0), palette.TEXT, 3, cv2.LINE_8)
    _label(image, f"{length_m} m", ((u0 + u1) // 2, v0 - 4), 0.5)


def _font_scale(view: View) -> float:
    return 0.5 if min(view.width, view.height) <= 700 else 0.6


# --- the two views ------------------------------------------------------------------------------------------

def dispatch_view(world, size_px: tuple[int, int], px_per_m: float, box_offset: float) -> tuple[np.ndarray, View]:
    """The dispatch BEV: free vehicles green, occupied yellow, other traffic orange, unassigned requests red.

    world: codrive_cli.dispatch.base.WorldView. Centred on the free vehicles and unassigned requests.
    Returns the (H, W, 3) uint8 BGR image and its view.
    """
    from codrive_cli.dispatch.base import FREE, SCRIPTED

    status = np.asarray(world.vehicle_status)
    states = np.asarray(world.vehicle_states, dtype=np.float64)
    action = np.vstack([states[status == FREE, :2], np.asarray(world.request_xy, dtype=np.float64).reshape(-1, 2)])
    view = fit_view(action if len(action) else states[:, :2], size_px, px_per_m)
    image = np.full((view.height, view.width, 3), palette.BACKGROUND, dtype=np.uint8)
    draw_roads(image, view, world.network.lanes)
    scale = _font_scale(view)
    for vid, state, code in zip(np.asarray(world.vehicle_ids), states, status):
        colour = palette.FREE if code == FREE else palette.SCRIPTED if code == SCRIPTED else palette.OCCUPIED
        draw_vehicle(image, view, state, world.vehicle_length, world.vehicle_width, box_offset, colour,
                     f"V{int(vid)}", scale)
    for rid, xy in zip(np.asarray(world.request_ids), np.asarray(world.request_xy)):
        draw_request(image, view, xy, f"R{int(rid)}", scale)
    draw_scale_bar(image, view)
    return image, view


def grouping_view(network, states: np.ndarray, vehicle_ids: np.ndarray, references: np.ndarray | None,
                  size_px: tuple[int, int], px_per_m: float, length: float, width: float,
                  box_offset: float) -> tuple[np.ndarray, View]:
    """The grouping BEV: every vehicle sky blue with id and heading, reference paths as thin lines.

    states: (N, 4) [x m, y m, theta rad, v m/s]; references: (N, H+1, 4) or None; network: has .lanes or None.
    """
    states = np.asarray(states, dtype=np.float64)
    points = states[:, :2] if references is None else np.vstack([states[:, :2], references[:, :, :2].reshape(-1, 2)])
    view = fit_view(points, size_px, px_per_m)
    image = np.full((view.height, view.width, 3), palette.BACKGROUND, dtype=np.uint8)
    if network is not None:
        draw_roads(image, view, network.lanes)
    if references is not None:
        for ref in references:
            cv2.polylines(image, [view.to_px(ref[:, :2])], False, palette.REFERENCE, 2, cv2.LINE_AA)
    scale = _font_scale(view)
    for vid, state in zip(np.asarray(vehicle_ids), states):
        draw_vehicle(image, view, state, length, width, box_offset, palette.SKY_BLUE, f"V{int(vid)}", scale)
    draw_scale_bar(image, view)
    return image, view


def encode_png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise ValueError("PNG encoding failed")
    return data.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    """PNG bytes -> (H, W, 3) uint8 BGR."""
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError("not a PNG image")
    return image
