"""The multi-task batched env over the kinematic twin: one KinematicHomeEnv whose sub-env b runs the
task of slot b, under tasks.multitask.VectorTaskEnv (per-task horizons, auto-reset, episode stats)."""
from __future__ import annotations

from tasks.kinematic.env import KinematicHomeEnv
from tasks.multitask.envspec import entry_object
from tasks.multitask.vector import VectorTaskEnv

# the constructor kwargs of tasks.multitask.envspec.env_make_kwargs that the twin does not take
NOT_FOR_THE_TWIN = ("num_envs", "sim_backend")


def slot_specs(env_ids: list, envs_per_task: int) -> list:
    """The world task spec name of each slot (task-major), from each env id's class."""
    names = []
    for e in env_ids:
        cls = entry_object(e)
        spec = getattr(cls, "default_task", None)
        if spec is None:
            raise ValueError(f"{e} is not a world env (its class has no default_task): the kinematic twin runs "
                             "only the world's tasks (tasks.catalog.TASK_IDS)")
        if getattr(cls, "hosts_distractors", False):
            raise ValueError(f"{e} needs distractor objects and a camera, which the kinematic twin does not have")
        names += [spec] * envs_per_task
    return names


def make_kinematic_env(env_ids: list, envs_per_task: int, onehot_index: list, num_tasks_max: int,
                       make_kwargs: dict, seed: int = 0, device="cpu") -> VectorTaskEnv:
    """VectorTaskEnv over one twin of len(env_ids) * envs_per_task sub-envs on `device`. The world's
    kwargs (split, difficulty, obs_mode, force_threshold, ...) are the main task's make kwargs."""
    kw = {k: v for k, v in make_kwargs[env_ids[0]].items() if k not in NOT_FOR_THE_TWIN}
    twin = KinematicHomeEnv(num_envs=len(env_ids) * envs_per_task, task_names=slot_specs(env_ids, envs_per_task),
                            num_tasks_max=num_tasks_max, device=device, **kw)
    return VectorTaskEnv(env_ids, envs_per_task, onehot_index, num_tasks_max, make_kwargs, seed=seed, env=twin)
