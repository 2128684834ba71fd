"""The BEV layout descriptor: unit vectors whose cosine falls as the scene's layout changes."""

from dataclasses import replace

import numpy as np

from codrive_cli.core.states import FREE, TO_PICKUP
from codrive_cli.memory.descriptor import DIMENSION, bev_descriptor
from codrive_cli.render import dispatch_view, palette
from vlm_situation import make_context


def descriptor(states, status, requests, size=(400, 300), px_per_m=4.0):
    world = replace(make_context().world, vehicle_ids=np.arange(len(states)), vehicle_states=np.asarray(states, float),
                    vehicle_status=np.asarray(status), request_ids=np.arange(len(requests)),
                    request_xy=np.asarray(requests, float))
    image, _ = dispatch_view(world, size, px_per_m, 1.4)
    return bev_descriptor(image)


SCENE = ([[-20, 0, 0, 0], [10, 0, 0, 0]], [FREE, FREE], [[30, 0], [-40, 0]])


def test_descriptor_is_a_unit_vector_and_deterministic():
    a, b = descriptor(*SCENE), descriptor(*SCENE)
    assert a.shape == (DIMENSION,) and a.dtype == np.float32
    assert abs(np.linalg.norm(a) - 1.0) < 1e-6
    assert np.array_equal(a, b)


def test_similarity_falls_with_the_size_of_the_change():
    base = descriptor(*SCENE)
    nudged = descriptor([[-18, 0, 0, 0], [10, 0, 0, 0]], *SCENE[1:])
    moved = descriptor([[25, 0, 0, 0], [10, 0, 0, 0]], *SCENE[1:])
    recoloured = descriptor(SCENE[0], [FREE, TO_PICKUP], SCENE[2])
    assert 1.0 > base @ nudged > base @ moved
    assert base @ recoloured < base @ nudged  # a free vehicle turning busy changes the scene


def test_the_same_scene_at_another_image_size_is_nearly_identical():
    assert descriptor(*SCENE) @ descriptor(*SCENE, size=(800, 600), px_per_m=8.0) > 0.99


def test_an_image_without_palette_colours_gives_the_zero_vector():
    blank = np.full((64, 64, 3), palette.BACKGROUND, dtype=np.uint8)
    assert not bev_descriptor(blank).any()
