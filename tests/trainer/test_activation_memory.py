"""scripts/activation_memory.py: the per-image activation memory it reports, and its CLI."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import torch

from auxdistill.config.schema import PolicyConfig
from auxdistill.model import ActorCritic
from tasks.observations import obs_shapes

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("activation_memory", ROOT / "scripts" / "activation_memory.py")
activation_memory = importlib.util.module_from_spec(spec)
spec.loader.exec_module(activation_memory)


def test_conv_activations_grow_with_the_pixels():
    """Per image, the saved bytes are a fixed part (LSTM, heads) plus a part proportional to the
    image area (the ResNet's feature maps): doubling the side quadruples the growth."""
    sizes = {}
    for side in (32, 64, 128):
        torch.manual_seed(0)
        shapes = obs_shapes("depth", 4, side)
        model = ActorCritic(shapes, 10, 4, PolicyConfig(hidden_size=16, critic_hidden=16), 3e-4)
        sizes[side] = activation_memory.saved_bytes_per_image(model, shapes)
    growth = (sizes[128] - sizes[64]) / (sizes[64] - sizes[32])
    assert 3.9 < growth < 4.1
    assert sizes[32] > 32 * 32 * 4  # the float32 input image itself is among the saved tensors


def test_cli_prints_per_image_and_per_pass_memory(capsys):
    assert activation_memory.main(["obs=depth", "obs.camera_size=32", "ppo.micro_batch_envs=2"]) == 0
    out = capsys.readouterr().out
    assert "resnet_small (width 16) on 32x32 depth:" in out and "MiB per image" in out
    assert "ppo.micro_batch_envs=2: about" in out
    assert activation_memory.main(["obs=state"]) == 2
    assert "has no images" in capsys.readouterr().err
    assert activation_memory.main(["+ppo.lrr=1"]) == 2
    assert "ppo.lrr is not a config key" in capsys.readouterr().err
