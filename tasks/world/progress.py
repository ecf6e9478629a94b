"""Per-step progress of FetchHomeEnv (a mixin): the episode's events and sticky flags, the
distance deltas, the world-state record (tasks/world_record.py) filled from them, and the task
specs' evaluation of it: plan stage, success, failure, info and reward."""
from __future__ import annotations

from typing import Any

import torch

from mani_skill.utils.structs import Pose

from tasks.catalog import FORCE_RISE_MIN, RECEPTACLE_IDS
from tasks.task_specs import ee_at_rest
from tasks.world.grasp import GRASP_DIST
from tasks.world.state import FRIDGE
from tasks.world_record import WorldRecord


def accumulate_force_rises(level: torch.Tensor, accum: torch.Tensor, force: torch.Tensor,
                           rise_min: float = FORCE_RISE_MIN) -> tuple[torch.Tensor, torch.Tensor]:
    """One step of the accumulated force measure (force_rule "accumulated"): a rise of `force` of more
    than rise_min over `level` (the last counted force) adds to `accum` and becomes the level; a fall
    lowers the level to `force`; a smaller rise changes nothing. Returns the new (level, accum)."""
    rise = force - level
    counted = rise > rise_min
    accum = accum + torch.where(counted, rise, torch.zeros_like(rise))
    level = torch.where(counted | (rise < 0), force, level)
    return level, accum


def _dist(a, b):
    return torch.linalg.norm(a - b, dim=1)


# How the world measures each distance of tasks.world_record.DISTANCES.
DISTANCE_FNS = {
    "ee_obj": lambda env: _dist(env.ee_pos, env.obj_pos),
    "obj_goal": lambda env: _dist(env.obj_pos, env.goal_pos),
    "ee_rest": lambda env: _dist(env.ee_pos, env.ee_rest_world()),
    "ee_handle": lambda env: _dist(env.ee_pos, env.receptacle_handle_pos()),
    "joint_open": lambda env: env.receptacle_joint_to_open(),
}


class TaskProgress:
    """Progress, record and task evaluation of FetchHomeEnv (see the module docstring)."""

    def _update_progress(self):
        self.first_pick = self.grasp_event & ~self.picked
        self.picked |= self.holding_obj
        self.opened |= self.receptacle_open()
        d_goal = torch.linalg.norm(self.obj_pos - self.goal_pos, dim=1)
        self.place_event = self.release_event & (d_goal < GRASP_DIST)
        self.first_place = self.place_event & ~self.placed
        self.placed |= self.place_event
        if self.force_limited:
            self.max_force = self._contact_force_max()
            self.force_level, self.force_accum = accumulate_force_rises(self.force_level, self.force_accum,
                                                                        self.max_force)
        # each distance once per step: specs share names (ee_obj, ee_rest, ...), and a second
        # update in the same step would see prev == cur and zero the delta
        for n, dist in self._distance_fns.items():
            cur = dist(self)
            self.dist_delta[n] = self.dist_prev[n] - cur
            self.dist_prev[n] = cur
        is_open, on_handle = self.receptacle_open(), self._holding_handle()
        self.first_open = is_open & ~self.open_seen
        self.first_handle_grasp = on_handle & ~self.handle_grasped
        self.open_seen = self.open_seen | is_open
        self.handle_grasped = self.handle_grasped | on_handle
        holding = self.holding_anything()
        self.first_grasp = holding & ~self.grasped_any
        self.grasped_any = self.grasped_any | holding
        record = self._fill_record()
        new_stage = self._plan_stage(record)
        self.stage_steps = torch.where(new_stage == self.stage, self.stage_steps + 1,
                                       torch.zeros_like(self.stage_steps))
        self.stage = new_stage
        record.stage, record.stage_steps = self.stage, self.stage_steps

    def _alloc_episode_state(self) -> None:
        """The per-sub-env state of the grasp, progress, record and episodes (zeros), for a built scene."""
        B, dev = self.num_envs, self.device
        names = [j.name for j in self.agent.robot.active_joints]
        self.arm_idx = torch.tensor([names.index(n) for n in self.agent.arm_joint_names], device=dev)
        self.task_id = torch.tensor(self._task_of_env, device=dev, dtype=torch.long)
        self.onehot_index = torch.tensor(self._onehot_index_list, device=dev, dtype=torch.long)
        self._onehot = torch.nn.functional.one_hot(self.onehot_index, self.num_tasks_max).float()
        z = lambda dt=torch.float32: torch.zeros(B, dtype=dt, device=dev)  # noqa: E731
        self.holding_obj, self.holding_fridge, self.holding_drawer = z(torch.bool), z(torch.bool), z(torch.bool)
        self.picked, self.opened, self.placed = z(torch.bool), z(torch.bool), z(torch.bool)
        self.grasp_event, self.place_event, self.release_event = z(torch.bool), z(torch.bool), z(torch.bool)
        self.first_pick, self.first_place = z(torch.bool), z(torch.bool)
        self.stage, self.stage_steps, self.max_force = z(torch.long), z(torch.long), z()
        self.force_level, self.force_accum = z(), z()  # the accumulated force measure's state
        # the receptacle seen open / its handle held since the episode start, and this step's first time
        self.open_seen, self.handle_grasped = z(torch.bool), z(torch.bool)
        self.first_open, self.first_handle_grasp = z(torch.bool), z(torch.bool)
        # anything (object or handle) held since the episode start, and this step's first time
        self.grasped_any, self.first_grasp = z(torch.bool), z(torch.bool)
        self.distractor_grip = z(torch.bool)  # stays False without distractors
        self.receptacle = z(torch.long)
        self.hold_offset = Pose.create_from_pq(torch.zeros(B, 3, device=dev),
                                               torch.tensor([[1.0, 0, 0, 0]] * B, device=dev))
        self.prev_ee = torch.zeros(B, 3, device=dev)
        self.obj_start, self.goal_pos = torch.zeros(B, 3, device=dev), torch.zeros(B, 3, device=dev)
        self.base_start = torch.zeros(B, 3, device=dev)
        self.fridge_target, self.drawer_target = z(), z()
        self._zeros3 = torch.zeros(1, 3)
        self.ee_rest_base = torch.tensor(self.rest_pose.ee_base, dtype=torch.float32, device=dev)
        self._snap = {}  # the state-read cache (StateReads), empty once the rebuilt scene is set up
        self.dist_prev = {}
        self.dist_delta = {}
        self.record = None  # the world-state record the task specs read, filled every step
        self.current_episodes = [None] * B

    def _reset_episode_flags(self, env_idx: torch.Tensor, idx: list, eps: list) -> None:
        """The episode's grasp, events and progress flags of the sub-envs env_idx (idx: the same
        as a list, eps: their episodes) at its start, then each task's own start state."""
        self.receptacle[env_idx] = torch.tensor([RECEPTACLE_IDS.get(e["obj_receptacle"], 0) for e in eps])
        for name in ("holding_obj", "holding_fridge", "holding_drawer", "picked", "placed", "grasp_event",
                     "place_event", "release_event", "first_pick", "first_place"):
            getattr(self, name)[env_idx] = False
        self.stage_steps[env_idx] = 0
        self.max_force[env_idx] = 0.0
        self.force_level[env_idx], self.force_accum[env_idx] = 0.0, 0.0
        self.opened[env_idx] = torch.tensor([e["kind"] not in ("closed_fridge", "closed_cabinet") for e in eps])
        # task-specific start state (e.g. object held)
        for k, spec in enumerate(self.unique_specs):
            sel = [j for j, i in enumerate(idx) if self._task_of_env[i] == k]
            if sel:
                self._task_start_state(spec, env_idx[sel], [eps[j] for j in sel])

    def _task_start_state(self, spec, env_idx, eps) -> None:
        """What a task's episodes start with beyond the episode's poses (its spec says which)."""
        if spec.starts_holding:
            self._start_holding(env_idx, [e["spawn"] for e in eps])
        if spec.start_receptacle is not None:
            self.receptacle[env_idx] = RECEPTACLE_IDS[spec.start_receptacle]
            self.opened[env_idx] = False

    def _start_episode_progress(self, env_idx: torch.Tensor) -> None:
        """With the sub-envs env_idx at their start state: the last ee position, the distances, the
        seen-open / handle flags, the record and the plan stage of their first step."""
        self.prev_ee[env_idx] = self.ee_pos[env_idx]
        for n, dist in self._distance_fns.items():  # each distance once, as in _update_progress
            cur = dist(self)
            if n not in self.dist_prev:
                self.dist_prev[n], self.dist_delta[n] = cur.clone(), torch.zeros_like(cur)
            self.dist_prev[n][env_idx] = cur[env_idx]
            self.dist_delta[n][env_idx] = 0.0
        self.open_seen[env_idx] = self.receptacle_open()[env_idx]
        self.handle_grasped[env_idx] = self._holding_handle()[env_idx]
        self.first_open[env_idx] = False
        self.first_handle_grasp[env_idx] = False
        self.grasped_any[env_idx] = self.holding_anything()[env_idx]  # Place starts holding its object
        self.first_grasp[env_idx] = False
        record = self._fill_record()
        self.stage[env_idx] = self._plan_stage(record)[env_idx]
        record.stage, record.stage_steps = self.stage, self.stage_steps

    @property
    def force_limited(self) -> bool:
        """Whether some sub-env's task has a force limit (the force is measured every step then)."""
        return any(limit is not None for limit in self._force_limit_of_spec)

    def force_limit_per_env(self) -> torch.Tensor:
        """[B] N: each sub-env's force limit, that of its task's kind; inf: none."""
        out = torch.full((self.num_envs,), float("inf"), device=self.device)
        for k, limit in enumerate(self._force_limit_of_spec):
            if limit is not None:
                out = out.masked_fill(self.task_id == k, limit)
        return out

    def force_measure(self) -> torch.Tensor:
        """[B] N: what the force limit is compared with under the world's force_rule (the episode's
        accumulated rises, or this step's largest robot-link force)."""
        return self.force_accum if self.force_rule == "accumulated" else self.max_force

    def _holding_handle(self) -> torch.Tensor:
        """The ee holds the handle of the object's receptacle (the drawer's for open surfaces)."""
        return torch.where(self.receptacle == FRIDGE, self.holding_fridge, self.holding_drawer)

    def _fill_record(self) -> WorldRecord:
        """The world-state record of now, all but the plan stage (which the specs compute from it)."""
        self.record = WorldRecord(
            receptacle=self.receptacle, holding_obj=self.holding_obj, holding_fridge=self.holding_fridge,
            holding_drawer=self.holding_drawer, picked=self.picked, opened=self.opened, placed=self.placed,
            first_pick=self.first_pick, first_place=self.first_place, release_event=self.release_event,
            first_open=self.first_open, first_handle_grasp=self.first_handle_grasp, first_grasp=self.first_grasp,
            distractor_grip=self.distractor_grip, receptacle_open=self.receptacle_open(),
            dist_obj_goal=_dist(self.obj_pos, self.goal_pos), dist_ee_rest=_dist(self.ee_pos, self.ee_rest_world()),
            obj_speed=torch.linalg.norm(self.obj_vel, dim=1), delta=self.dist_delta, stage=self.stage,
            stage_steps=self.stage_steps, open_reward=self.open_reward, open_grasp_rule=self.open_grasp_rule)
        return self.record

    def _contact_force_max(self) -> torch.Tensor:
        """[B] the largest net contact force on a robot link other than the wheels (N)."""
        f = self.agent.robot.get_net_contact_forces(self._force_links)
        return torch.linalg.norm(f, dim=-1).max(dim=1).values

    @property
    def _force_links(self):
        if not hasattr(self, "_force_link_names"):
            self._force_link_names = [l.name for l in self.agent.robot.links if "wheel" not in l.name]
        return self._force_link_names

    def release_blocked(self) -> torch.Tensor:
        """[B] bool: a grip <= 0 does not release the held object (release_rule "habitat")."""
        out = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        if self.release_rule == "free":
            return out
        dist_obj_goal = _dist(self.obj_pos, self.goal_pos)
        for k, spec in enumerate(self.unique_specs):
            out = torch.where(self.task_id == k, spec.release_blocked(dist_obj_goal), out)
        return out

    def _plan_stage(self, record: WorldRecord) -> torch.Tensor:
        out = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        for k, spec in enumerate(self.unique_specs):
            out = torch.where(self.task_id == k, spec.stage(record), out)
        return out

    def evaluate(self) -> dict:
        B, dev, record = self.num_envs, self.device, self.record
        success = torch.zeros(B, dtype=torch.bool, device=dev)
        fail = torch.zeros(B, dtype=torch.bool, device=dev)
        wrong = torch.zeros(B, dtype=torch.bool, device=dev)
        for k, spec in enumerate(self.unique_specs):
            m = self.task_id == k
            success = torch.where(m, spec.success(record), success)
            fail = torch.where(m, spec.fail(record), fail)
            wrong = torch.where(m, spec.wrong_grasp(record), wrong)
        limited = self.force_limited
        force = self.force_measure() > self.force_limit_per_env() if limited else torch.zeros_like(fail)
        fail = (fail | force) & ~success
        # why a failing step fails (an episode's end reason): a drop, the force limit, a wrong grasp
        return dict(success=success, fail=fail, released=fail & self.release_event, fail_force=fail & force,
                    wrong_pick=fail & wrong, picked=self.picked.clone(), opened=self.opened.clone(),
                    placed=self.placed.clone(), holding=self.holding_obj.clone(),
                    plan_receptacle=self.receptacle.clone(), plan_picked=self.picked.clone(),
                    plan_opened=self.opened.clone(), plan_holding=self.holding_obj.clone(),
                    plan_stage=self.stage.clone(), ee_at_rest=ee_at_rest(record),
                    receptacle_open=record.receptacle_open.clone(),
                    stage_steps=self.stage_steps.clone(),
                    task_id=self.task_id.clone(), force=self.max_force.clone())

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        r = torch.zeros(self.num_envs, device=self.device)
        for k, spec in enumerate(self.unique_specs):
            r = torch.where(self.task_id == k, spec.reward(self.record, info["success"]) + spec.slack, r)
        return r

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 10.0

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return info["success"].float()
