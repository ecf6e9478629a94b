"""The fixed episode lists of FetchHomeEnv's sub-scenes (a mixin): each task's episodes indexed by
layout and object category, the choice of an episode for a built scene, and the listed episodes
of reset(options={"episode_index": [...]})."""
from __future__ import annotations

import zlib
from typing import Optional

import numpy as np

from tasks import episodes
from tasks.objects import CATEGORIES


class EpisodeLists:
    """Episode lists of FetchHomeEnv (see the module docstring)."""

    def _index_episodes(self):
        """Episode indices of each task by layout and by (layout, object category)."""
        self._by_layout = {name: {} for name in self.episodes}
        self._by_layout_category = {name: {} for name in self.episodes}
        for name, eps in self.episodes.items():
            for i, e in enumerate(eps):
                self._by_layout[name].setdefault(e["layout"], []).append(i)
                self._by_layout_category[name].setdefault((e["layout"], e["category"]), []).append(i)

    def _spec_of(self, env: int):
        """The task spec sub-env `env` runs."""
        return self.unique_specs[self._task_of_env[env]]

    def _choose_episode(self, env: int, rng: np.random.RandomState, layout: Optional[int] = None,
                        category: Optional[int] = None):
        """An episode for sub-env `env`; on a built scene (layout and the built object's category
        given) one of that layout with that object where the task has one, since the episode's
        placement was checked for its object's size."""
        spec = self._spec_of(env)
        eps = self.episodes[spec.name]
        if layout is None:
            return eps[int(rng.randint(len(eps)))]
        idxs = self._by_layout_category[spec.name].get((layout, category)) or \
            self._by_layout[spec.name].get(layout)
        if not idxs:  # this task has no episode on the built layout: keep the layout, any episode
            return dict(eps[int(rng.randint(len(eps)))])
        return eps[idxs[int(rng.randint(len(idxs)))]]

    def episode_list(self, env: int) -> list:
        """The ordered episodes of sub-env `env`'s task for this env's split and difficulty (cache
        order: round-robin over the layouts, balanced over the episode kinds; see
        tasks.episodes.episode_plan). options={"episode_index": [...]} indexes into it."""
        return self.episodes[self._spec_of(env).name]

    def _indexed_episodes(self, index) -> list:
        """The episode dicts of options["episode_index"] (one index per sub-env)."""
        index = [int(i) for i in np.asarray(index).reshape(-1)]
        if len(index) != self.num_envs:
            raise ValueError(f"options['episode_index'] needs {self.num_envs} indices, got {len(index)}")
        out = []
        for env, i in enumerate(index):
            eps = self.episode_list(env)
            if not 0 <= i < len(eps):
                raise ValueError(f"episode_index {i} is out of range: task {self._spec_of(env).name} has "
                                 f"{len(eps)} {self.split} episodes of difficulty {self.difficulty}")
            out.append(eps[i])
        return out

    def _with_rest_spawn(self, ep: dict, lay) -> dict:
        """The episode (of layout `lay`) with its spawn turned so that the arm at its rest pose
        clears the furniture (episodes.spawn_for_reach; the episode itself for an arm over the base)."""
        reach = self.rest_pose.reach
        if reach <= 0.0:
            return ep
        spawn = episodes.spawn_for_reach(lay, ep["spawn"], reach, ep["fridge_qpos"])
        return ep if spawn == list(ep["spawn"]) else {**ep, "spawn": spawn}

    def _object_start(self, i, ep):
        """The object's start position in sub-env i (2 mm above its receptacle's surface)."""
        lay = self.layouts[i]
        return episodes.object_world(lay, ep["obj_receptacle"], ep["obj_local"], self.categories[i],
                                     ep["drawer_qpos"])[:2] + \
            [lay.surface_z(ep["obj_receptacle"]) + CATEGORIES[self.categories[i]].half_height + 0.002]

    def _goal_world(self, i, ep):
        lay = self.layouts[i]
        return episodes.object_world(lay, ep["goal_receptacle"], ep["goal_local"], self.categories[i])

    def _listed_episode_seed(self, env: int, ep: dict) -> int:
        return zlib.crc32(f"{self.split}/{self._spec_of(env).name}/{ep['id']}".encode()) % 2**31
