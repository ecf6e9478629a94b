"""Evaluation: the policy on the main task, success and stage-wise progress (picked, opened,
placed) per split and difficulty. The deterministic policy (the action mean) writes eval.json,
the file the tables read; deterministic=false samples actions from the policy's Gaussian (seeded)
and writes eval_stochastic.json beside it.

CLI: auxdistill-eval checkpoint=<file or run dir> split=train|eval difficulty=easy|hard|all episodes=N
     [deterministic=true|false]
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Callable, Dict, List, Optional

import torch
from omegaconf import OmegaConf

from auxdistill.config.schema import DIFFICULTIES, SPLITS, EvalConfig, TrainConfig
from auxdistill.model import ActorCritic

MAX_STEPS_PER_EPISODE = 20_000  # guard against an env that never finishes an episode


@torch.no_grad()
def run_episodes(model: ActorCritic, env, episodes: int, seed: int, recorder=None,
                 record_episodes: int = 0, deterministic: bool = True,
                 noise_seed: Optional[int] = None) -> List[Dict]:
    """Runs the policy until each slot finished its quota of episodes (quotas split `episodes`
    over the slots, so short episodes are not over-represented). deterministic: act with the
    action mean; otherwise sample from the policy's Gaussian with a generator seeded by
    noise_seed (default: seed)."""
    B = env.num_envs
    device = env.device
    noise = None if deterministic else torch.Generator().manual_seed(seed if noise_seed is None else noise_seed)
    quota = torch.tensor([episodes // B + (1 if b < episodes % B else 0) for b in range(B)], device=device)
    done_count = torch.zeros(B, dtype=torch.long, device=device)
    obs, info = env.reset(seed=seed)
    onehot = env.onehot_index.to(device)
    hidden = model.initial_hidden(B, device)
    starts = torch.ones(B, dtype=torch.bool, device=device)
    rec = info["plan_receptacle"].clone()
    # A hard episode starts with its receptacle closed (easy ones, an already-open fridge or
    # drawer included, start with it open).
    start_open = info["plan_opened"].clone()
    picked = info["plan_picked"].clone()
    opened = info["plan_opened"].clone()
    out: List[Dict] = []
    slot0_episode, t = 0, 0
    for _ in range(MAX_STEPS_PER_EPISODE * max(1, int(quota.max()))):
        if bool((done_count >= quota).all()):
            break
        if recorder is not None and slot0_episode < record_episodes and done_count[0] < quota[0]:
            recorder.eval_frame(slot0_episode, t, obs, 0)
        feat, hidden = model.forward_seq({k: v[None] for k, v in obs.items()}, hidden, starts[None])
        action = model.action_mean(feat[0])
        if noise is not None:
            action = action + model.log_std.exp() * torch.randn(action.shape, generator=noise).to(device)
        action = action.clamp(-1, 1)
        obs, _, term, trunc, info = env.step(action)
        t += 1
        ended = info["episode_done"]
        succ = info["episode_success"]
        ep_picked = info.get("episode_picked", picked | succ)
        ep_opened = info.get("episode_opened", opened | succ)
        for b in ended.nonzero(as_tuple=True)[0].tolist():
            if done_count[b] < quota[b]:
                out.append({
                    "receptacle": int(rec[b]), "hard": not bool(start_open[b]),
                    "success": bool(succ[b]),
                    "picked": bool(ep_picked[b] or picked[b] or succ[b]),
                    "opened": bool(ep_opened[b] or opened[b] or succ[b]),
                    "placed": bool(succ[b]),
                    "return": float(info["episode_return"][b]), "length": int(info["episode_length"][b]),
                })
            done_count[b] += 1
            if b == 0:
                slot0_episode += 1
                t = 0
        # plan_* describe the returned obs: the new episode where a slot just reset.
        rec = torch.where(ended, info["plan_receptacle"], rec)
        start_open = torch.where(ended, info["plan_opened"], start_open)
        picked = torch.where(ended, info["plan_picked"], picked | info["plan_picked"])
        opened = torch.where(ended, info["plan_opened"], opened | info["plan_opened"])
        starts = term | trunc
    return out


def summarize(episodes: List[Dict], difficulty: str) -> Dict[str, Dict]:
    """Success and stage-wise rates per difficulty (and pooled over both for 'all')."""
    groups = {"easy": [e for e in episodes if not e["hard"]],
              "hard": [e for e in episodes if e["hard"]]}
    if difficulty == "all":
        groups["all"] = episodes
    else:
        groups = {difficulty: groups[difficulty]}
    res = {}
    for name, eps in groups.items():
        if not eps and name != difficulty:
            continue
        n = max(1, len(eps))
        res[name] = {m: sum(e[m] for e in eps) / n for m in ("success", "picked", "opened", "placed")}
        res[name]["episodes"] = len(eps)
    return res


def difficulty_quotas(difficulty: str, episodes: int) -> Dict[str, int]:
    """Episodes per difficulty. 'all' evaluates easy and hard episodes separately, 1 : 2 as the
    paper's 100 easy + 200 hard, at least one of each, so neither column is left empty."""
    if difficulty != "all":
        return {difficulty: episodes}
    easy = max(1, round(episodes / 3))
    return {"easy": easy, "hard": max(1, episodes - easy)}


def evaluate_policy(model, env_for: Callable[[str], object], difficulty: str, episodes: int,
                    seed: int, recorder=None, record_episodes: int = 0,
                    deterministic: bool = True) -> Dict[str, Dict]:
    """Runs `episodes` episodes split over difficulties (env_for(d) gives the env of difficulty
    d) and summarises them."""
    eps: List[Dict] = []
    for i, (d, n) in enumerate(difficulty_quotas(difficulty, episodes).items()):
        eps += run_episodes(model, env_for(d), n, seed, recorder=recorder, record_episodes=record_episodes,
                            deterministic=deterministic, noise_seed=seed + 7919 * i)  # own noise per difficulty
        recorder, record_episodes = None, 0  # record from the first difficulty only
    return summarize(eps, difficulty)


def train_config_of(ckpt: dict) -> TrainConfig:
    """The typed training config stored in a checkpoint (schema defaults fill keys it lacks)."""
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainConfig), ckpt["config"]))


def policy_from_checkpoint(ckpt: dict, cfg: TrainConfig, obs_shapes: dict, device) -> ActorCritic:
    """The checkpoint's policy, built for these observation shapes, in eval mode on `device`."""
    model = ActorCritic(obs_shapes, ckpt["action_dim"], cfg.task.max_tasks, cfg.policy,
                        cfg.ppo.popart_beta).to(device)
    model.load_state_dict(ckpt["model"])
    return model.eval()


def write_eval_json(path: Path, step: int, checkpoint: str, split: str, results: Dict,
                    policy: str = "deterministic") -> dict:
    """Merges one split's results into eval.json (other splits already there are kept when they
    belong to the same checkpoint step and policy mode)."""
    path = Path(path)
    data = {"step": int(step), "checkpoint": str(checkpoint), "policy": policy, "results": {}}
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if old.get("step") == step and old.get("policy", "deterministic") == policy:
                data["results"] = old.get("results", {})
        except json.JSONDecodeError:
            pass
    data["results"].setdefault(split, {}).update(results)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)
    return data


def main(argv: Optional[List[str]] = None) -> None:
    from auxdistill.checkpoint import CheckpointError, load_checkpoint, resolve_checkpoint
    from auxdistill.config import ConfigError
    from auxdistill.envs.factory import TaskLayout, make_env

    argv = sys.argv[1:] if argv is None else argv
    try:
        bad = [a for a in argv if "=" not in a]
        if bad:
            raise ConfigError(f"arguments must be key=value, got {bad}")
        try:
            ecfg = OmegaConf.merge(OmegaConf.structured(EvalConfig), OmegaConf.from_dotlist(argv))
            ev: EvalConfig = OmegaConf.to_object(ecfg)
        except Exception as exc:  # unknown key, wrong type, missing checkpoint=
            raise ConfigError(str(exc).splitlines()[0]) from exc
        if ev.split not in SPLITS:
            raise ConfigError(f"split={ev.split!r} is not one of {', '.join(SPLITS)}")
        if ev.difficulty not in DIFFICULTIES:
            raise ConfigError(f"difficulty={ev.difficulty!r} is not one of {', '.join(DIFFICULTIES)}")
        if ev.episodes < 1 or ev.envs < 1:
            raise ConfigError("episodes and envs must be >= 1")
        ckpt_path = resolve_checkpoint(ev.checkpoint)
        ckpt = load_checkpoint(ckpt_path)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        sys.exit(2)
    except CheckpointError as exc:
        print(f"checkpoint error: {exc}", file=sys.stderr)
        sys.exit(2)
    cfg = train_config_of(ckpt)
    if ev.toy_env is not None:
        cfg.sim.toy_env = ev.toy_env
    results = evaluate_checkpoint(ckpt, cfg, ev.split, ev.difficulty, ev.episodes, ev.envs, ev.seed,
                                  TaskLayout, make_env, ev.deterministic)
    default_name = "eval.json" if ev.deterministic else "eval_stochastic.json"
    out = Path(ev.out) if ev.out else ckpt_path.parent.parent / default_name
    data = write_eval_json(out, ckpt["env_steps"], str(ckpt_path), ev.split, results,
                           "deterministic" if ev.deterministic else "stochastic")
    print(json.dumps(data["results"], indent=2))
    print(f"wrote {out}")


def evaluate_checkpoint(ckpt, cfg: TrainConfig, split, difficulty, episodes, envs, seed,
                        TaskLayout, make_env, deterministic: bool = True):
    layout = TaskLayout((cfg.task.name,), (cfg.task.env_id,), (0,), (ckpt["eval_onehot"],), envs,
                        cfg.task.max_tasks)
    envs = {}

    def env_for(d):
        if d not in envs:
            envs[d] = make_env(layout, cfg.task, cfg.obs, cfg.sim, seed, split=split, difficulty=d,
                               training=False)
        return envs[d]

    try:
        first = env_for(next(iter(difficulty_quotas(difficulty, episodes))))
        model = policy_from_checkpoint(ckpt, cfg, first.obs_shapes, first.device)
        return evaluate_policy(model, env_for, difficulty, episodes, seed, deterministic=deterministic)
    finally:
        for env in envs.values():
            env.close()


if __name__ == "__main__":
    main()
