"""The training loop: rollouts over the multi-task env, updates, logging, evaluation, checkpoints,
resume. Methods differ only by config (task layouts per stage, lambda); no method is a code path."""
from __future__ import annotations

import copy
import random
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np
import torch
from omegaconf import OmegaConf

from auxdistill.algorithm import AuxDistillPPO, NonFiniteLossError
from auxdistill.checkpoint import (RANK_STATE_KEYS, CheckpointError, load_checkpoint, save_checkpoint,
                                   state_version_change)
from auxdistill.distributed import (SINGLE_PROCESS, DistributedContext, aggregate_metrics, all_reduce_sum,
                                    broadcast_module)
from auxdistill.config.schema import (AuxConfig, MethodConfig, PolicyConfig, PPOConfig,
                                      ScaleConfig, TaskConfig, TrainConfig)
from auxdistill.envs.factory import TaskLayout, layouts_for
from auxdistill.evaluate import evaluate_protocols, task_quotas, write_eval_json
from auxdistill.model import ActorCritic
from auxdistill.relevance import Relevance
from auxdistill.rundir import COMPLETED, DETERMINISTIC, FAILED, RUNNING, STOCHASTIC, write_status
from auxdistill.runlog import MetricsLog, Recorder
from auxdistill.storage import RolloutStorage
from tasks.api import ACTION_DIM, STATE_VERSION

# (layout, seed) -> env, or an env object itself; eval builder: (layout, seed, split, difficulty)
EnvBuilder = Callable[..., object]


@dataclass
class Stage:
    layout: TaskLayout
    updates: int


def plan_stages(layouts: List[TaskLayout], total_steps: int, rollout_steps: int,
                curriculum_aux_fraction: float) -> List[Stage]:
    """Update counts per stage. Every env step counts against the budget, aux-task steps included;
    the RL Curriculum spends curriculum_aux_fraction of it in stage 1."""
    if len(layouts) == 1:
        return [Stage(layouts[0], max(1, total_steps // (layouts[0].num_envs * rollout_steps)))]
    first_steps = curriculum_aux_fraction * total_steps
    u1 = max(1, int(first_steps // (layouts[0].num_envs * rollout_steps)))
    u2 = max(1, int((total_steps - first_steps) // (layouts[1].num_envs * rollout_steps)))
    return [Stage(layouts[0], u1), Stage(layouts[1], u2)]


def lr_fraction(stages: List[Stage], stage: int, k: int, decay_horizon: float = 1.0) -> float:
    """Learning-rate factor at update k of `stage`. Every stage starts at the full rate and decays
    linearly over decay_horizon x as many env steps as the longest stage has (the paper's RL
    Curriculum: each stage starts at 3e-4 and decays over 300M steps, so its 200M-step first stage
    ends at a third of the rate and its 300M-step second stage at 0). With one stage and
    decay_horizon 1: linear decay to 0."""
    steps = [st.updates * st.layout.num_envs for st in stages]  # per rollout step; the ratio is what counts
    return 1.0 - k * stages[stage].layout.num_envs / (decay_horizon * max(steps))


# What a resumed run must share with its checkpoint (the rest of scale.*, logging and worker counts
# may change; the env batch may not, since the saved episodes and the update plan are laid out in it).
# Episode outcomes averaged per task over its last EPISODE_WINDOW finished episodes (train/<outcome>/<task>),
# from the contract's info["episode_<outcome>"] (tasks/api.py), and "horizon": the episode ran out of
# steps (truncated) without success or failure. With success, released, force and wrong_pick (failed
# counts those and the rest, e.g. a stage cap) they say why each episode ended.
INFO_OUTCOMES = ("success", "return", "picked", "failed", "wrong_pick", "released", "force")
EPISODE_OUTCOMES = INFO_OUTCOMES + ("horizon",)
ACTION_DIM_NAMES = tuple(f"arm{i}" for i in range(7)) + ("base_forward", "base_yaw", "grip")
EPISODE_WINDOW = 20
PLAN_INFO = ("plan_receptacle", "plan_picked", "plan_opened")  # the info keys the relevance reads

RESUME_KEYS = ("task", "aux", "method", "policy", "ppo", "obs", "seed", "sim.backend", "sim.toy_env",
               "scale.envs_per_task")
# ...except how the update is laid out in memory, which gives the same update (a resumed run may
# move to a GPU with less memory), and how evaluation splits its episodes, which training ignores.
RESUME_FREE_KEYS = ("ppo.micro_batch_envs", "ppo.depth_storage", "task.eval_easy_hard")


def _flatten(d, prefix: str = "") -> Dict[str, object]:
    out: Dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_changes(old: dict, new: dict, keys=RESUME_KEYS) -> List[str]:
    """'key: old -> new' for each dotted key under `keys` that differs (none when either config
    is empty, e.g. a runner built without one)."""
    if not old or not new:
        return []
    a, b = _flatten(old), _flatten(new)

    def compared(key: str) -> bool:
        return key not in RESUME_FREE_KEYS and any(key == k or key.startswith(k + ".") for k in keys)

    return [f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in sorted(set(a) | set(b))
            if compared(k) and a.get(k) != b.get(k)]


def _short(change: str, limit: int = 60) -> str:
    """One 'key: old -> new' line of config_changes, cut for an error message."""
    return change if len(change) <= limit else change[: limit - 3] + "..."


# Keys added with a default other than the behaviour of the versions before them: a checkpoint
# without the key ran this value (the full KL, before the per-dimension mean became the default).
BEHAVIOUR_BEFORE_KEY = {("method", "distill_kl_reduction"): "sum"}


def with_schema_defaults(config: dict) -> dict:
    """A checkpoint's config with the keys that later versions added filled in: with what the
    versions before the key did (BEHAVIOUR_BEFORE_KEY), else with their schema defaults (a default
    that keeps the old behaviour is no change)."""
    if not config:
        return config
    config = copy.deepcopy(config)
    for (group, key), before in BEHAVIOUR_BEFORE_KEY.items():
        if isinstance(config.get(group), dict) and key not in config[group]:
            config[group][key] = before
    try:
        return OmegaConf.to_container(OmegaConf.merge(OmegaConf.structured(TrainConfig), config))
    except Exception:  # noqa: BLE001 - keys the schema no longer has: compare as stored
        return config


class Runner:
    def __init__(self, *, task: TaskConfig, aux: AuxConfig, method: MethodConfig,
                 policy: PolicyConfig, ppo: PPOConfig, scale: ScaleConfig, seed: int,
                 run_dir: str | Path, env_builder: EnvBuilder, eval_builder: Optional[EnvBuilder] = None,
                 config_dict: Optional[dict] = None, record_rerun: bool = True,
                 progress_bar: bool = False, resume: str = "auto",
                 on_update: Optional[Callable[[int], None]] = None,
                 dist: DistributedContext = SINGLE_PROCESS, rebuild_every: int = 0):
        # Data parallel (torchrun): every rank steps its own envs (seeds offset by rank) and
        # averages gradients; only rank 0 writes files, evaluates and logs aggregated metrics.
        self.dist = dist
        self.rank_seed = 100_003 * dist.rank  # offsets every seed of this rank's rollouts
        if not dist.is_main:
            eval_builder, record_rerun, progress_bar = None, False, False
        self.task, self.aux, self.method, self.policy = task, aux, method, policy
        self.ppo, self.scale, self.seed = ppo, scale, seed
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_path = self.run_dir / "checkpoints" / "last.pt"
        self.env_builder, self.eval_builder = env_builder, eval_builder
        self.config_dict = config_dict or {}
        self.record_rerun, self.progress_bar, self.resume = record_rerun, progress_bar, resume
        self.on_update = on_update
        self.rebuild_every = rebuild_every
        self.task_names = [task.name] + [t.name for t in aux.tasks]
        env_ids = [task.env_id] + [t.env_id for t in aux.tasks]
        curriculum = method.curriculum_aux_fraction > 0
        layouts = layouts_for(self.task_names, env_ids, scale.envs_per_task, task.max_tasks,
                              method.train_aux_tasks, curriculum)
        # The step budget counts every rank's env steps.
        self.stages = plan_stages(layouts, scale.total_steps // dist.world_size, ppo.rollout_steps,
                                  method.curriculum_aux_fraction)
        planned = sum(st.updates * st.layout.num_envs for st in self.stages) * ppo.rollout_steps * dist.world_size
        if planned > scale.total_steps and dist.is_main:  # every stage runs at least one update
            print(f"note: scale.total_steps={scale.total_steps} is less than whole updates allow; "
                  f"running {planned} env steps")
        last = self.stages[-1].layout
        self.eval_onehot = last.onehot_indices[last.tasks.index(0)]
        self.relevance = Relevance([t.relevant_when for t in aux.tasks]) if aux.tasks else None
        self.aux_onehot_ids = list(range(1, len(aux.tasks) + 1))
        self.metrics = MetricsLog(self.run_dir)
        self.windows = {n: {k: deque(maxlen=EPISODE_WINDOW) for k in EPISODE_OUTCOMES} for n in self.task_names}
        self.env = None
        self.model = None
        self.algo = None
        self.env_steps = 0
        self.update = 0
        self.opened_at: Optional[int] = None  # the update at which the envs started fresh episodes
        self.last_eval: Dict = {}  # split -> {difficulty: cell}, sampled actions (the tables' protocol)
        self.last_eval_deterministic: Dict = {}  # the same for the action mean
        self.eval_envs: Dict[str, object] = {}
        self.status = None  # optional rundir.RunStatus kept up to date with env_steps
        self._checked: Optional[tuple] = None  # (path, checkpoint) that check_resume() loaded

    # ---- construction ------------------------------------------------------------------------
    def _stage_of(self, update: int):
        start = 0
        for i, st in enumerate(self.stages):
            if update < start + st.updates:
                return i, update - start
            start += st.updates
        return len(self.stages) - 1, self.stages[-1].updates

    def _open_stage(self, i: int, state: Optional[dict] = None):
        layout = self.stages[i].layout
        if self.env is not None and self.env is not self.env_builder:
            self.env.close()
        if callable(self.env_builder):
            self.env = self.env_builder(layout, self.seed * 1000 + i + self.rank_seed)
        else:  # an env object given directly (single-stage runs)
            if len(self.stages) > 1:
                raise ValueError("a multi-stage run (RL Curriculum) needs an env builder, not an env")
            if self.env_builder.num_envs != layout.num_envs:
                raise ValueError(f"the given env has {self.env_builder.num_envs} sub-envs, the "
                                 f"task layout needs {layout.num_envs}")
            self.env = self.env_builder
        env = self.env
        self.layout = layout
        dev = env.device
        self.task_index = torch.as_tensor(layout.task_index, device=dev)
        self.onehot_index = torch.as_tensor(layout.onehot_index, device=dev)
        self.is_main = self.task_index == 0
        self.gamma = torch.where(self.is_main, torch.tensor(self.ppo.gamma_main, device=dev),
                                 torch.tensor(self.ppo.gamma_aux, device=dev))
        if state is not None and state.get("env_state") is not None and hasattr(env, "load_state_dict"):
            env.load_state_dict(state["env_state"])
            self.obs = {k: v.to(dev) for k, v in state["obs"].items()}
            self.plan = {k: v.to(dev) for k, v in state["plan"].items()}
            self.starts = state["starts"].to(dev)
            self.hidden = tuple(h.to(dev) for h in state["hidden"])
            fresh = False
        else:
            if state is not None:
                print("note: this env cannot restore its state; resuming from a fresh reset")
            self._reset_episodes(i)
            self.hidden = None
            fresh = True
        if self.model is None:
            torch.manual_seed(self.seed)
            self.model = ActorCritic(env.obs_shapes, ACTION_DIM, self.task.max_tasks, self.policy,
                                     self.ppo.popart_beta).to(dev)
            broadcast_module(self.model, self.dist)
            self.algo = AuxDistillPPO(self.model, self.ppo, self.method.distill_coef, self.relevance,
                                      self.aux_onehot_ids, seed=self.seed + self.rank_seed,
                                      distill_kl_reduction=self.method.distill_kl_reduction,
                                      dist=self.dist)
        if fresh:
            self.hidden = self.model.initial_hidden(env.num_envs, dev)
        self.storage = RolloutStorage(self.ppo.rollout_steps, env.num_envs, env.obs_shapes,
                                      {k: v.dtype for k, v in self.obs.items()}, ACTION_DIM,
                                      self.policy.num_layers, self.policy.hidden_size, dev,
                                      self.ppo.depth_storage)
        self.stage = i
        self.opened_at = self.update if fresh else None  # envs just built: no rebuild at once

    def _reset_episodes(self, stage: int, options: Optional[dict] = None) -> None:
        """Fresh episodes in every slot, seeded by stage, update and rank (the LSTM state is the
        caller's: the model may not exist yet)."""
        self.obs, info = self.env.reset(seed=self.seed * 1000 + stage + 7919 * self.update + self.rank_seed,
                                        options=options)
        self.plan = {k: info[k] for k in PLAN_INFO}
        self.starts = torch.ones(self.env.num_envs, dtype=torch.bool, device=self.env.device)

    def _rebuild_scenes(self) -> None:
        """New layouts and objects in every sub-scene (sim.rebuild_every). The episodes in progress
        are cut at a rollout boundary, where their last step was already bootstrapped from its
        value like a truncation; none of them enters the episode windows."""
        self._reset_episodes(self.stage, options={"rebuild": True})
        self.hidden = self.model.initial_hidden(self.env.num_envs, self.env.device)

    # ---- checkpoints ---------------------------------------------------------------------------
    def _rank_state(self) -> dict:
        """What differs between data-parallel ranks: RNGs, the rollout in progress, episode windows."""
        env_state = self.env.state_dict() if hasattr(self.env, "state_dict") else None
        return {
            "update": self.update, "stage": self.stage,
            "algo_rng": self.algo.generator.get_state(),
            "torch_rng": torch.get_rng_state(), "numpy_rng": np.random.get_state(),
            "python_rng": random.getstate(),
            "runner": {"obs": {k: v.cpu() for k, v in self.obs.items()},
                       "plan": {k: v.cpu() for k, v in self.plan.items()},
                       "starts": self.starts.cpu(), "hidden": tuple(h.cpu() for h in self.hidden),
                       "env_state": env_state},
            "windows": {n: {k: list(d) for k, d in w.items()} for n, w in self.windows.items()},
        }

    def _payload(self) -> dict:
        head = self.model.value_head
        return {
            "model": self.model.state_dict(),
            "optimizer": self.algo.optimizer.state_dict(),
            "popart": {"mu": head.mu.clone(), "nu": head.nu.clone(), "count": head.count.clone()},
            "env_steps": self.env_steps, "world_size": self.dist.world_size, "state_version": STATE_VERSION,
            **self._rank_state(),  # rank 0's; other ranks keep theirs in rank_state_path
            "algo_updates": self.algo.num_updates_done,
            "config": self.config_dict, "task_names": self.task_names,
            "eval_onehot": self.eval_onehot, "action_dim": ACTION_DIM,
        }

    @staticmethod
    def rank_state_path(checkpoint: Path, rank: int) -> Path:
        """Where rank `rank` > 0 of a data-parallel run keeps its part of `checkpoint`."""
        return checkpoint.with_name(f"{checkpoint.stem}.rank{rank}{checkpoint.suffix}")

    def save(self) -> Optional[Path]:
        if not self.dist.is_main:
            save_checkpoint(self.rank_state_path(self.ckpt_path, self.dist.rank), self._rank_state())
            return None
        return save_checkpoint(self.ckpt_path, self._payload())

    def _rank_state_of(self, path: Path, update: int) -> Optional[dict]:
        """This rank's (> 0) saved part of the checkpoint at `path`, or None (with a note) where
        there is none for its update: a rank the saving run did not have, or a crash between the
        ranks' saves."""
        own = self.rank_state_path(path, self.dist.rank)
        state = load_checkpoint(own, required=RANK_STATE_KEYS) if own.exists() else None
        if state is None or state["update"] != update:
            print(f"note: rank {self.dist.rank}: {own} holds no rollout state for update {update}; "
                  "this rank resumes from fresh episodes", file=sys.stderr)
            return None
        return state

    def _write_status(self, *args, **kwargs) -> None:
        if self.dist.is_main:
            write_status(self.run_dir, *args, **kwargs)

    def _write_metrics(self, row: Dict) -> None:
        if self.dist.is_main:
            self.metrics.write(row)

    def check_resume(self) -> Optional[dict]:
        """The checkpoint this run would resume from, loaded and checked to fit (CheckpointError
        naming the difference), or None for a fresh start. Writes nothing, so a refused resume
        leaves the run directory as it was; run() uses what it loaded."""
        if self.resume == "never":
            held = [f for f in (self.ckpt_path, self.metrics.path) if f.exists()]
            if held:
                raise CheckpointError(
                    f"resume=never, but {self.run_dir} already holds a run "
                    f"({', '.join(str(f.relative_to(self.run_dir)) for f in held)}): starting over "
                    f"there would mix two runs' logs; give a new hydra.run.dir or remove that run")
        path = self._resume_path()
        if path is None:
            return None
        if self._checked is None or self._checked[0] != path:
            ck = load_checkpoint(path)
            self._check_fits(path, ck)
            self._checked = (path, ck)
        return self._checked[1]

    def _check_fits(self, path: Path, ck: dict) -> None:
        if ck.get("task_names") != self.task_names:
            raise CheckpointError(f"checkpoint {path} was trained on tasks {ck.get('task_names')}, "
                                  f"this run has {self.task_names}")
        changed = config_changes(with_schema_defaults(ck.get("config") or {}),
                                 with_schema_defaults(self.config_dict))
        if changed:
            shown = "; ".join(_short(c) for c in changed[:2]) + (f"; {len(changed) - 2} more" if len(changed) > 2 else "")
            raise CheckpointError(f"checkpoint {path} was trained with other settings ({shown}): "
                                  f"give a new hydra.run.dir, or resume with its settings")
        moved = state_version_change(ck, path)
        if moved:
            raise CheckpointError(f"{moved}: resuming would feed the policy inputs it was not trained "
                                  f"on; use a new run directory")
        saved_world = ck.get("world_size")  # None: a checkpoint from before it was stored
        if saved_world is not None and saved_world != self.dist.world_size:
            raise CheckpointError(
                f"checkpoint {path} was written by {saved_world} data-parallel process(es), this run "
                f"has {self.dist.world_size}: the update count, learning-rate schedule and step budget "
                f"are per process count; resume with {saved_world} or use a new run directory")

    def _restore(self, ck: dict, path: Path) -> None:
        self.update, self.env_steps = ck["update"], ck["env_steps"]
        own = ck if self.dist.is_main else self._rank_state_of(path, ck["update"])
        stage, _ = self._stage_of(self.update)
        self._open_stage(stage, own["runner"] if own is not None and own["stage"] == stage else None)
        try:
            self.model.load_state_dict(ck["model"])
            self.algo.optimizer.load_state_dict(ck["optimizer"])
        except (RuntimeError, ValueError, KeyError) as exc:
            raise CheckpointError(f"checkpoint {path} does not fit this model: {exc}") from exc
        self.algo.num_updates_done = ck.get("algo_updates", self.update)
        if own is None:  # fresh episodes above; fresh, rank-distinct sampling noise too
            self.algo.generator.manual_seed(self.seed + self.rank_seed + 7919 * self.update)
            return
        self.algo.generator.set_state(own["algo_rng"])
        torch.set_rng_state(own["torch_rng"])
        np.random.set_state(own["numpy_rng"])
        random.setstate(own["python_rng"])
        for n, w in own.get("windows", {}).items():
            if n in self.windows:
                for k, vals in w.items():
                    self.windows[n][k].extend(vals)

    def _resume_path(self) -> Optional[Path]:
        if self.resume == "never":
            return None
        if self.resume == "auto":
            return self.ckpt_path if self.ckpt_path.exists() else None
        p = Path(self.resume)
        return p / "checkpoints" / "last.pt" if p.is_dir() else p

    # ---- one update, in parts (benchmarks time the phases separately) ---------------------------
    def collect_rollout(self) -> None:
        """One rollout into the storage, opening the first stage if no env is open yet."""
        if self.env is None:
            self._open_stage(0)
        self._rollout()

    def update_policy(self) -> Dict[str, float]:
        """The update phase on the rollout in the storage; returns the loss metrics."""
        return self.algo.update(self.storage, self.onehot_index, self.is_main, self.gamma)

    def close_envs(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None
        for env in self.eval_envs.values():
            env.close()
        self.eval_envs = {}

    # ---- rollout ---------------------------------------------------------------------------------
    def _rollout(self) -> None:
        env, algo, st = self.env, self.algo, self.storage
        st.set_initial_hidden(self.hidden)
        for t in range(self.ppo.rollout_steps):
            action, logp, value, hidden = algo.act(self.obs, self.hidden, self.starts, self.onehot_index)
            st.insert(t, self.obs, self.starts, self.plan, action, logp, value)
            obs, reward, term, trunc, info = env.step(action.clamp(-1.0, 1.0))
            done = info["episode_done"]
            any_trunc, any_done = torch.stack([trunc.any(), done.any()]).tolist()  # one host read a step
            final_values = torch.zeros_like(reward)
            if any_trunc:
                fv = algo.value_after(info["final_obs"], hidden, self.onehot_index)
                final_values = torch.where(trunc, fv, final_values)
            st.insert_outcome(t, reward, term, trunc, final_values)
            if any_done:
                self._record_episodes(done, trunc, info)
            self.obs, self.hidden = obs, hidden
            self.plan = {k: info[k] for k in PLAN_INFO}
            self.starts = term | trunc
        st.last_values.copy_(algo.value_after(self.obs, self.hidden, self.onehot_index, self.starts))
        self.env_steps += self.ppo.rollout_steps * env.num_envs * self.dist.world_size

    def _record_episodes(self, done: torch.Tensor, trunc: torch.Tensor, info: dict) -> None:
        """Adds the finished episodes' outcomes to their task's windows (one host read)."""
        b = done.nonzero(as_tuple=True)[0]
        horizon = trunc[b] & ~info["episode_success"][b] & ~info["episode_failed"][b]
        rows = torch.stack([self.task_index[b].to(torch.float64)] + [
            info[f"episode_{k}"][b].to(torch.float64) for k in INFO_OUTCOMES] + [horizon.to(torch.float64)], 1)
        for task, *outcomes in rows.cpu().tolist():
            window = self.windows[self.task_names[int(task)]]
            for k, v in zip(EPISODE_OUTCOMES, outcomes):
                window[k].append(v)

    # ---- evaluation ------------------------------------------------------------------------------
    def evaluate(self, splits=("eval",), record: bool = False) -> Dict:
        if self.eval_builder is None:
            return {}
        main = TaskLayout((self.task.name,), (self.task.env_id,), (0,), (self.eval_onehot,),
                          self.scale.eval_envs, self.task.max_tasks)
        results = {}
        self.model.eval()
        for split in splits:
            # Eval envs are kept for the whole run (worker start-up is expensive); each evaluation
            # resets them with the same seed, so successive evaluations see the same episodes.
            def env_for(difficulty, split=split):
                if (split, difficulty) not in self.eval_envs:
                    self.eval_envs[(split, difficulty)] = self.eval_builder(
                        main, 10_000 + self.seed, split, difficulty)
                return self.eval_envs[(split, difficulty)]

            by_protocol = evaluate_protocols(self.model, env_for, task_quotas(self.task, self.task.difficulty,
                                                                             self.scale.eval_episodes),
                                             seed=10_000 + self.seed,
                                             recorder=self.recorder if record else None,
                                             record_episodes=self.scale.eval_record_episodes)
            write_eval_json(self.run_dir / "eval.json", self.env_steps, str(self.ckpt_path), split, by_protocol)
            results[split] = by_protocol[STOCHASTIC]
            self.last_eval_deterministic[split] = by_protocol[DETERMINISTIC]
        self.model.train()
        self.last_eval = results
        return results

    def _eval_row(self, results: Dict) -> Dict:
        """metrics.jsonl keys of an evaluation: eval/<split>/<difficulty>/<metric> for sampled
        actions, ..._deterministic for the action mean."""
        row = {}
        for split, res in results.items():
            for d, m in res.items():
                row.update({f"eval/{split}/{d}/{n}": v for n, v in m.items()})
                det = self.last_eval_deterministic.get(split, {}).get(d, {})
                row.update({f"eval/{split}/{d}/{n}_deterministic": v for n, v in det.items() if n != "episodes"})
        return row

    # ---- main loop -------------------------------------------------------------------------------
    def run(self) -> Dict:
        ck = self.check_resume()  # first: a refused resume leaves the run directory as it was
        self._write_status(RUNNING, steps=self.env_steps)
        self.recorder = Recorder(self.run_dir / "recording.rrd" if self.record_rerun else None)
        bar = None
        try:
            if ck is not None:
                resume = self._checked[0]
                self._restore(ck, resume)
                self._checked = None  # the model holds it now
                if self.dist.is_main:
                    self.metrics.truncate_after(self.update)
                print(f"resumed from {resume} at update {self.update} ({self.env_steps} steps)")
            else:
                self._open_stage(0)
            total_updates = sum(s.updates for s in self.stages)
            total_steps = (sum(s.updates * s.layout.num_envs for s in self.stages)
                           * self.ppo.rollout_steps * self.dist.world_size)
            if self.progress_bar:
                from tqdm import tqdm

                bar = tqdm(total=total_steps, initial=self.env_steps, unit="step", dynamic_ncols=True)
            while self.update < total_updates:
                stage, k = self._stage_of(self.update)
                if stage != self.stage:
                    self._open_stage(stage)
                elif self.rebuild_every and self.update % self.rebuild_every == 0 \
                        and self.update != self.opened_at:
                    self._rebuild_scenes()
                frac = lr_fraction(self.stages, stage, k, self.ppo.lr_decay_horizon)
                self.algo.set_lr(self.ppo.lr * frac)
                t0 = time.perf_counter()
                self._rollout()
                t1 = time.perf_counter()
                losses = self.update_policy()
                t2 = time.perf_counter()
                self.update += 1
                row = self._metrics_row(losses, t1 - t0, t2 - t1, self.ppo.lr * frac)
                if self.scale.eval_every > 0 and self.update % self.scale.eval_every == 0 \
                        and self.update < total_updates:
                    row.update(self._eval_row(self.evaluate()))
                self._write_metrics(row)
                self.recorder.scalars(self.env_steps, {k: v for k, v in row.items() if "/" in k})
                if self.update % self.scale.checkpoint_every == 0 or self.update == total_updates:
                    self.save()
                if self.status is not None:
                    self.status.steps = self.env_steps
                if bar is not None:
                    main_succ = row.get(f"train/success/{self.task.name}")
                    bar.set_postfix(upd=self.update, sps=f"{row['time/steps_per_s']:.0f}",
                                    succ="-" if main_succ is None else f"{main_succ:.2f}")
                    bar.update(self.ppo.rollout_steps * self.env.num_envs * self.dist.world_size)
                if self.on_update is not None:
                    self.on_update(self.update)
            if bar is not None:
                bar.close()
                bar = None
            results = self.evaluate(splits=("train", "eval"), record=True)
            if results:
                row = {"step": self.env_steps, "update": self.update, **self._eval_row(results)}
                self._write_metrics(row)
                self.recorder.scalars(self.env_steps, {k: v for k, v in row.items() if "/" in k})
            self._write_status(COMPLETED, steps=self.env_steps)
            return results
        except NonFiniteLossError as exc:
            msg = (f"{exc}; stopped, the last good checkpoint is kept at {self.ckpt_path}"
                   if self.ckpt_path.exists() else f"{exc}; stopped before any checkpoint")
            self._write_status(FAILED, msg, self.env_steps)
            raise NonFiniteLossError(msg) from exc
        except BaseException as exc:
            self._write_status(FAILED, f"{type(exc).__name__}: {exc}", self.env_steps)
            raise
        finally:
            if bar is not None:
                bar.close()
            self.recorder.close()
            self.close_envs()

    def _metrics_row(self, losses: Dict[str, float], t_roll: float, t_upd: float, lr: float) -> Dict:
        row = {"step": self.env_steps, "update": self.update, "train/stage": self.stage}
        ids = self.layout.onehot_indices
        task_of_id = {oid: self.task_names[self.layout.tasks[ids.index(oid)]] for oid in sorted(set(ids))}
        local = {f"losses/{k}": v for k, v in losses.items()}
        for oid, name in task_of_id.items():
            local[f"losses/value_mean/{name}"] = float(self.storage.values[:, self.onehot_index == oid].mean())
        row.update(aggregate_metrics(local, None, self.dist))  # mean over data-parallel ranks
        head = self.model.value_head
        # [task, outcome, (sum, episodes)], summed over data-parallel ranks. Each outcome is counted
        # apart: a checkpoint from before an outcome existed resumes without its window.
        w = self.windows
        sums = torch.tensor([[[sum(w[n][k]), len(w[n][k])] for k in EPISODE_OUTCOMES] for n in self.task_names],
                            dtype=torch.float64)
        sums = all_reduce_sum(sums, self.dist)
        stepped = {self.task_names[t] for t in self.layout.tasks}  # e.g. no aux envs in a curriculum's stage 2
        js, jp = EPISODE_OUTCOMES.index("success"), EPISODE_OUTCOMES.index("picked")
        for i, name in enumerate(self.task_names):
            for j, k in enumerate(EPISODE_OUTCOMES):
                if name in stepped and sums[i, j, 1] > 0:
                    row[f"train/{k}/{name}"] = float(sums[i, j, 0] / sums[i, j, 1])
            if name in stepped and sums[i, jp, 0] > 0:  # of the episodes that picked, the share that succeeded
                row[f"train/finish/{name}"] = float(sums[i, js, 0] / sums[i, jp, 0])
        std = self.model.log_std.detach().exp().cpu().tolist()  # the same on every rank
        row.update({f"train/action_std/{d}": s for d, s in zip(ACTION_DIM_NAMES, std)})
        for oid, name in task_of_id.items():  # PopArt: the same on every rank
            row[f"losses/popart_mu/{name}"] = float(head.mu[oid])
            row[f"losses/popart_sigma/{name}"] = float(head.sigma[oid])
        steps = self.ppo.rollout_steps * self.env.num_envs * self.dist.world_size
        row["time/rollout_s"] = t_roll
        row["time/update_s"] = t_upd
        row["time/steps_per_s"] = steps / max(1e-9, t_roll + t_upd)
        row["train/lr"] = lr
        return row
