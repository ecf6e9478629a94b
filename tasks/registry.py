"""Every task spec by name (the specs of tasks/task_specs.py and tasks/aux_tasks.py), and the
size of each world env id's fixed episode lists."""
from __future__ import annotations

from tasks import episodes
from tasks.aux_tasks import AUX_SPECS
from tasks.catalog import TASK_OF_ENV
from tasks.task_specs import RearrangeSpec, TaskSpec

TASK_SPECS: dict[str, TaskSpec] = {"rearrange": RearrangeSpec(), **AUX_SPECS}


def task_spec(name: str) -> TaskSpec:
    """The spec called `name`; ValueError naming the known ones otherwise."""
    if name not in TASK_SPECS:
        raise ValueError(f"unknown task {name!r}: expected one of {sorted(TASK_SPECS)}")
    return TASK_SPECS[name]


def episode_list_sizes(env_id: str, split: str, difficulties=("all",), receptacles=None, kinds=None,
                       data_dir=None) -> dict:
    """difficulty -> how many episodes env_id's fixed list holds for the split (the indices that
    reset(options={"episode_index": ...}) accepts), without building the env."""
    task = TASK_OF_ENV.get(env_id)
    if task is None:
        raise ValueError(f"{env_id} is not a world env (no fixed episode list)")
    eps = _episodes_to_count(split, data_dir)  # read once for every difficulty
    return {d: len(TASK_SPECS[task].filter_episodes(eps, d, receptacles, kinds)) for d in difficulties}


_COUNTED: dict = {}  # cache file -> ((mtime_ns, size), its episodes)


def _episodes_to_count(split: str, data_dir=None) -> list:
    """episodes.load_episodes, kept per cache file while the file is unchanged: counting reads the
    same 12,000 training episodes (about a second of JSON) for every check, and only reads them."""
    path = episodes.cache_path(split, data_dir)
    if not path.exists():
        episodes.load_episodes(split, data_dir)  # generates the cache file
    stat = path.stat()
    stamp = (stat.st_mtime_ns, stat.st_size)
    kept = _COUNTED.get(path)
    if kept is None or kept[0] != stamp:
        kept = _COUNTED[path] = (stamp, episodes.load_episodes(split, data_dir))
    return kept[1]
