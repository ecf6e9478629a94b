"""How close does a policy's end-effector get to the object? A diagnostic for pick-type tasks that
succeed 0% of the time: it separates "never finds the object" from "arrives but never grasps".

    .venv/bin/python scripts/closest_approach.py CHECKPOINT_OR_RUN_DIR [--episodes 10] [--split eval]
        [--sampled] [--seed 1000]

Runs the checkpoint's main task in the world it was trained in (its world rules; state
observations, one env, deterministic actions unless --sampled) and prints, per episode, the
ee-object distance at the start, the closest it got, and whether the object was picked; then the
median closest approach, beside the grasp radius (tasks.world.GRASP_DIST).
"""
from __future__ import annotations

import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import torch
from omegaconf import MISSING

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
PROG = "scripts/closest_approach.py"


@dataclass
class Approach:
    start: float  # ee-object distance after the reset (m)
    closest: float  # smallest ee-object distance over the episode (m)
    picked: bool
    steps: int


def ee_object_distance(world) -> float:
    from tasks.world.progress import DISTANCE_FNS as DISTANCES

    return float(DISTANCES["ee_obj"](world)[0])


def run_episode(model, env, seed: int, gen: Optional[torch.Generator] = None) -> Approach:
    """One episode of `model` (deterministic; sampled where a generator is given) on a
    single-env world."""
    from tasks.observations import to_contract_obs

    world = env.unwrapped
    obs, _ = env.reset(seed=seed)
    hidden = model.initial_hidden(1)
    starts = torch.ones(1, 1, dtype=torch.bool)
    start = best = ee_object_distance(world)
    picked, done, steps = False, False, 0
    while not done:
        o = to_contract_obs(obs)
        with torch.no_grad():
            feat, hidden = model.forward_seq({k: v[None] for k, v in o.items()}, hidden, starts)
            action = model.action_mean(feat[0])
            if gen is not None:
                action = action + model.log_std.exp() * torch.randn(action.shape, generator=gen)
        starts[:] = False
        obs, _, term, trunc, _ = env.step(action.clamp(-1.0, 1.0))
        steps += 1
        best = min(best, ee_object_distance(world))
        picked |= bool(world.picked[0])
        done = bool(term) or bool(trunc)
    return Approach(start, best, picked, steps)


@dataclass
class ApproachOptions:
    checkpoint: str = MISSING  # a checkpoint file or a run directory, positional
    episodes: int = 10
    split: str = "eval"  # train or eval
    sampled: bool = False  # sample actions instead of the mean
    seed: int = 1000


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Bad options exit with status 2 through SystemExit; a missing checkpoint returns 2."""
    import gymnasium as gym

    import tasks.world_envs  # noqa: F401  (registers the env ids)
    from auxdistill.cli import parse_command_or_exit
    from auxdistill.envs.factory import world_kwargs
    from auxdistill.evaluate import policy_from_checkpoint
    from scripts.policy_diagnostics import check_run_options, load_state_checkpoint
    from tasks.observations import obs_shapes
    from tasks.world import GRASP_DIST

    args = parse_command_or_exit(ApproachOptions, argv, __doc__, PROG, positional=("checkpoint",))
    if args is None:  # --help
        return 0
    check_run_options(PROG, args.split, args.episodes)
    loaded = load_state_checkpoint(PROG, args.checkpoint)
    if loaded is None:
        return 2
    ck, cfg = loaded
    K = cfg.task.max_tasks
    env = gym.make(cfg.task.env_id, num_tasks_max=K, onehot_index=ck["eval_onehot"], split=args.split,
                   target_frame=cfg.obs.target_frame, **world_kwargs(cfg.world))  # the world it was trained in
    model = policy_from_checkpoint(ck, cfg, obs_shapes("state", K, cfg.obs.camera_size), "cpu")
    gen = torch.Generator().manual_seed(args.seed) if args.sampled else None
    print(f"{cfg.task.env_id}, checkpoint at {ck['env_steps']:,} env steps, {args.split} split, "
          f"{'sampled' if args.sampled else 'deterministic'} actions")
    closest = []
    try:
        for ep in range(args.episodes):
            a = run_episode(model, env, args.seed + ep, gen)
            closest.append(a.closest)
            print(f"episode {ep}: start {a.start:.2f} m, closest {a.closest:.2f} m, picked {a.picked}, "
                  f"{a.steps} steps")
    finally:
        env.close()
    print(f"median closest approach {statistics.median(closest):.2f} m over {len(closest)} episodes "
          f"(grasp radius {GRASP_DIST:.2f} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
