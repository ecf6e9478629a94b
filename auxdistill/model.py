"""The policy: GroupNorm ResNet visual encoder (skipped in state mode), 2-layer LSTM over
[visual features, state sensors, task one-hot, and, where the obs has it, a linear embedding of
the previous action], Gaussian actor with a state-independent log-std,
and a 2-layer critic on [LSTM output, task one-hot] with one PopArt-normalised value per task id."""
from __future__ import annotations

import math
from typing import Dict, Tuple

import torch
from torch import nn

from auxdistill.config.schema import PolicyConfig
from auxdistill.envs.prev_action import PREV_ACTION_KEY  # embedded, not fed raw
from auxdistill.popart import PopArtHead

VISUAL_KEYS = ("depth", "rgb")
VECTOR_KEYS = ("state", "task_onehot", "target_onehot")
Hidden = Tuple[torch.Tensor, torch.Tensor]


def _gn(c: int) -> nn.GroupNorm:
    for g in (16, 8, 4, 2):
        if c % g == 0:
            return nn.GroupNorm(g, c)
    return nn.GroupNorm(1, c)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, planes: int, stride: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, planes, 3, stride, 1, bias=False), _gn(planes), nn.ReLU(inplace=True),
            nn.Conv2d(planes, planes, 3, 1, 1, bias=False), _gn(planes))
        self.skip = (nn.Identity() if stride == 1 and cin == planes else
                     nn.Sequential(nn.Conv2d(cin, planes, 1, stride, bias=False), _gn(planes)))

    def forward(self, x):
        return torch.relu(self.body(x) + self.skip(x))


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, planes: int, stride: int):
        super().__init__()
        out = planes * 4
        self.body = nn.Sequential(
            nn.Conv2d(cin, planes, 1, bias=False), _gn(planes), nn.ReLU(inplace=True),
            nn.Conv2d(planes, planes, 3, stride, 1, bias=False), _gn(planes), nn.ReLU(inplace=True),
            nn.Conv2d(planes, out, 1, bias=False), _gn(out))
        self.skip = (nn.Identity() if stride == 1 and cin == out else
                     nn.Sequential(nn.Conv2d(cin, out, 1, stride, bias=False), _gn(out)))

    def forward(self, x):
        return torch.relu(self.body(x) + self.skip(x))


RESNETS = {  # block, blocks per stage
    "resnet_small": (BasicBlock, (1, 1, 1)),
    "resnet18": (BasicBlock, (2, 2, 2, 2)),
    "resnet50": (Bottleneck, (3, 4, 6, 3)),
}


class ResNetEncoder(nn.Module):
    def __init__(self, in_channels: int, kind: str, base_width: int, feature_dim: int):
        super().__init__()
        if kind not in RESNETS:
            raise ValueError(f"unknown visual encoder {kind!r}; one of {sorted(RESNETS)}")
        block, counts = RESNETS[kind]
        w = base_width
        layers = [nn.Conv2d(in_channels, w, 3 if kind == "resnet_small" else 7,
                            2, 1 if kind == "resnet_small" else 3, bias=False), _gn(w),
                  nn.ReLU(inplace=True)]
        if kind != "resnet_small":
            layers.append(nn.MaxPool2d(3, 2, 1))
        cin = w
        for i, n in enumerate(counts):
            planes = w * (2 ** i)
            for j in range(n):
                layers.append(block(cin, planes, 2 if (j == 0 and i > 0) else 1))
                cin = planes * block.expansion
        layers += [nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(cin, feature_dim),
                   nn.ReLU(inplace=True)]
        self.net = nn.Sequential(*layers)

    def forward(self, x):
        return self.net(x)


class ActorCritic(nn.Module):
    def __init__(self, obs_shapes: Dict[str, tuple], action_dim: int, num_tasks_max: int,
                 cfg: PolicyConfig, popart_beta: float):
        super().__init__()
        self.visual_keys = [k for k in VISUAL_KEYS if k in obs_shapes]
        self.vector_keys = [k for k in VECTOR_KEYS if k in obs_shapes]
        self.num_tasks_max = num_tasks_max
        self.hidden_size = cfg.hidden_size
        self.num_layers = cfg.num_layers
        self._vector_widths = {k: int(math.prod(obs_shapes[k])) for k in self.vector_keys}
        in_dim = sum(self._vector_widths.values())
        if self.visual_keys:
            channels = sum(obs_shapes[k][0] for k in self.visual_keys)
            self.encoder = ResNetEncoder(channels, cfg.visual_encoder, cfg.visual_base_width,
                                         cfg.visual_feature_dim)
            in_dim += cfg.visual_feature_dim
        else:
            self.encoder = None
        self._visual_width = cfg.visual_feature_dim if self.encoder is not None else 0
        if PREV_ACTION_KEY in obs_shapes:
            self.prev_action_embed = nn.Linear(int(math.prod(obs_shapes[PREV_ACTION_KEY])), cfg.prev_action_embed)
            in_dim += cfg.prev_action_embed
        else:
            self.prev_action_embed = None
        self.lstm = nn.LSTM(in_dim, cfg.hidden_size, cfg.num_layers)
        self.actor_mean = nn.Linear(cfg.hidden_size, action_dim)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(cfg.init_log_std)))
        self.critic_body = nn.Sequential(nn.Linear(cfg.hidden_size + num_tasks_max, cfg.critic_hidden),
                                         nn.ReLU())
        self.value_head = PopArtHead(cfg.critic_hidden, num_tasks_max, popart_beta)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.orthogonal_(m.weight, math.sqrt(2))
                nn.init.zeros_(m.bias)
        nn.init.orthogonal_(self.actor_mean.weight, 0.01)
        nn.init.orthogonal_(self.value_head.linear.weight, 1.0)

    def initial_hidden(self, batch: int, device=None) -> Hidden:
        z = torch.zeros(self.num_layers, batch, self.hidden_size, device=device)
        return z, z.clone()

    def _embed(self, obs: Dict[str, torch.Tensor], lead: int) -> torch.Tensor:
        """obs tensors shaped [N, ...] (N = T*B flattened) -> LSTM input [N, D]."""
        parts = [obs[k].reshape(lead, -1).float() for k in self.vector_keys]
        if self.encoder is not None:
            imgs = []
            for k in self.visual_keys:
                x = obs[k].float()
                x = x / 255.0 if k == "rgb" else x.clamp(0.0, 10.0) / 10.0
                imgs.append(x.reshape(lead, *x.shape[-3:]))
            parts.insert(0, self.encoder(torch.cat(imgs, dim=1)))
        if self.prev_action_embed is not None:
            if PREV_ACTION_KEY not in obs:
                raise KeyError(f"this policy was built with obs.prev_action; the obs has no {PREV_ACTION_KEY!r}")
            parts.append(self.prev_action_embed(obs[PREV_ACTION_KEY].reshape(lead, -1).float()))
        return torch.cat(parts, dim=-1)

    @property
    def input_keys(self) -> list:
        """The obs keys the policy reads."""
        return self.vector_keys + self.visual_keys + ([PREV_ACTION_KEY] if self.prev_action_embed is not None else [])

    def embed_seq(self, obs: Dict[str, torch.Tensor]) -> torch.Tensor:
        """obs [T, B, ...] -> LSTM inputs [T, B, D] (visual features first, then the vectors, then
        the previous action's embedding)."""
        T, B = obs["task_onehot"].shape[:2]
        return self._embed({k: obs[k] for k in self.input_keys if k in obs}, T * B).view(T, B, -1)

    @property
    def task_onehot_slice(self) -> slice:
        """Where the task one-hot sits in the LSTM input (embed_seq's last dimension)."""
        start = self._visual_width
        for k in self.vector_keys:
            if k == "task_onehot":
                return slice(start, start + self._vector_widths[k])
            start += self._vector_widths[k]
        raise KeyError("the policy has no task_onehot input")

    def unroll(self, x: torch.Tensor, hidden: Hidden, starts: torch.Tensor):
        """LSTM over inputs x [T, B, D] from hidden ([L, B, H] x 2) before step 0; starts [T, B]
        (step t begins an episode: the hidden state is zeroed before it). Returns [T, B, H], hidden."""
        T, B = starts.shape
        h, c = hidden
        # Run the LSTM in segments between the time steps at which some slot restarts.
        # One host read for all the cut points, not one per time step (none for one step: acting).
        inner = (starts[1:].any(1).nonzero().flatten() + 1).tolist() if T > 1 else []
        cuts = [0] + inner + [T]
        outs = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            keep = (~starts[a]).to(x.dtype).view(1, B, 1)
            h, c = h * keep, c * keep
            out, (h, c) = self.lstm(x[a:b], (h, c))
            outs.append(out)
        return torch.cat(outs, 0), (h, c)

    def forward_seq(self, obs: Dict[str, torch.Tensor], hidden: Hidden, starts: torch.Tensor):
        """obs [T, B, ...], hidden ([L, B, H] x 2) before step 0, starts [T, B]. Returns LSTM
        outputs [T, B, H], hidden (see unroll)."""
        return self.unroll(self.embed_seq(obs), hidden, starts)

    def action_mean(self, feat: torch.Tensor) -> torch.Tensor:
        return self.actor_mean(feat)

    @torch.no_grad()
    def act(self, obs: Dict[str, torch.Tensor], hidden: Hidden, starts: torch.Tensor, info=None):
        """One evaluation step (auxdistill.evaluate.EvalPolicy): the action means [B, A] for obs
        [B, ...] (starts [B]: the slots that begin an episode) and the next hidden state."""
        feat, hidden = self.forward_seq({k: v[None] for k, v in obs.items()}, hidden, starts[None])
        return self.action_mean(feat[0]), hidden

    def action_std(self) -> torch.Tensor:
        return self.log_std.exp()

    def values_normalized(self, feat: torch.Tensor, onehot: torch.Tensor) -> torch.Tensor:
        """All K normalised values [..., K]."""
        return self.value_head(self.critic_body(torch.cat([feat, onehot], dim=-1)))

    def value(self, feat, onehot, task_ids):
        """(normalised, unnormalised) value of each step's own task id."""
        vn = self.values_normalized(feat, onehot).gather(-1, task_ids.unsqueeze(-1)).squeeze(-1)
        return vn, self.value_head.denormalize(vn, task_ids)

    def distribution(self, mean: torch.Tensor) -> torch.distributions.Normal:
        # No argument validation: a diverged policy's NaN/inf then reaches the loss, whose
        # finiteness check is the NaN stop (validation raised a ValueError carrying a tensor dump).
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)
