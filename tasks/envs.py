"""Registers the world's environments with ManiSkill (`import tasks.envs`, then gym.make(...)).

Kept out of tasks/__init__.py so that `tasks.catalog` stays import-light.
"""
from __future__ import annotations

from mani_skill.utils.registration import register_env

from tasks.world import FetchHomeEnv


@register_env("FetchRearrange-v0", max_episode_steps=1500)
class FetchRearrangeEnv(FetchHomeEnv):
    """Main task (paper: Object-Rearrangement). kwargs: split, difficulty, receptacles, camera_size,
    force_threshold, num_tasks_max, onehot_index, data_dir, plus ManiSkill's standard kwargs."""

    default_task = "rearrange"

    def __init__(self, *args, **kwargs):
        if "task_names" in kwargs and list(kwargs["task_names"]) != ["rearrange"] * len(kwargs["task_names"]):
            raise ValueError("FetchRearrange-v0 runs only the 'rearrange' task; use FetchHome-v0 for a task mix")
        super().__init__(*args, **kwargs)


@register_env("FetchHome-v0", max_episode_steps=1500)
class FetchHomeMixEnv(FetchHomeEnv):
    """The world with any task mix: task_names=[...] (one per sub-scene, or one for all)."""


# the aux tasks of issue 4 register their own ids (FetchPick-v0, FetchPlace-v0, ...) on import
import tasks.aux_tasks  # noqa: E402,F401


def _single(task: str, doc: str):
    class _Env(FetchHomeEnv):
        default_task = task

        def __init__(self, *args, **kwargs):
            if "task_names" in kwargs:
                raise ValueError(f"this env runs only the {task!r} task; use FetchHome-v0 for a task mix")
            super().__init__(*args, **kwargs)
    _Env.__doc__ = doc
    _Env.__name__ = _Env.__qualname__ = "Fetch" + "".join(p.title() for p in task.split("_")) + "Env"
    return _Env


# aux tasks of issue 4 (specs in tasks/specs.py; their scripted oracles are not written yet)
for _id, _task, _h in (("FetchPick-v0", "pick", 700), ("FetchPlace-v0", "place", 700),
                       ("FetchOpenFridge-v0", "open_fridge", 600), ("FetchOpenCabinet-v0", "open_cabinet", 600),
                       ("FetchPickFromFridge-v0", "pick_from_fridge", 700)):
    globals()[_task] = register_env(_id, max_episode_steps=_h)(_single(_task, f"Aux task {_task!r} (tasks/specs.py)."))
import tasks.category_pick  # noqa: E402,F401  (FetchCategoryPick-v0, FetchCoordinatePick-v0)
