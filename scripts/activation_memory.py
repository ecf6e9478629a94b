"""How much memory backprop keeps per image for a policy, to size ppo.micro_batch_envs, and how
much the rollout storage takes.

    python scripts/activation_memory.py [overrides ...]      e.g. scale=paper, or policy=resnet50 obs=depth obs.camera_size=256

Composes the training config (any auxdistill-train overrides), builds its policy on CPU, runs one
forward pass over a few depth/RGB sequences with saved-tensor hooks and prints the bytes autograd
keeps per image (each tensor storage counted once). Backprop over a pass of N env sequences of
ppo.rollout_steps steps then keeps about N x rollout_steps x that, on top of the rollout storage,
whose exact size for the config's env count (ppo.depth_storage included) is printed last. The
numbers are the same on a GPU (same tensors); cuDNN workspaces come on top.
"""
from __future__ import annotations

import sys
from typing import Optional, Sequence

import torch


def saved_bytes_per_image(model, obs_shapes: dict, steps: int = 4, envs: int = 2) -> float:
    """Bytes of the tensors autograd saves for backward, per image, over a [steps, envs] pass."""
    obs = {k: torch.rand(steps, envs, *shape) for k, shape in obs_shapes.items()}
    seen, total = set(), [0]

    def pack(t: torch.Tensor):
        storage = t.untyped_storage()
        key = (storage.data_ptr(), storage.nbytes())
        if key not in seen:
            seen.add(key)
            total[0] += storage.nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        feat, _ = model.forward_seq(obs, model.initial_hidden(envs), torch.zeros(steps, envs, dtype=torch.bool))
        model.action_mean(feat).sum()
    return total[0] / (steps * envs)


def rollout_storage_bytes(obs_shapes: dict, num_envs: int, rollout_steps: int, policy, depth_storage: str) -> int:
    """Exact bytes of the trainer's rollout storage, built on the meta device (nothing allocated)."""
    from auxdistill.storage import RolloutStorage
    from tasks.api import ACTION_DIM

    dtypes = {k: torch.uint8 if k == "rgb" else torch.float32 for k in obs_shapes}
    st = RolloutStorage(rollout_steps, num_envs, obs_shapes, dtypes, ACTION_DIM, policy.num_layers,
                        policy.hidden_size, "meta", depth_storage)
    return st.nbytes()


def compose(overrides: Sequence[str]):
    """The validated, typed training config for auxdistill-train overrides."""
    from omegaconf import OmegaConf

    from auxdistill.config import validate
    from auxdistill.config.store import compose_config

    return OmegaConf.to_object(validate(compose_config(overrides)))


def main(argv: Optional[Sequence[str]] = None) -> int:
    from auxdistill.config.validate import total_envs
    from auxdistill.model import ActorCritic
    from tasks.observations import obs_shapes

    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    try:
        cfg = compose(argv)
    except Exception as exc:  # ConfigError or Hydra's override errors
        print(f"config error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    if cfg.obs.mode == "state":
        print("config error: obs.mode=state has no images; pass obs=depth or obs=rgb", file=sys.stderr)
        return 2
    shapes = obs_shapes(cfg.obs.mode, cfg.task.max_tasks, cfg.obs.camera_size)
    model = ActorCritic(shapes, 10, cfg.task.max_tasks, cfg.policy, cfg.ppo.popart_beta)
    per_image = saved_bytes_per_image(model, shapes)
    per_env = per_image * cfg.ppo.rollout_steps
    print(f"{cfg.policy.visual_encoder} (width {cfg.policy.visual_base_width}) on {cfg.obs.camera_size}x"
          f"{cfg.obs.camera_size} {cfg.obs.mode}: {per_image / 2**20:.1f} MiB per image, "
          f"{per_env / 2**30:.2f} GiB per env sequence of {cfg.ppo.rollout_steps} steps")
    micro = cfg.ppo.micro_batch_envs
    if micro:
        print(f"ppo.micro_batch_envs={micro}: about {micro * per_env / 2**30:.1f} GiB per pass")
    num_envs = total_envs(cfg)
    rollout = rollout_storage_bytes(shapes, num_envs, cfg.ppo.rollout_steps, cfg.policy, cfg.ppo.depth_storage)
    print(f"rollout storage: {rollout / 2**30:.2f} GiB for {num_envs} envs x {cfg.ppo.rollout_steps} steps "
          f"(ppo.depth_storage={cfg.ppo.depth_storage})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
