"""The world's env classes, one per env id of tasks.catalog.WORLD_ENVS (made from its task and
host) plus FetchHome-v0 for any task mix, and their registration with ManiSkill and gymnasium.

`register_world_envs()` registers them (again it does nothing); importing this module calls it,
so `import tasks.world_envs` then `gym.make(...)` works, as does gymnasium's own registry through
tasks/registration.py in any process.
"""
from __future__ import annotations

from tasks.catalog import MIX_ENV_ID, WORLD_ENVS
from tasks.category_pick import FetchCategoryHomeEnv
from tasks.registration import register_world_env
from tasks.world import FetchHomeEnv

HOSTS = {"home": FetchHomeEnv, "category": FetchCategoryHomeEnv}


class FetchHomeMixEnv(FetchHomeEnv):
    """The world with any task mix: task_names=[...] (one per sub-scene, or one for all)."""


def _single_task_env(env_id: str, task: str, host: type) -> type:
    """The env class of one world id: its host running `task` (a category host also runs the
    Category / Coordinate Pick mix, which the GPU batch builds through it)."""

    def __init__(self, *args, **kwargs):
        names = kwargs.get("task_names")
        if host is FetchHomeEnv and names is not None and any(n != task for n in names):
            raise ValueError(f"{env_id} runs only the {task!r} task; use {MIX_ENV_ID} for a task mix")
        host.__init__(self, *args, **kwargs)

    name = env_id.split("-v")[0] + "Env"
    return type(name, (host,), {"__init__": __init__, "default_task": task, "__module__": __name__,
                                "__qualname__": name, "__doc__": f"{env_id}: the {task!r} task ({host.__name__})."})


ENV_CLASSES = {env_id: _single_task_env(env_id, task, HOSTS[host]) for env_id, (task, _, host) in WORLD_ENVS.items()}
ENV_CLASSES[MIX_ENV_ID] = FetchHomeMixEnv
globals().update({cls.__name__: cls for cls in ENV_CLASSES.values()})  # importable by name, as classes are


def register_world_envs() -> None:
    """Every id of ENV_CLASSES into ManiSkill's and gymnasium's registries (once per process)."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    for env_id, cls in ENV_CLASSES.items():
        if REGISTERED_ENVS.get(env_id) is None or REGISTERED_ENVS[env_id].cls is not cls:
            register_world_env(env_id)(cls)


register_world_envs()
