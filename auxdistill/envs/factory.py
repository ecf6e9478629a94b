"""Builds the batched multi-task env for a task layout: the real ManiSkill env through
tasks.multitask.make_multitask_env, or the toy twin (auxdistill/envs/toy.py) when
`sim.toy_env` is true. The runner never calls this itself: the entry point passes a builder in.

The real env is asked for with these keyword arguments:
  env_ids          env id of each task that gets envs, in slot order (main first where trained)
  envs_per_task    M sub-envs per listed task (slots grouped by task)
  onehot_index     one-hot id per listed task (the RL Curriculum's stage 2 shows the main task
                   under the fresh id N + 1)
  num_tasks_max    one-hot width (task.max_tasks)
  obs_mode, camera_size, target_frame     obs.mode / obs.camera_size / obs.target_frame
  split, difficulty, receptacles, kinds   task.split / task.difficulty / task.receptacles / task.kinds
                                          (evaluation overrides split and difficulty)
  sim_backend, num_workers                sim.backend / sim.num_workers
  seed             base seed (the runner derives one per stage and per evaluation)
  force_threshold, skill_force_threshold   sim.force_threshold / sim.skill_force_threshold (the
                   main tasks' and the skills' limits) while training, None for evaluation
  device           sim.device, the torch device of the returned tensors
With obs.prev_action the env is wrapped in envs/prev_action.PrevActionObs (obs key "prev_action").
The learner reads slot task ids from the layout, not from env.task_index (whose numbering is
relative to the env_ids passed)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence

import torch

from auxdistill.config.schema import ObsConfig, SimConfig, TaskConfig, WorldConfig


class EnvBuildError(RuntimeError):
    """The env for a layout could not be built; the message names the env ids and the cause."""


@dataclass(frozen=True)
class TaskLayout:
    """Which task each sub-env runs and which one-hot id it shows.

    task_names/env_ids list the run's tasks [main, aux_1, ..., aux_N]; slots are grouped by task
    (envs_per_task consecutive slots for each entry of `tasks`), slot b shows onehot[b]."""

    task_names: tuple
    env_ids: tuple
    tasks: tuple  # indices into task_names that get envs, in slot order
    onehot_indices: tuple  # one-hot id per entry of `tasks`
    envs_per_task: int
    num_tasks_max: int

    @property
    def task_index(self) -> List[int]:
        return [t for t in self.tasks for _ in range(self.envs_per_task)]

    @property
    def onehot_index(self) -> List[int]:
        return [o for o in self.onehot_indices for _ in range(self.envs_per_task)]

    @property
    def num_envs(self) -> int:
        return len(self.tasks) * self.envs_per_task


def world_kwargs(world: WorldConfig | None) -> dict:
    """The world env kwargs of a world config (None: the world's own defaults)."""
    if world is None:
        return {}
    return dict(arm_step=float(world.arm_step), release_rule=world.release_rule, open_reward=world.open_reward,
                rest_pose=world.rest_pose, self_collision=bool(world.self_collision),
                open_grasp_rule=world.open_grasp_rule, force_rule=world.force_rule, handle_hold=world.handle_hold,
                base_motion=world.base_motion)


def make_env(layout: TaskLayout, task: TaskConfig, obs: ObsConfig, sim: SimConfig, seed: int,
             split: str | None = None, difficulty: str | None = None, training: bool = True,
             envs_per_task: int | None = None, world: WorldConfig | None = None):
    """The env for `layout` (optionally overriding split / difficulty / envs per task, for eval);
    `world`: the world's rules (None: its defaults)."""
    env = _make_env(layout, task, obs, sim, seed, split, difficulty, training, envs_per_task, world)
    if obs.prev_action:
        from auxdistill.envs.prev_action import PrevActionObs

        return PrevActionObs(env)
    return env


def _make_env(layout: TaskLayout, task: TaskConfig, obs: ObsConfig, sim: SimConfig, seed: int,
              split: str | None, difficulty: str | None, training: bool, envs_per_task: int | None,
              world: WorldConfig | None):
    split = split or task.split
    difficulty = difficulty or task.difficulty
    m = envs_per_task or layout.envs_per_task
    used_env_ids = [layout.env_ids[t] for t in layout.tasks]
    if (sim.device.startswith("cuda") or sim.backend == "physx_cuda") and not torch.cuda.is_available():
        raise EnvBuildError(f"sim.device={sim.device}, sim.backend={sim.backend} need a CUDA GPU, and this "
                            f"torch build sees none (torch {torch.__version__}); use sim=cpu")
    if sim.toy_env:
        from auxdistill.envs.toy import ToyTaskEnv

        return ToyTaskEnv(
            env_ids=list(layout.env_ids),
            task_index=[t for t in layout.tasks for _ in range(m)],
            onehot_index=[o for o in layout.onehot_indices for _ in range(m)],
            num_tasks_max=layout.num_tasks_max,
            obs_mode=obs.mode,
            camera_size=obs.camera_size,
            receptacles=list(task.receptacles),
            kinds=list(task.kinds),
            difficulty=difficulty,
            split=split,
            seed=seed,
            device=sim.device,
        )
    try:
        from tasks.multitask import make_multitask_env
    except ImportError as exc:  # the world package is built beside the learner
        raise EnvBuildError(
            f"tasks.multitask.make_multitask_env is not available ({exc}); "
            "use sim.toy_env=true for the toy env") from exc
    kwargs = dict(
        env_ids=used_env_ids,
        envs_per_task=m,
        onehot_index=list(layout.onehot_indices),
        num_tasks_max=layout.num_tasks_max,
        obs_mode=obs.mode,
        camera_size=obs.camera_size,
        target_frame=obs.target_frame,
        world_kwargs=world_kwargs(world),
        split=split,
        difficulty=difficulty,
        receptacles=list(task.receptacles),
        kinds=list(task.kinds),
        sim_backend=sim.backend,
        num_workers=sim.num_workers,
        seed=seed,
        force_threshold=sim.force_threshold if training else None,
        skill_force_threshold=sim.skill_force_threshold if training else None,
        device=sim.device,
    )
    try:
        return make_multitask_env(**kwargs)
    except Exception as exc:  # bad ids / kwargs (ValueError), a worker failing to start, ...
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise EnvBuildError(f"cannot build the env for {used_env_ids}: {first}") from exc


def episode_list_sizes(env_id: str, split: str, difficulties: Sequence[str], receptacles: Sequence[str],
                       kinds: Sequence[str]) -> dict:
    """difficulty -> episodes in the world's fixed list of env_id (ValueError where the filters
    leave none)."""
    from tasks.registry import episode_list_sizes as sizes

    return sizes(env_id, split, tuple(difficulties), list(receptacles), list(kinds))


def layouts_for(task_names: Sequence[str], env_ids: Sequence[str], envs_per_task: int,
                num_tasks_max: int, train_aux_tasks: bool, curriculum: bool) -> List[TaskLayout]:
    """One layout per training stage over M * (N + 1) envs in all (M = envs_per_task), as the
    config validation counts them. Plain methods: one stage, M envs for each of main + aux tasks;
    monolithic (train_aux_tasks false): all envs on the main task (same compute). RL Curriculum:
    stage 1 M envs per aux task, stage 2 all envs on the main task under the fresh id N + 1."""
    n = len(task_names)
    names, ids = tuple(task_names), tuple(env_ids)
    total = envs_per_task * n
    if curriculum:
        aux = tuple(range(1, n))
        return [
            TaskLayout(names, ids, aux, aux, envs_per_task, num_tasks_max),
            TaskLayout(names, ids, (0,), (n,), total, num_tasks_max),
        ]
    if not train_aux_tasks:
        return [TaskLayout(names, ids, (0,), (0,), total, num_tasks_max)]
    tasks = tuple(range(n))
    return [TaskLayout(names, ids, tasks, tasks, envs_per_task, num_tasks_max)]
