"""Embedders: the offline default works with no download; open_clip builds without weights and loads a local
checkpoint (a tiny architecture the test writes, so it stays fast)."""

import json

import numpy as np
import pytest

from codrive_cli.memory.descriptor import DIMENSION
from codrive_cli.render import dispatch_view
from vlm_situation import make_context

HUMAN = ("Free vehicles (3): V0 at (0.0, 0.0) heading 0, V1 at (20.0, 0.0) heading 0.\n"
         "Waiting requests (2): R5 at (25.0, 0.0) waiting 12 s, R7 at (-20.0, 0.0) waiting 45 s.")
SIMILAR = ("Free vehicles (3): V0 at (2.0, 0.0) heading 0, V1 at (18.0, 0.0) heading 0.\n"
           "Waiting requests (2): R5 at (26.0, 0.0) waiting 10 s, R7 at (-21.0, 0.0) waiting 40 s.")
UNRELATED = "The recipe needs two eggs, flour and a pinch of salt; bake for twenty minutes."


def bev():
    image, _ = dispatch_view(make_context().world, (320, 240), 4.0, 1.4)
    return image


def test_offline_embedder_loads_without_network_and_ranks_related_text_higher(no_internet):
    from codrive_cli.memory.embedders import OfflineEmbedder

    embedder = OfflineEmbedder()  # a fresh load, under the network guard
    text = embedder.embed_texts([HUMAN, HUMAN, SIMILAR, UNRELATED])
    assert text.shape == (4, 384) and np.allclose(np.linalg.norm(text, axis=1), 1.0, atol=1e-5)
    assert text[0] @ text[1] == pytest.approx(1.0, abs=1e-5)
    assert text[0] @ text[2] > text[0] @ text[3] + 0.3
    image = embedder.embed_images([bev()])
    assert image.shape == (1, DIMENSION) and abs(np.linalg.norm(image) - 1.0) < 1e-5
    assert embedder.key == "offline-v1" and no_internet == []


def test_open_clip_default_architecture_builds_without_weights(no_internet):
    from codrive_cli.memory.embedders import OpenClipEmbedder

    embedder = OpenClipEmbedder("ViT-B-32", pretrained=None)
    image, text = embedder.embed_images([bev()]), embedder.embed_texts([HUMAN, UNRELATED])
    assert image.shape == (1, 512) and text.shape == (2, 512)
    assert np.allclose(np.linalg.norm(np.vstack([image, text]), axis=1), 1.0, atol=1e-5)
    assert embedder.key == "openclip-ViT-B-32-random" and no_internet == []


TINY = {"embed_dim": 32,
        "vision_cfg": {"image_size": 64, "layers": 1, "width": 64, "patch_size": 16, "head_width": 32},
        "text_cfg": {"context_length": 77, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 1}}


def test_open_clip_loads_a_local_checkpoint(tmp_path, no_internet):
    import open_clip
    import torch

    from codrive_cli.memory.embedders import OpenClipEmbedder

    config = tmp_path / "codrive-tiny-clip.json"
    config.write_text(json.dumps(TINY))
    open_clip.add_model_config(config)
    torch.manual_seed(0)
    reference = open_clip.create_model("codrive-tiny-clip").eval()
    checkpoint = tmp_path / "tiny.pt"
    torch.save({"state_dict": reference.state_dict()}, checkpoint)
    torch.manual_seed(1)  # a different random init, overwritten by the checkpoint
    loaded = OpenClipEmbedder("codrive-tiny-clip", pretrained=str(checkpoint), config=config)
    tokens = open_clip.get_tokenizer("codrive-tiny-clip")([HUMAN])
    with torch.no_grad():
        expected = reference.encode_text(tokens).numpy()
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert np.allclose(loaded.embed_texts([HUMAN]), expected, atol=1e-5)
    fresh = OpenClipEmbedder("codrive-tiny-clip", pretrained=None, config=config)
    assert not np.allclose(fresh.embed_texts([HUMAN]), expected, atol=1e-3)
    assert loaded.embed_images([bev()]).shape == (1, 32)
    assert loaded.key == "openclip-codrive-tiny-clip-tiny" and no_internet == []
