"""Evaluation: the policy on the main task, success and stage-wise progress (picked, opened,
placed) per split and difficulty, under two protocols, both written to eval.json:

  stochastic     actions sampled from the policy's Gaussian, the noise of each episode drawn from
                 a generator seeded by (noise seed, list, episode index): the paper's protocol
                 (habitat-baselines evaluates with sampled actions) and what the tables show. An
                 episode gets the same noise in every run, batch slot and eval-env count, so the
                 rows of a table stay paired.
  deterministic  the action mean; kept as a second, labelled number.

CLI: auxdistill-eval checkpoint=<file or run dir> split=train|eval difficulty=easy|hard|all
     [episodes=N] [envs=N] [protocol=both|stochastic|deterministic] [out=<path>]
     [sim_backend=physx_cpu|physx_cuda|kinematic [num_workers=N]]

Episodes come from fixed, ordered lists per split and difficulty (run_episodes), so every policy,
seed and eval-env count sees the same ones; without episodes= / envs= the run's own
scale.eval_episodes / scale.eval_envs are used, which reproduces its final evaluation. Results
go into the evaluated run directory's eval.json, or where out= says; a checkpoint outside a run
directory needs out=. sim_backend= evaluates in another world backend than the run trained in
(the transfer protocol: trained on the kinematic twin, evaluated on physx_cpu); its results go to
eval_<backend>.json in the run directory, beside the run's own eval.json.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Protocol, Sequence, Tuple

import torch
from omegaconf import OmegaConf

from auxdistill.config.schema import (DIFFICULTIES, SIM_BACKENDS, SPLITS, EvalConfig, TaskConfig, TrainConfig,
                                      with_trained_world)
from auxdistill.model import ActorCritic
from auxdistill.rundir import (DETERMINISTIC, EPISODE_RATES, PROTOCOLS, STOCHASTIC, eval_protocols,  # noqa: F401
                               pool_cells, write_eval_json)
from tasks.catalog import EASY_HARD_TASK_IDS

MAX_STEPS_PER_EPISODE = 20_000  # guard against an env that never finishes an episode
# Base of the per-episode noise seeds of the stochastic protocol. Fixed (not the run's seed), so
# every run draws the same noise for the same listed episode.
EVAL_NOISE_SEED = 0


class EvalPolicy(Protocol):
    """What evaluation plays: a trained policy (model.ActorCritic) or a plan of skills
    (m3.SequencedPolicy)."""

    def initial_hidden(self, batch: int, device=None) -> Any: ...

    def act(self, obs: Dict[str, torch.Tensor], hidden: Any, starts: torch.Tensor,
            info: dict) -> Tuple[torch.Tensor, Any]:
        """Action means [B, A] for obs, given the env's info that came with it (the plan state a
        planner reads), and the next hidden state."""
        ...

    def action_std(self) -> torch.Tensor:
        """[A]: the scale of the stochastic protocol's action noise."""
        ...


class EpisodeNoise:
    """Standard-normal action noise, one generator per batch slot, each seeded from the episode
    that slot plays: what an episode draws does not depend on its slot or the batch size."""

    def __init__(self, noise_seed: int, episode_index: List[int], action_dim: int):
        self.action_dim = action_dim
        self.gens = [torch.Generator().manual_seed((noise_seed * 1_000_003 + i) % (2 ** 63))
                     for i in episode_index]

    def sample(self) -> torch.Tensor:
        return torch.stack([torch.randn(self.action_dim, generator=g) for g in self.gens])


@torch.no_grad()
def run_episodes(policy: EvalPolicy, env, episodes: int, seed: int, recorder=None,
                 record_episodes: int = 0, deterministic: bool = True,
                 noise_seed: Optional[int] = None) -> List[Dict]:
    """Plays episodes 0 .. episodes-1 of the env's fixed episode list (its split and difficulty:
    the same episodes for every policy, seed and number of eval envs) and returns one record per
    episode, in list order. They run in waves of B = env.num_envs: wave w starts episodes
    wB .. wB+B-1 on the slots through an indexed reset and steps until each of them has ended; a
    slot whose episode ended steps on with the batch, uncounted (so are slots past the last
    episode, which replay earlier ones). deterministic: act with the action mean; otherwise sample
    from the policy's Gaussian, each episode's noise seeded by (noise_seed, its index)
    (EpisodeNoise; noise_seed default: EVAL_NOISE_SEED)."""
    B = env.num_envs
    noise_seed = EVAL_NOISE_SEED if noise_seed is None else noise_seed
    out: List[Dict] = []
    for wave, first in enumerate(range(0, episodes, B)):
        index = [(first + b) % episodes for b in range(B)]
        noise = None if deterministic else noise_seed
        out += _run_wave(policy, env, index, min(B, episodes - first), seed + wave, noise,
                         recorder if wave < record_episodes else None, wave)
    return out


def _run_wave(policy: EvalPolicy, env, index: List[int], count: int, seed: int, noise_seed: Optional[int], recorder,
              wave: int) -> List[Dict]:
    """One wave of run_episodes: slot b plays episode index[b]; slots 0 .. count-1 are counted.
    noise_seed None: the action mean."""
    B, device = env.num_envs, env.device
    obs, info = env.reset(seed=seed, options={"episode_index": index})
    hidden = policy.initial_hidden(B, device)
    starts = torch.ones(B, dtype=torch.bool, device=device)
    rec = info["plan_receptacle"].clone()
    # A hard episode starts with its receptacle closed (easy ones, an already-open fridge or
    # drawer included, start with it open).
    start_open = info["plan_opened"].clone()
    picked = info["plan_picked"].clone()
    opened = info["plan_opened"].clone()
    pending = torch.arange(B, device=device) < count
    noise = None
    records: List[Optional[Dict]] = [None] * count
    for t in range(MAX_STEPS_PER_EPISODE):
        if not bool(pending.any()):
            break
        if recorder is not None and bool(pending[0]):
            recorder.eval_frame(wave, t, obs, 0)
        action, hidden = policy.act(obs, hidden, starts, info)
        if noise_seed is not None:
            if noise is None:
                noise = EpisodeNoise(noise_seed, index, action.shape[-1])
            action = action + policy.action_std() * noise.sample().to(device)
        obs, _, term, trunc, info = env.step(action.clamp(-1, 1))
        ended = info["episode_done"] & pending
        succ = info["episode_success"]
        ep_picked, ep_opened = info["episode_picked"], info["episode_opened"]
        failed, wrong_pick = info["episode_failed"], info["episode_wrong_pick"]
        for b in ended.nonzero(as_tuple=True)[0].tolist():
            records[b] = {
                "episode_index": index[b], "receptacle": int(rec[b]), "hard": not bool(start_open[b]),
                "success": bool(succ[b]),
                "picked": bool(ep_picked[b] or picked[b] or succ[b]),
                "opened": bool(ep_opened[b] or opened[b] or succ[b]),
                "placed": bool(succ[b]),
                "failed": bool(failed[b]), "wrong_pick": bool(wrong_pick[b]),
                "return": float(info["episode_return"][b]), "length": int(info["episode_length"][b]),
            }
        pending &= ~ended
        # after an auto-reset plan_* describe the slot's next, uncounted episode: never read again
        picked |= info["plan_picked"]
        opened |= info["plan_opened"]
        starts = term | trunc
    if bool(pending.any()):
        raise RuntimeError(f"episodes {[index[b] for b in pending.nonzero(as_tuple=True)[0].tolist()]} did not "
                           f"end within {MAX_STEPS_PER_EPISODE} steps")
    return records


def summarize(episodes: List[Dict], difficulty: str, by_difficulty: bool = True) -> Dict[str, Dict]:
    """Success and stage-wise rates per difficulty (and pooled over both for 'all'). A task
    without easy and hard episodes (by_difficulty false) has the 'all' group only."""
    if not by_difficulty:
        groups = {"all": episodes}
    else:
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
        res[name] = {m: sum(e[m] for e in eps) / n for m in EPISODE_RATES}
        res[name]["episodes"] = len(eps)
    return res


def difficulty_quotas(difficulty: str, episodes: int, easy_hard: Sequence[int] = (1, 2),
                      by_difficulty: bool = True) -> Dict[str, int]:
    """Episodes per difficulty. 'all' on a task with easy and hard episodes evaluates them
    separately in the ratio easy_hard (the paper's 100 easy : 200 hard in Table 1; 1 : 1 in
    Tables 2 and 4, whose All column is the mean of Easy and Hard), at least one of each, so
    neither column is left empty; its All column pools them. A task without them (by_difficulty
    false) plays one list."""
    if difficulty != "all" or not by_difficulty:
        return {difficulty: episodes}
    e, h = (int(x) for x in easy_hard)
    easy = min(max(1, round(episodes * e / (e + h))), max(1, episodes - 1))
    return {"easy": easy, "hard": max(1, episodes - easy)}


def evaluate_policy(policy: EvalPolicy, env_for: Callable[[str], object], quotas: Dict[str, int], seed: int,
                    recorder=None, record_episodes: int = 0, deterministic: bool = True,
                    noise_seed: int = EVAL_NOISE_SEED) -> Dict[str, Dict]:
    """Runs quotas[d] episodes of each difficulty d (env_for(d) gives the env of difficulty d;
    see difficulty_quotas) under one protocol and summarises them."""
    eps: List[Dict] = []
    for i, (d, n) in enumerate(quotas.items()):
        eps += run_episodes(policy, env_for(d), n, seed, recorder=recorder, record_episodes=record_episodes,
                            deterministic=deterministic, noise_seed=noise_seed + 7919 * i)  # own noise per list
        recorder, record_episodes = None, 0  # record from the first difficulty only
    return summarize_quotas(eps, quotas)


def evaluate_protocols(policy: EvalPolicy, env_for: Callable[[str], object], quotas: Dict[str, int], seed: int,
                       protocols: Sequence[str] = PROTOCOLS, recorder=None, record_episodes: int = 0,
                       noise_seed: int = EVAL_NOISE_SEED) -> Dict[str, Dict[str, Dict]]:
    """protocol -> evaluate_policy's summary, for each of `protocols` (the recording, if any, is
    of the first)."""
    out = {}
    for protocol in protocols:
        out[protocol] = evaluate_policy(policy, env_for, quotas, seed, recorder, record_episodes,
                                        deterministic=protocol == DETERMINISTIC, noise_seed=noise_seed)
        recorder, record_episodes = None, 0
    return out


def summarize_quotas(episodes: List[Dict], quotas: Dict[str, int]) -> Dict[str, Dict]:
    """summarize() for the episodes of a difficulty_quotas evaluation."""
    return summarize(episodes, "all" if len(quotas) > 1 else next(iter(quotas)), set(quotas) != {"all"})


def task_quotas(task: TaskConfig, difficulty: str, episodes: int) -> Dict[str, int]:
    """difficulty_quotas for the main task of a run: its easy : hard ratio, and one list where
    the task has no easy and hard episodes (tasks.catalog.EASY_HARD_TASK_IDS)."""
    return difficulty_quotas(difficulty, episodes, task.eval_easy_hard, task.env_id in EASY_HARD_TASK_IDS)


def check_episode_lists(task: TaskConfig, difficulty: str, episodes: int, splits: Sequence[str] = SPLITS,
                        toy_env: bool = False) -> None:
    """ConfigError when an evaluation would ask a fixed episode list for more episodes than it
    holds (checked before anything runs; the toy env's lists are unbounded)."""
    from auxdistill.config import ConfigError

    if toy_env:
        return
    from auxdistill.envs.factory import episode_list_sizes

    quotas = task_quotas(task, difficulty, episodes)
    for split in splits:
        try:
            sizes = episode_list_sizes(task.env_id, split, tuple(quotas), list(task.receptacles), list(task.kinds))
        except ValueError as exc:  # e.g. no episodes left under these filters
            raise ConfigError(f"{split} split: {exc}") from exc
        for d, n in quotas.items():
            size = sizes[d]
            if n > size:
                raise ConfigError(f"evaluating {episodes} episodes asks for {n} {split}-split {d} episodes of "
                                  f"{task.env_id}, whose list holds {size} (task.kinds / task.receptacles "
                                  f"applied): evaluate fewer episodes")


def train_config_of(ckpt: dict) -> TrainConfig:
    """The typed training config stored in a checkpoint (schema defaults fill keys it lacks, except
    the world's rules: a checkpoint without them was trained in the world before they existed)."""
    saved = OmegaConf.create(with_trained_world(ckpt["config"]))
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainConfig), saved))


def policy_from_checkpoint(ckpt: dict, cfg: TrainConfig, obs_shapes: dict, device) -> ActorCritic:
    """The checkpoint's policy, built for these observation shapes, in eval mode on `device`. The
    previous action is an input only where the checkpoint was trained with it (obs.prev_action)."""
    from auxdistill.envs.prev_action import PREV_ACTION_KEY

    if cfg.obs.prev_action and PREV_ACTION_KEY not in obs_shapes:
        raise ValueError(f"the checkpoint's policy reads the previous action (obs.prev_action); this env has no "
                         f"{PREV_ACTION_KEY!r} observation: build it with obs.prev_action=true")
    if not cfg.obs.prev_action:
        obs_shapes = {k: v for k, v in obs_shapes.items() if k != PREV_ACTION_KEY}
    model = ActorCritic(obs_shapes, ckpt["action_dim"], cfg.task.max_tasks, cfg.policy,
                        cfg.ppo.popart_beta).to(device)
    model.load_state_dict(ckpt["model"])
    return model.eval()


def default_eval_path(ckpt_path: Path, sim_backend: Optional[str] = None) -> Optional[Path]:
    """<run dir>/eval.json (eval_<sim_backend>.json for the transfer protocol) for a checkpoint at
    <run dir>/checkpoints/<name>.pt or a policy export at <run dir>/<name>.pt, where <run dir> is
    a run directory (it holds .hydra/config.yaml or status.json); None for a loose checkpoint."""
    name = "eval.json" if sim_backend is None else f"eval_{sim_backend}.json"
    folder = ckpt_path.resolve().parent
    for run_dir in ((folder.parent,) if folder.name == "checkpoints" else (folder,)):
        if any((run_dir / m).is_file() for m in (".hydra/config.yaml", "status.json")):
            return run_dir / name
    return None


EVAL_PROTOCOLS = {"both": PROTOCOLS, STOCHASTIC: (STOCHASTIC,), DETERMINISTIC: (DETERMINISTIC,)}


def main(argv: Optional[List[str]] = None) -> None:
    from auxdistill.checkpoint import (POLICY_KEYS, CheckpointError, load_checkpoint, resolve_checkpoint,
                                      state_version_change)
    from auxdistill.cli import parse_command_or_exit
    from auxdistill.config import ConfigError
    from auxdistill.config.validate import check_task_difficulty
    from auxdistill.envs.factory import TaskLayout, make_env

    ev = parse_command_or_exit(EvalConfig, argv, __doc__, "config error", positional=("checkpoint",))
    if ev is None:  # --help
        return
    try:
        if ev.split not in SPLITS:
            raise ConfigError(f"split={ev.split!r} is not one of {', '.join(SPLITS)}")
        if ev.difficulty not in DIFFICULTIES:
            raise ConfigError(f"difficulty={ev.difficulty!r} is not one of {', '.join(DIFFICULTIES)}")
        if ev.protocol not in EVAL_PROTOCOLS:
            raise ConfigError(f"protocol={ev.protocol!r} is not one of {', '.join(EVAL_PROTOCOLS)}")
        if ev.sim_backend is not None and ev.sim_backend not in SIM_BACKENDS:
            raise ConfigError(f"sim_backend={ev.sim_backend!r} is not one of {', '.join(SIM_BACKENDS)}")
        for name in ("episodes", "envs", "num_workers"):
            if getattr(ev, name) is not None and getattr(ev, name) < 1:
                raise ConfigError(f"{name}={getattr(ev, name)} must be >= 1")
        ckpt_path = resolve_checkpoint(ev.checkpoint)
        ckpt = load_checkpoint(ckpt_path, required=POLICY_KEYS)
        out = Path(ev.out) if ev.out else default_eval_path(ckpt_path, ev.sim_backend)
        if out is None:  # evaluation writes only into the run directory it evaluated
            raise ConfigError(f"checkpoint {ckpt_path} is not in a run directory's checkpoints/ folder: "
                              f"give out=<path of the eval.json to write>")
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        sys.exit(2)
    except CheckpointError as exc:
        print(f"checkpoint error: {exc}", file=sys.stderr)
        sys.exit(2)
    moved = state_version_change(ckpt, ckpt_path)
    if moved:  # an old policy can still be evaluated, but not silently
        print(f"note: {moved}; its results may not show what it learnt", file=sys.stderr)
    cfg = train_config_of(ckpt)
    if ev.toy_env is not None:
        cfg.sim.toy_env = ev.toy_env
    if ev.sim_backend is not None:
        cfg.sim.backend = ev.sim_backend
    if ev.num_workers is not None:
        cfg.sim.num_workers = ev.num_workers
    episodes = cfg.scale.eval_episodes if ev.episodes is None else ev.episodes
    envs = cfg.scale.eval_envs if ev.envs is None else ev.envs
    try:
        check_task_difficulty("difficulty", cfg.task.env_id, ev.difficulty)
        check_episode_lists(cfg.task, ev.difficulty, episodes, (ev.split,), cfg.sim.toy_env)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        sys.exit(2)
    by_protocol = evaluate_checkpoint(ckpt, cfg, ev.split, ev.difficulty, episodes, envs, ev.seed,
                                      TaskLayout, make_env, EVAL_PROTOCOLS[ev.protocol])
    data = write_eval_json(out, ckpt["env_steps"], str(ckpt_path), ev.split, by_protocol)
    print(json.dumps({p: r for p, r in eval_protocols(data).items()}, indent=2))
    print(f"wrote {out}")


def evaluate_checkpoint(ckpt, cfg: TrainConfig, split, difficulty, episodes, envs, seed,
                        TaskLayout, make_env, protocols: Sequence[str] = PROTOCOLS) -> Dict[str, Dict]:
    """protocol -> {difficulty: cell} of the checkpoint's policy on one split."""
    layout = TaskLayout((cfg.task.name,), (cfg.task.env_id,), (0,), (ckpt["eval_onehot"],), envs,
                        cfg.task.max_tasks)
    envs = {}

    def env_for(d):
        if d not in envs:
            envs[d] = make_env(layout, cfg.task, cfg.obs, cfg.sim, seed, world=cfg.world, split=split, difficulty=d,
                               training=False)
        return envs[d]

    quotas = task_quotas(cfg.task, difficulty, episodes)
    try:
        first = env_for(next(iter(quotas)))
        model = policy_from_checkpoint(ckpt, cfg, first.obs_shapes, first.device)
        return evaluate_protocols(model, env_for, quotas, seed, protocols)
    finally:
        for env in envs.values():
            env.close()


if __name__ == "__main__":
    main()
