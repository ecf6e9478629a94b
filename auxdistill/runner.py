"""The training loop: rollouts over the multi-task env, updates, checkpoints. Resume policy
(auxdistill.resume), statistics (auxdistill.metrics), evaluation during training
(auxdistill.training_eval) and the run directory's files (auxdistill.rundir) live apart. Methods
differ only by config (task layouts per stage, lambda); no method is a code path."""
from __future__ import annotations

import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np
import torch

from auxdistill.algorithm import AuxDistillPPO, NonFiniteLossError
from auxdistill.checkpoint import CheckpointError, save_checkpoint
from auxdistill.config.schema import (AuxConfig, MethodConfig, PolicyConfig, PPOConfig, ScaleConfig,
                                      TaskConfig, TrainConfig)
from auxdistill.distributed import SINGLE_PROCESS, DistributedContext, broadcast_module
from auxdistill.envs.factory import TaskLayout, layouts_for
from auxdistill.metrics import EpisodeWindows, update_row
from auxdistill.model import ActorCritic
from auxdistill.relevance import Relevance
from auxdistill.resume import ResumeCheck, ResumeSettings, rank_state_of
from auxdistill.rundir import (COMPLETED, DETERMINISTIC, FAILED, RUNNING, STOCHASTIC, MetricsLog, RunDir, format_error,
                               write_status)
from auxdistill.runlog import Recorder
from auxdistill.storage import Columns, RolloutStorage
from auxdistill.training_eval import TrainingEvaluator, eval_row
from tasks.api import ACTION_DIM, STATE_VERSION

# (layout, seed) -> env, or an env object itself; eval builder: (layout, seed, split, difficulty)
EnvBuilder = Callable[..., object]
PLAN_INFO = ("plan_receptacle", "plan_picked", "plan_opened")  # the info keys the relevance reads


@dataclass(frozen=True)
class RunnerConfig:
    """The config sections training reads."""

    task: TaskConfig
    aux: AuxConfig
    method: MethodConfig
    policy: PolicyConfig
    ppo: PPOConfig
    scale: ScaleConfig
    seed: int
    rebuild_every: int = 0  # sim.rebuild_every

    @classmethod
    def of(cls, cfg: TrainConfig) -> "RunnerConfig":
        return cls(cfg.task, cfg.aux, cfg.method, cfg.policy, cfg.ppo, cfg.scale, cfg.seed, cfg.sim.rebuild_every)


@dataclass(frozen=True)
class EnvBuilders:
    train: EnvBuilder  # or an env object (single-stage runs)
    eval: Optional[EnvBuilder] = None  # None: no evaluation


@dataclass(frozen=True)
class RunOptions:
    record_rerun: bool = True
    progress_bar: bool = False
    on_update: Optional[Callable[[int], None]] = None  # called after each update (tests, benchmarks)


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


class Runner:
    def __init__(self, config: RunnerConfig, envs: EnvBuilders, run_dir: str | Path,
                 resume: ResumeSettings = ResumeSettings(), options: RunOptions = RunOptions(),
                 dist: DistributedContext = SINGLE_PROCESS):
        # Data parallel (torchrun): every rank steps its own envs (seeds offset by rank) and
        # averages gradients; only rank 0 writes files, evaluates and logs aggregated metrics.
        self.dist = dist
        self.rank_seed = 100_003 * dist.rank  # offsets every seed of this rank's rollouts
        self.cfg = c = config
        self.task, self.ppo, self.scale, self.seed = c.task, c.ppo, c.scale, c.seed
        self.dir = RunDir(run_dir)
        self.dir.path.mkdir(parents=True, exist_ok=True)
        self.env_builder = envs.train
        self.record_rerun = options.record_rerun and dist.is_main
        self.progress_bar = options.progress_bar and dist.is_main
        self.on_update = options.on_update
        self.config_record = resume.config  # kept in every checkpoint
        self.task_names = [c.task.name] + [t.name for t in c.aux.tasks]
        env_ids = [c.task.env_id] + [t.env_id for t in c.aux.tasks]
        layouts = layouts_for(self.task_names, env_ids, c.scale.envs_per_task, c.task.max_tasks,
                              c.method.train_aux_tasks, c.method.curriculum_aux_fraction > 0)
        # The step budget counts every rank's env steps.
        self.stages = plan_stages(layouts, c.scale.total_steps // dist.world_size, c.ppo.rollout_steps,
                                  c.method.curriculum_aux_fraction)
        if self.planned_steps > c.scale.total_steps and dist.is_main:  # every stage runs at least one update
            print(f"note: scale.total_steps={c.scale.total_steps} is less than whole updates allow; "
                  f"running {self.planned_steps} env steps")
        last = self.stages[-1].layout
        self.eval_onehot = last.onehot_indices[last.tasks.index(0)]
        self.relevance = Relevance([t.relevant_when for t in c.aux.tasks]) if c.aux.tasks else None
        self.aux_onehot_ids = list(range(1, len(c.aux.tasks) + 1))
        self.resume = ResumeCheck(resume, self.dir, self.task_names, dist.world_size)
        self.evaluator = (TrainingEvaluator(c.task, c.scale, c.seed, self.eval_onehot, envs.eval, self.dir)
                          if envs.eval is not None and dist.is_main else None)
        self.metrics = MetricsLog(self.dir.path)
        self.episodes = EpisodeWindows(self.task_names)
        self.env = self.model = self.algo = None
        self.env_steps = 0
        self.update = 0
        self.opened_at: Optional[int] = None  # the update at which the envs started fresh episodes
        self.last_eval: Dict = {}  # split -> {difficulty: cell}, sampled actions (the tables' protocol)
        self.last_eval_deterministic: Dict = {}  # the same for the action mean

    @property
    def planned_updates(self) -> int:
        return sum(st.updates for st in self.stages)

    @property
    def planned_steps(self) -> int:
        return (sum(st.updates * st.layout.num_envs for st in self.stages) * self.ppo.rollout_steps
                * self.dist.world_size)

    @property
    def windows(self) -> dict:
        return self.episodes.windows

    # ---- main loop -------------------------------------------------------------------------------
    def run(self) -> Dict:
        """Trains to the planned updates (resuming where the resume settings say), then evaluates;
        returns split -> {difficulty: cell} of the sampled-action protocol."""
        ck = self.check_resume()  # first: a refused resume leaves the run directory as it was
        self._write_status(RUNNING)
        self.recorder = Recorder(self.dir.recording if self.record_rerun else None)
        bar = None
        try:
            if ck is not None:
                self._restore(ck, self.resume.source)
            else:
                self._open_stage(0)
            bar = self._progress_bar()
            while self.update < self.planned_updates:
                stage, k = self._stage_of(self.update)
                if stage != self.stage:
                    self._open_stage(stage)
                elif self.cfg.rebuild_every and self.update % self.cfg.rebuild_every == 0 \
                        and self.update != self.opened_at:
                    self._rebuild_scenes()
                lr = self.ppo.lr * lr_fraction(self.stages, stage, k, self.ppo.lr_decay_horizon)
                self.algo.set_lr(lr)
                t0 = time.perf_counter()
                self._rollout()
                t1 = time.perf_counter()
                losses = self.update_policy()
                t2 = time.perf_counter()
                self.update += 1
                row = update_row(step=self.env_steps, update=self.update, stage=self.stage, layout=self.layout,
                                 task_names=self.task_names, losses=losses, storage=self.storage,
                                 model=self.model, windows=self.episodes, t_roll=t1 - t0, t_upd=t2 - t1,
                                 lr=lr, dist=self.dist)
                if self.scale.eval_every > 0 and self.update % self.scale.eval_every == 0 \
                        and self.update < self.planned_updates:
                    row.update(eval_row(self._evaluate(("eval",))))
                self._log(row)
                if self.update % self.scale.checkpoint_every == 0 or self.update == self.planned_updates:
                    self.save()
                if bar is not None:
                    self._advance_bar(bar, row)
                if self.on_update is not None:
                    self.on_update(self.update)
            if bar is not None:
                bar.close()
                bar = None
            results = self._evaluate(("train", "eval"), record=True)
            if results:
                self._log({"step": self.env_steps, "update": self.update, **eval_row(results)})
            self._write_status(COMPLETED)
            return self.last_eval
        except NonFiniteLossError as exc:
            msg = (f"{exc}; stopped, the last good checkpoint is kept at {self.dir.checkpoint}"
                   if self.dir.checkpoint.exists() else f"{exc}; stopped before any checkpoint")
            stopped = NonFiniteLossError(msg)
            self._write_status(FAILED, format_error(stopped))
            raise stopped from exc
        except BaseException as exc:
            self._write_status(FAILED, format_error(exc) or type(exc).__name__)
            raise
        finally:
            if bar is not None:
                bar.close()
            self.recorder.close()
            self.close_envs()

    # ---- one update, in parts (benchmarks time the phases separately) ---------------------------
    def collect_rollout(self) -> None:
        """One rollout into the storage, opening the first stage if no env is open yet."""
        if self.env is None:
            self._open_stage(0)
        self._rollout()

    def update_policy(self) -> Dict[str, float]:
        """The update phase on the rollout in the storage; returns the loss metrics."""
        return self.algo.update(self.storage)

    def close_envs(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None
        if self.evaluator is not None:
            self.evaluator.close()

    def _rollout(self) -> None:
        env, algo, st = self.env, self.algo, self.storage
        onehot = st.onehot_index
        st.set_initial_hidden(self.hidden)
        for t in range(self.ppo.rollout_steps):
            action, logp, value, hidden = algo.act(self.obs, self.hidden, self.starts, onehot)
            st.insert(t, self.obs, self.starts, self.plan, action, logp, value)
            obs, reward, term, trunc, info = env.step(action.clamp(-1.0, 1.0))
            done = info["episode_done"]
            any_trunc, any_done = torch.stack([trunc.any(), done.any()]).tolist()  # one host read a step
            final_values = torch.zeros_like(reward)
            if any_trunc:
                fv = algo.value_after(info["final_obs"], hidden, onehot)
                final_values = torch.where(trunc, fv, final_values)
            st.insert_outcome(t, reward, term, trunc, final_values)
            if any_done:
                self.episodes.record(done, trunc, info, self.task_index)
            self.obs, self.hidden = obs, hidden
            self.plan = {k: info[k] for k in PLAN_INFO}
            self.starts = term | trunc
        st.last_values.copy_(algo.value_after(self.obs, self.hidden, onehot, self.starts))
        self.env_steps += self.ppo.rollout_steps * env.num_envs * self.dist.world_size

    # ---- stages and their envs -------------------------------------------------------------------
    def _stage_of(self, update: int):
        start = 0
        for i, st in enumerate(self.stages):
            if update < start + st.updates:
                return i, update - start
            start += st.updates
        return len(self.stages) - 1, self.stages[-1].updates

    def _open_stage(self, i: int, state: Optional[dict] = None):
        """The envs, storage (and, the first time, the model) of stage i, from a saved rollout
        state where one is given."""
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
        is_main = self.task_index == 0
        columns = Columns(torch.as_tensor(layout.onehot_index, device=dev), is_main,
                          torch.where(is_main, torch.tensor(self.ppo.gamma_main, device=dev),
                                      torch.tensor(self.ppo.gamma_aux, device=dev)))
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
            self._build_model(env)
        if fresh:
            self.hidden = self.model.initial_hidden(env.num_envs, dev)
        self.storage = RolloutStorage(self.ppo.rollout_steps, env.num_envs, env.obs_shapes,
                                      {k: v.dtype for k, v in self.obs.items()}, ACTION_DIM,
                                      self.cfg.policy.num_layers, self.cfg.policy.hidden_size, dev,
                                      self.ppo.depth_storage, columns)
        self.stage = i
        self.opened_at = self.update if fresh else None  # envs just built: no rebuild at once

    def _build_model(self, env) -> None:
        c = self.cfg
        torch.manual_seed(self.seed)
        self.model = ActorCritic(env.obs_shapes, ACTION_DIM, c.task.max_tasks, c.policy,
                                 self.ppo.popart_beta).to(env.device)
        broadcast_module(self.model, self.dist)
        self.algo = AuxDistillPPO(self.model, self.ppo, c.method.distill_coef, self.relevance,
                                  self.aux_onehot_ids, seed=self.seed + self.rank_seed,
                                  distill_kl_reduction=c.method.distill_kl_reduction, dist=self.dist)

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

    # ---- checkpoints and resume ------------------------------------------------------------------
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
            "windows": self.episodes.state_dict(),
        }

    def _payload(self) -> dict:
        head = self.model.value_head
        return {
            "model": self.model.state_dict(),
            "optimizer": self.algo.optimizer.state_dict(),
            "popart": {"mu": head.mu.clone(), "nu": head.nu.clone(), "count": head.count.clone()},
            "env_steps": self.env_steps, "world_size": self.dist.world_size, "state_version": STATE_VERSION,
            **self._rank_state(),  # rank 0's; other ranks keep theirs in their rank checkpoint
            "algo_updates": self.algo.num_updates_done,
            "config": self.config_record, "task_names": self.task_names,
            "eval_onehot": self.eval_onehot, "action_dim": ACTION_DIM,
        }

    def save(self) -> Optional[Path]:
        if not self.dist.is_main:
            save_checkpoint(RunDir.rank_checkpoint(self.dir.checkpoint, self.dist.rank), self._rank_state())
            return None
        return save_checkpoint(self.dir.checkpoint, self._payload())

    def check_resume(self) -> Optional[dict]:
        """The checkpoint this run would resume from, loaded and checked to fit (CheckpointError
        naming the difference), or None for a fresh start. Writes nothing."""
        return self.resume.checkpoint()

    def _restore(self, ck: dict, path: Path) -> None:
        self.update, self.env_steps = ck["update"], ck["env_steps"]
        own = ck if self.dist.is_main else rank_state_of(path, self.dist.rank, ck["update"])
        stage, _ = self._stage_of(self.update)
        self._open_stage(stage, own["runner"] if own is not None and own["stage"] == stage else None)
        try:
            self.model.load_state_dict(ck["model"])
            self.algo.optimizer.load_state_dict(ck["optimizer"])
        except (RuntimeError, ValueError, KeyError) as exc:
            raise CheckpointError(f"checkpoint {path} does not fit this model: {exc}") from exc
        self.algo.num_updates_done = ck.get("algo_updates", self.update)
        self.resume.release()  # the model holds it now
        if own is not None:
            self.algo.generator.set_state(own["algo_rng"])
            torch.set_rng_state(own["torch_rng"])
            np.random.set_state(own["numpy_rng"])
            random.setstate(own["python_rng"])
            self.episodes.load_state_dict(own.get("windows", {}))
        else:  # fresh episodes above; fresh, rank-distinct sampling noise too
            self.algo.generator.manual_seed(self.seed + self.rank_seed + 7919 * self.update)
        if self.dist.is_main:
            self.metrics.truncate_after(self.update)
        print(f"resumed from {path} at update {self.update} ({self.env_steps} steps)")

    # ---- evaluation, logs, progress --------------------------------------------------------------
    def _evaluate(self, splits, record: bool = False) -> Dict:
        """split -> protocol -> cells of the current policy (empty without an evaluator)."""
        if self.evaluator is None:
            return {}
        results = self.evaluator.evaluate(self.model, self.env_steps, splits,
                                          self.recorder if record else None)
        self.last_eval = {s: r[STOCHASTIC] for s, r in results.items()}
        self.last_eval_deterministic.update({s: r[DETERMINISTIC] for s, r in results.items()})
        return results

    def _log(self, row: Dict) -> None:
        if self.dist.is_main:
            self.metrics.write(row)
        self.recorder.scalars(self.env_steps, {k: v for k, v in row.items() if "/" in k})

    def _write_status(self, status: str, error: Optional[str] = None) -> None:
        if self.dist.is_main:
            write_status(self.dir.path, status, error, self.env_steps)

    def _progress_bar(self):
        if not self.progress_bar:
            return None
        from tqdm import tqdm

        return tqdm(total=self.planned_steps, initial=self.env_steps, unit="step", dynamic_ncols=True)

    def _advance_bar(self, bar, row: Dict) -> None:
        main_succ = row.get(f"train/success/{self.task.name}")
        bar.set_postfix(upd=self.update, sps=f"{row['time/steps_per_s']:.0f}",
                        succ="-" if main_succ is None else f"{main_succ:.2f}")
        bar.update(self.ppo.rollout_steps * self.env.num_envs * self.dist.world_size)
