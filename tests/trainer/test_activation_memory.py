"""scripts/activation_memory.py: the per-image activation memory it reports, and its CLI."""
from __future__ import annotations

import torch

from auxdistill.config.schema import PolicyConfig
from auxdistill.model import ActorCritic
from tasks.observations import obs_shapes
from tests.script_modules import load_script

activation_memory = load_script("activation_memory")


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
    assert "rollout storage: " in out and "(ppo.depth_storage=int16_mm)" in out
    assert activation_memory.main(["obs=state"]) == 2
    assert "has no images" in capsys.readouterr().err
    assert activation_memory.main(["+ppo.lrr=1"]) == 2
    assert "ppo.lrr is not a config key" in capsys.readouterr().err


def test_rollout_storage_size_matches_a_hand_count():
    """Per env and step: state 20 + one-hot 6 float32, 8x8 depth as int16 (2 bytes each, or 4 as
    float32), 10 float32 action dims, 6 float32 scalars (log-prob, value, reward, final value,
    advantage, return), the long receptacle id, 5 bools; per env: h0, c0 (1 layer x 16) and the
    last value."""
    shapes = obs_shapes("depth", 6, 8)
    policy = PolicyConfig(hidden_size=16, num_layers=1)
    per_step = {"int16_mm": 26 * 4 + 64 * 2, "float32": 26 * 4 + 64 * 4}
    for storage, obs_bytes in per_step.items():
        expected = 5 * 3 * (obs_bytes + 10 * 4 + 6 * 4 + 8 + 5) + 3 * (2 * 16 * 4 + 4)
        assert activation_memory.rollout_storage_bytes(shapes, 3, 5, policy, storage) == expected
