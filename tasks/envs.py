"""Registers the world's environments with ManiSkill and gymnasium (`import tasks.envs`, then
gym.make(...)); tasks/registration.py also registers the ids without this import, in any process.

Kept out of tasks/__init__.py so that `tasks.catalog` stays import-light.
"""
from __future__ import annotations

from mani_skill.utils.registration import REGISTERED_ENVS

from tasks import episodes as E
from tasks.registration import register_world_env
from tasks.world import FetchHomeEnv


@register_world_env("FetchRearrange-v0")
class FetchRearrangeEnv(FetchHomeEnv):
    """Main task (paper: Object-Rearrangement). kwargs: split, difficulty, receptacles, camera_size,
    force_threshold, num_tasks_max, onehot_index, data_dir, plus ManiSkill's standard kwargs."""

    default_task = "rearrange"

    def __init__(self, *args, **kwargs):
        if "task_names" in kwargs and list(kwargs["task_names"]) != ["rearrange"] * len(kwargs["task_names"]):
            raise ValueError("FetchRearrange-v0 runs only the 'rearrange' task; use FetchHome-v0 for a task mix")
        super().__init__(*args, **kwargs)


@register_world_env("FetchHome-v0")
class FetchHomeMixEnv(FetchHomeEnv):
    """The world with any task mix: task_names=[...] (one per sub-scene, or one for all)."""


# the aux tasks of issue 4 register their own ids (FetchPick-v0, FetchPlace-v0, ...) on import
import tasks.aux_tasks  # noqa: E402,F401
import tasks.category_pick  # noqa: E402,F401  (FetchCategoryPick-v0, FetchCoordinatePick-v0)


def episode_list_sizes(env_id: str, split: str, difficulties=("all",), receptacles=None, kinds=None,
                       data_dir=None) -> dict:
    """difficulty -> how many episodes env_id's fixed list holds for the split (the indices that
    reset(options={"episode_index": ...}) accepts), without building the env."""
    from tasks import specs as S

    task = getattr(REGISTERED_ENVS[env_id].cls, "default_task", None) if env_id in REGISTERED_ENVS else None
    if task is None:
        raise ValueError(f"{env_id} is not a world env (no fixed episode list)")
    episodes = _episodes_to_count(split, data_dir)  # read once for every difficulty
    return {d: len(S.TASK_SPECS[task].filter_episodes(episodes, d, receptacles, kinds)) for d in difficulties}


_COUNTED: dict = {}  # cache file -> ((mtime_ns, size), its episodes)


def _episodes_to_count(split: str, data_dir=None) -> list:
    """E.load_episodes, kept per cache file while the file is unchanged: counting reads the same
    12,000 training episodes (about a second of JSON) for every check, and only reads them."""
    path = E.cache_path(split, data_dir)
    if not path.exists():
        E.load_episodes(split, data_dir)  # generates the cache file
    stat = path.stat()
    stamp = (stat.st_mtime_ns, stat.st_size)
    kept = _COUNTED.get(path)
    if kept is None or kept[0] != stamp:
        kept = _COUNTED[path] = (stamp, E.load_episodes(split, data_dir))
    return kept[1]
