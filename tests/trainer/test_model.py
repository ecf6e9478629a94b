"""Policy shapes and sensor handling: encoder skipped in state mode, every ResNet depth works on
depth / RGB, values per task id, LSTM state reset at episode starts."""
import pytest
import torch

from auxdistill.config.schema import PolicyConfig
from auxdistill.model import ActorCritic
from tests.trainer.conftest import make_runner, tiny_cfg

K = 8


def _obs(T, B, shapes):
    out = {}
    for k, s in shapes.items():
        if k == "rgb":
            out[k] = torch.randint(0, 255, (T, B, *s), dtype=torch.uint8)
        elif k == "task_onehot":
            out[k] = torch.nn.functional.one_hot(torch.randint(0, K, (T, B)), K).float()
        else:
            out[k] = torch.rand(T, B, *s)
    return out


def test_state_mode_has_no_encoder():
    m = ActorCritic({"state": (20,), "task_onehot": (K,)}, 10, K, PolicyConfig(), 3e-4)
    assert m.encoder is None
    assert m.lstm.num_layers == 2 and m.log_std.shape == (10,)


@pytest.mark.parametrize("kind,key", [("resnet_small", "depth"), ("resnet18", "rgb"), ("resnet50", "depth")])
def test_visual_encoders(kind, key):
    shapes = {"state": (20,), "task_onehot": (K,), key: (1 if key == "depth" else 3, 32, 32)}
    cfg = PolicyConfig(visual_encoder=kind, visual_base_width=8, visual_feature_dim=16, hidden_size=12,
                       critic_hidden=12)
    m = ActorCritic(shapes, 10, K, cfg, 3e-4)
    assert m.encoder is not None
    T, B = 3, 2
    obs = _obs(T, B, shapes)
    feat, (h, c) = m.forward_seq(obs, m.initial_hidden(B), torch.zeros(T, B, dtype=torch.bool))
    assert feat.shape == (T, B, 12) and h.shape == (2, B, 12)
    assert m.action_mean(feat).shape == (T, B, 10)
    assert m.values_normalized(feat, obs["task_onehot"]).shape == (T, B, K)


def test_episode_start_resets_the_lstm_state():
    shapes = {"state": (5,), "task_onehot": (K,)}
    m = ActorCritic(shapes, 10, K, PolicyConfig(hidden_size=6, critic_hidden=6), 3e-4)
    T, B = 4, 3
    obs = _obs(T, B, shapes)
    starts = torch.zeros(T, B, dtype=torch.bool)
    starts[2, 1] = True
    h0 = (torch.randn(2, B, 6), torch.randn(2, B, 6))
    feat, _ = m.forward_seq(obs, h0, starts)
    # Slot 1 from t=2 on equals a fresh unroll of its last two steps from a zero state.
    fresh, _ = m.forward_seq({k: v[2:, 1:2] for k, v in obs.items()}, m.initial_hidden(1),
                             torch.zeros(2, 1, dtype=torch.bool))
    torch.testing.assert_close(feat[2:, 1:2], fresh)
    # The segmented unroll equals a step-by-step one.
    h = h0
    steps = []
    for t in range(T):
        f, h = m.forward_seq({k: v[t:t + 1] for k, v in obs.items()}, h, starts[t:t + 1])
        steps.append(f)
    torch.testing.assert_close(torch.cat(steps), feat)


def test_depth_observations_train_on_the_toy_env(tmp_path):
    cfg = tiny_cfg(["scale.total_steps=96", "obs=depth", "obs.camera_size=16",
                    "policy.visual_base_width=4", "policy.visual_feature_dim=8"])
    r = make_runner(cfg, tmp_path / "depth")
    r.run()
    assert r.model.encoder is not None and r.update == 1
