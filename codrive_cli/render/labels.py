"""Label placement without overlap: each label goes next to its object where there is room, else farther out
on rings around it (the renderer joins those to their object by a leader line).

Boxes are pixel rectangles (u0, v0, u1, v1), u right, v down, u1 > u0, v1 > v0; two boxes intersect when their
interiors do (touching edges do not). Greedy, in the order given: earlier labels keep the better spots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GAP_PX = 2            # between an object and an adjacent label [px]
RING_STEP_PX = 12     # radial step between rings of farther positions [px]
RINGS = 12            # rings tried before giving up on avoiding other objects
ANGLES = 16           # positions per ring


@dataclass(frozen=True)
class PlacedLabel:
    text: str
    box: tuple[int, int, int, int]        # the label's rectangle [px]
    anchor: tuple[int, int, int, int]     # its object's rectangle [px]
    leader: bool                          # placed away from its object: draw a leader line


def intersects(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _hits(candidates: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """candidates (C, 4) against boxes (K, 4) -> (C,) bool: overlaps any interior."""
    if not len(boxes):
        return np.zeros(len(candidates), dtype=bool)
    c, b = candidates[:, None, :], boxes[None, :, :]
    return ((c[..., 0] < b[..., 2]) & (b[..., 0] < c[..., 2]) & (c[..., 1] < b[..., 3])
            & (b[..., 1] < c[..., 3])).any(axis=1)


def _candidates(anchor, w: int, h: int, rings: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Positions for a w x h label around the anchor box, adjacent ones first, then (with `rings`) rings
    farther out: boxes (C, 4) int and leader (C,) bool."""
    u0, v0, u1, v1 = anchor
    cu, cv = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    g = GAP_PX
    corners = [(cu - w / 2, v0 - g - h), (cu - w / 2, v1 + g), (u1 + g, cv - h / 2), (u0 - g - w, cv - h / 2),
               (u1 + g, v0 - g - h), (u0 - g - w, v0 - g - h), (u1 + g, v1 + g), (u0 - g - w, v1 + g)]
    if not rings:
        origin = np.floor(np.array(corners)).astype(np.int64)
        return np.column_stack((origin, origin + [w, h])), np.zeros(len(corners), dtype=bool)
    reach = 0.5 * math.hypot(u1 - u0, v1 - v0) + 0.5 * math.hypot(w, h) + g
    ring = np.repeat(np.arange(1, RINGS + 1), ANGLES)
    angle = -math.pi / 2 + 2 * math.pi * np.tile(np.arange(ANGLES), RINGS) / ANGLES + (ring % 2) * math.pi / ANGLES
    radius = reach + ring * RING_STEP_PX
    far = np.column_stack((cu + radius * np.cos(angle) - w / 2, cv + radius * np.sin(angle) - h / 2))
    origin = np.floor(np.vstack([np.array(corners), far])).astype(np.int64)
    boxes = np.column_stack((origin, origin + [w, h]))
    leader = np.arange(len(boxes)) >= len(corners)
    return boxes, leader


def place_labels(items, obstacles, size_px: tuple[int, int], reserved=()) -> list[PlacedLabel]:
    """Place labels that overlap neither each other nor `reserved` boxes, and preferably no obstacle.

    items: [(text, anchor box, (w, h) label size px)]; obstacles: (M, 4) boxes of every drawn object (labels
    avoid covering them where they can); reserved: boxes no label may touch (e.g. the scale bar);
    size_px: (W, H) of the image, labels stay inside it. A label that finds no free spot (a full image) takes
    its first in-image spot.
    """
    width, height = size_px
    obstacles = np.asarray(obstacles, dtype=np.int64).reshape(-1, 4)
    placed = np.asarray(reserved, dtype=np.int64).reshape(-1, 4)
    out = []
    for text, anchor, (w, h) in items:
        others = obstacles[~np.all(obstacles == np.asarray(anchor), axis=1)]
        for rings in (False, True):  # the adjacent spots first, the rings only when none of them is clear
            boxes, leader = _candidates(anchor, w, h, rings)
            inside = (boxes[:, 0] >= 0) & (boxes[:, 1] >= 0) & (boxes[:, 2] <= width) & (boxes[:, 3] <= height)
            boxes, leader = boxes[inside], leader[inside]
            if not len(boxes):
                boxes, leader = np.array([[0, 0, w, h]]), np.array([True])
            free = ~_hits(boxes, placed)
            clear = free & ~_hits(boxes, others)
            if clear.any():
                break
        pick = int(np.argmax(clear)) if clear.any() else int(np.argmax(free))  # argmax: the first True (or 0)
        box = tuple(int(a) for a in boxes[pick])
        placed = np.vstack([placed, np.asarray(box)[None, :]])
        out.append(PlacedLabel(text, box, tuple(int(a) for a in anchor), bool(leader[pick])))
    return out
