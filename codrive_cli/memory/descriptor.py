"""A structural descriptor of a BEV image: where the roads, free vehicles, occupied vehicles and requests are.

Our BEVs are drawn with a fixed palette (codrive_cli.render.palette), so every pixel's class is known exactly.
For each class, the share of its pixels in the cells of a spatial pyramid (1x1, 2x2, 4x4, 8x8 cells over the
image) is taken, square-rooted (Hellinger) and normalised; the class blocks are weighted and concatenated.
The cosine of two descriptors is then a weighted mean of per-class layout similarities: two dispatch scenes
are close when free vehicles and requests sit in similar places of the view on a similar road layout, which is
what the dispatch decision depends on. Independent of image size; needs no weights.
"""

from __future__ import annotations

import cv2
import numpy as np

from codrive_cli.render.palette import CLASS_COLOURS

PYRAMID = (1, 2, 4, 8)
CLASS_WEIGHTS = {"road": 0.5, "free": 1.0, "occupied": 0.7, "request": 1.0, "vehicle": 1.0}
CELLS = sum(n * n for n in PYRAMID)
DIMENSION = CELLS * len(CLASS_COLOURS)
_BASE = max(PYRAMID) * 8  # masks are area-averaged to BASE x BASE before pooling


def class_masks(image: np.ndarray) -> dict[str, np.ndarray]:
    """image: (H, W, 3) uint8 BGR -> {class: (H, W) bool}."""
    pixels = image.astype(np.int32)
    packed = (pixels[:, :, 0] << 16) | (pixels[:, :, 1] << 8) | pixels[:, :, 2]
    masks = {}
    for name, colours in CLASS_COLOURS.items():
        codes = [(b << 16) | (g << 8) | r for b, g, r in colours]
        masks[name] = np.isin(packed, codes)
    return masks


def bev_descriptor(image: np.ndarray) -> np.ndarray:
    """(DIMENSION,) float32 unit vector (all zeros for an image with none of the palette colours)."""
    blocks = []
    for name, mask in class_masks(image).items():
        share = cv2.resize(mask.astype(np.float32), (_BASE, _BASE), interpolation=cv2.INTER_AREA)
        levels = []
        for n in PYRAMID:
            step = _BASE // n
            cells = share.reshape(n, step, n, step).mean(axis=(1, 3))
            levels.append(cells.ravel())
        block = np.sqrt(np.concatenate(levels))
        norm = np.linalg.norm(block)
        blocks.append(CLASS_WEIGHTS[name] * block / norm if norm > 0 else block)
    vector = np.concatenate(blocks).astype(np.float32)
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 0 else vector
