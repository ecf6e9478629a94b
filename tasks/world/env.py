"""FetchHomeEnv, the home world's ManiSkill env (docs/world.md): construction and its checks, scene
loading, episodes and resets. The action, the step's progress and evaluation, the observation
and the episode lists are mixins (actions.py, progress.py, state_obs.py, episode_lists.py); the
scene's bodies are built in scene.py, the grasp in grasp.py, the state reads in state.py."""
from __future__ import annotations

import gc
import math
from typing import Any, Optional, Sequence

import numpy as np
import sapien
import torch
from gymnasium.utils import seeding

from mani_skill.agents.robots.fetch.fetch import FETCH_WHEELS_COLLISION_BIT
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building.ground import build_ground
from mani_skill.utils.structs import Actor, Articulation, Pose
from mani_skill.utils.structs.base import BaseStruct
from mani_skill.utils.structs.types import GPUMemoryConfig, SimConfig

from tasks import episodes, layout
from tasks.catalog import ACTION_DIM, WORLD_OBS_MODES as OBS_MODES
from tasks.catalog import (DEFAULT_BASE_MOTION, DEFAULT_FORCE_RULE, DEFAULT_HANDLE_HOLD, DEFAULT_OPEN_GRASP_RULE,
                           DEFAULT_REST_POSE, DEFAULT_SELF_COLLISION, DEFAULT_TARGET_FRAME, SAME_LIMIT)
from tasks.catalog import RELEASE_RULES, TARGET_FRAMES  # noqa: F401  (read here as the world's rules)
from tasks.objects import CATEGORIES
from tasks.registry import TASK_SPECS
from tasks.world.actions import SuctionActions
from tasks.world.episode_lists import EpisodeLists
from tasks.world.grasp import HANDLE_COLLISION_BIT, SELF_COLLISION_BIT, SuctionGrasp
from tasks.world.options import (check_maniskill_kwargs, check_modes, check_rules, onehot_per_env,
                                 task_force_limits, tasks_per_env)
from tasks.world.progress import DISTANCE_FNS, TaskProgress
from tasks.world.robot import (GRIPPER_LINKS, HEAD_TILT, REST_POSES, SUCTION_CTRL, TORSO, SuctionFetch,
                               controller_targets, restore_controller_targets)
from tasks.world.scene import (LayoutGeometry, build_cabinet, build_fridge, build_goal_marker, build_object,
                               build_static)
from tasks.world.state import StateReads
from tasks.world.state_obs import StateObservation

SIM_FREQ, CONTROL_FREQ = 60, 20  # 3 physics substeps per control step
# Arm joint step per control step at action 1 (rad); see docs/fidelity.md for how it was chosen.
DEFAULT_ARM_STEP = 0.05


def _views_and_the_rest(views: dict, registered: dict) -> list:
    """The merged views, then each registered struct whose objects no view holds."""
    in_view = {id(o) for v in views.values() for o in v._objs}
    return list(views.values()) + [r for r in registered.values() if not all(id(o) in in_view for o in r._objs)]


class FetchHomeEnv(SuctionActions, TaskProgress, StateObservation, EpisodeLists, SuctionGrasp, StateReads,
                   BaseEnv):
    """Base env of the home world (docs/world.md); each sub-scene runs a task spec of tasks.registry."""

    SUPPORTED_ROBOTS = ["fetch_suction"]
    SUPPORTED_OBS_MODES = OBS_MODES
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    agent: SuctionFetch
    default_task = "rearrange"
    hosts_distractors = False  # the Category Pick env's distractor objects (tasks/category_pick.py)

    def __init__(self, *args, robot_uids="fetch_suction", task_names: Optional[Sequence[str]] = None,
                 split: str = "train", difficulty: str = "all", receptacles: Optional[Sequence[str]] = None,
                 kinds: Optional[Sequence[str]] = None, camera_size: int = 64, force_threshold: Any = "auto",
                 skill_force_threshold: Any = SAME_LIMIT,
                 target_frame: str = DEFAULT_TARGET_FRAME, arm_step: float = DEFAULT_ARM_STEP,
                 release_rule: str = "habitat", open_reward: str = "reference",
                 rest_pose: str = DEFAULT_REST_POSE, self_collision: bool = DEFAULT_SELF_COLLISION,
                 open_grasp_rule: str = DEFAULT_OPEN_GRASP_RULE, force_rule: str = DEFAULT_FORCE_RULE,
                 handle_hold: Optional[str] = None, base_motion: str = DEFAULT_BASE_MOTION,
                 num_tasks_max: int = 1, onehot_index: Any = 0, data_dir: Optional[str] = None, num_envs: int = 1,
                 reconfiguration_freq: Optional[int] = None, control_mode: Optional[str] = None,
                 obs_mode: Optional[str] = None, **kwargs):
        episodes.check_split(split)
        episodes.check_difficulty(difficulty)
        check_maniskill_kwargs(type(self).__name__, kwargs)
        control_mode = check_modes(obs_mode, control_mode)
        if handle_hold is None:  # the hold moves the suction_ctrl arm's targets; Fetch's modes have their own
            handle_hold = DEFAULT_HANDLE_HOLD if control_mode == SUCTION_CTRL else "free"
        check_rules(camera_size, target_frame, arm_step, release_rule, open_reward, rest_pose, self_collision,
                    open_grasp_rule, force_rule, handle_hold, base_motion)
        if handle_hold == "constraint" and control_mode != SUCTION_CTRL:
            raise ValueError(f"handle_hold='constraint' moves the joint targets of the {SUCTION_CTRL!r} arm; "
                             f"control_mode {control_mode!r} has its own arm controller: use handle_hold='free'")
        self.target_frame, self.arm_step = target_frame, float(arm_step)
        self.release_rule, self.open_reward, self.open_grasp_rule = release_rule, open_reward, open_grasp_rule
        self.self_collision, self.force_rule, self.handle_hold = self_collision, force_rule, handle_hold
        self.base_motion = base_motion
        self.rest_pose = REST_POSES[rest_pose]
        names = tasks_per_env(task_names, self.default_task, num_envs, TASK_SPECS)
        self.unique_specs = [TASK_SPECS[n] for n in dict.fromkeys(names)]
        for spec in self.unique_specs:
            if spec.needs_distractors and not self.hosts_distractors:
                raise ValueError(f"task {spec.name!r} needs the Category Pick env (distractors, target one-hot): "
                                 "use FetchCategoryPick-v0 / FetchCoordinatePick-v0 (tasks/category_pick.py), "
                                 "with task_names=[...] for a mix of the two")
        self._task_of_env = np.array([[s.name for s in self.unique_specs].index(n) for n in names])
        self._distance_fns = {d: DISTANCE_FNS[d] for s in self.unique_specs for d in s.distances}
        self._onehot_index_list = onehot_per_env(onehot_index, num_envs, num_tasks_max)
        self.num_tasks_max = int(num_tasks_max)
        self.split, self.difficulty = split, difficulty
        self._force_limit_of_spec = task_force_limits(force_threshold, skill_force_threshold, split,
                                                      [s.name for s in self.unique_specs])
        all_eps = episodes.load_episodes(split, data_dir)
        self.episodes = {}  # spec name -> filtered list
        for spec in self.unique_specs:
            self.episodes[spec.name] = spec.filter_episodes(all_eps, difficulty, receptacles, kinds)
        self._index_episodes()
        self.camera_size = camera_size
        sc = kwargs.pop("sensor_configs", None) or {}
        kwargs["sensor_configs"] = {"width": camera_size, "height": camera_size, **sc}
        self._pending = [None] * num_envs
        if reconfiguration_freq is None:  # CPU: a new layout every episode (a rebuild is ~0.1 s)
            reconfiguration_freq = 1 if num_envs == 1 else 0
        # ManiSkill runs gc.collect() on every rebuild; its cost grows with the live Python objects
        # (the episode lists hold ~10^5). Freezing them keeps a rebuild ~0.1 s. Frozen before the
        # scene is built: a frozen scene would never be collected (close() could not free it).
        # Only an env that rebuilds every episode freezes: a batch (GPU) rebuilds for evaluation
        # waves only, and its freeze would pin other live envs' scenes (see close()).
        self._freezes_gc = reconfiguration_freq != 0
        if self._freezes_gc:
            gc.freeze()
        super().__init__(*args, robot_uids=robot_uids, num_envs=num_envs, reconfiguration_freq=reconfiguration_freq,
                         control_mode=control_mode, obs_mode=obs_mode, **kwargs)
        if control_mode == SUCTION_CTRL:  # the 10-D action; Fetch's modes keep the agent's own space
            import gymnasium as gym
            from gymnasium.vector.utils import batch_space
            self.single_action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
            self.action_space = batch_space(self.single_action_space, n=self.num_envs) if self.num_envs > 1 \
                else self.single_action_space

    # ------------------------------------------------------------------------------------------
    @property
    def _default_sim_config(self):
        memory = GPUMemoryConfig(max_rigid_contact_count=2 ** 21, max_rigid_patch_count=2 ** 19)
        return SimConfig(sim_freq=SIM_FREQ, control_freq=CONTROL_FREQ, spacing=12, gpu_memory_config=memory)

    @property
    def _default_sensor_configs(self):
        return []

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at(eye=[0, 0, 7.5], target=[0, 0.01, 0])
        return CameraConfig("render_camera", pose=pose, width=384, height=384, fov=1.4, near=0.05, far=30)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose())

    # ------------------------------------------------------------------------------------------

    def close(self):
        """Frees the scene (and its GPU buffers) even while this object lives on: drops this env's
        handles into the scene and its episode lists, and lets ManiSkill's gc.collect() reach what
        __init__ froze (docs/world.md: close() and the garbage collector)."""
        for name, value in list(vars(self).items()):  # obj, fridge, ..., segmentation_id_map
            items = value.values() if isinstance(value, dict) else value
            if isinstance(value, BaseStruct) or (isinstance(value, (list, tuple, dict)) and value
                                                 and all(isinstance(v, BaseStruct) for v in items)):
                setattr(self, name, None)
        self._velocity_targets = None
        self.episodes = {}
        if not getattr(self, "_freezes_gc", False):
            super().close()
            return
        gc.unfreeze()
        try:
            super().close()
        finally:
            gc.freeze()  # freeze again what the other live envs hold

    def _load_scene(self, options: dict):
        self._velocity_targets = None  # a new scene: recomputed at the next reset
        forced = options.get("episodes")
        self.layouts, self.categories = [], []
        for i in range(self.num_envs):
            if forced is not None:
                ep = forced[i]
            else:
                ep = self._choose_episode(i, self._batched_episode_rng[i])
            self._pending[i] = ep
            self.layouts.append(layout.make_layout(ep["layout"]))
            self.categories.append(int(ep["category"]))
        self.ground = build_ground(self.scene, floor_width=30)
        self.ground.set_collision_group_bit(group=2, bit_idx=FETCH_WHEELS_COLLISION_BIT, bit=1)
        statics, fridges, cabinets, objs = [], [], [], []
        for i, lay in enumerate(self.layouts):
            statics.append(build_static(self.scene, i, lay))
            fridges.append(build_fridge(self.scene, i, lay))
            cabinets.append(build_cabinet(self.scene, i, lay))
            objs.append(build_object(self.scene, i, CATEGORIES[self.categories[i]]))
        self.static = Actor.merge(statics, "static")
        self.fridge = Articulation.merge(fridges, "fridge", merge_links=True)
        self.cabinet = Articulation.merge(cabinets, "cabinet", merge_links=True)
        self.obj = Actor.merge(objs, "object")
        self.goal_marker = build_goal_marker(self.scene)
        self._hidden_objects.append(self.goal_marker)  # shown only in human renders / recordings
        for art in (self.fridge, self.cabinet):
            j = art.active_joints[0]
            j.set_drive_properties(stiffness=2000.0, damping=300.0, force_limit=2000.0)
            j.set_friction(0.0)
        self.door_link = self.fridge.links_map["door"]
        self.drawer_link = self.cabinet.links_map["drawer"]
        # the gripper does not collide with the door / drawer: holding a handle is a suction
        # constraint, and the fingers would otherwise hook the handle and fight the joint drive
        for link in (self.door_link, self.drawer_link):
            link.set_collision_group_bit(group=2, bit_idx=HANDLE_COLLISION_BIT, bit=1)
        for name in GRIPPER_LINKS:
            self.agent.robot.links_map[name].set_collision_group_bit(group=2, bit_idx=HANDLE_COLLISION_BIT, bit=1)
        if not self.self_collision:  # shapes that share a group-2 bit never collide
            for link in self.agent.robot.links:
                link.set_collision_group_bit(group=2, bit_idx=SELF_COLLISION_BIT, bit=1)
        self.geom = LayoutGeometry.of(self.layouts, self.device)
        if self.base_motion == "navmesh":  # the footprints the base stops at (tasks/world/base_motion.py)
            from tasks.kinematic.geometry import SceneTensors  # imports tasks.world: not at import time
            self.base_scene = SceneTensors.rows(self.layouts, self.device)

    # ------------------------------------------------------------------------------------------
    def _after_reconfigure(self, options):
        self._alloc_episode_state()

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._seed_np_random(seed)
        options = dict(options) if options else {}
        if "episode_index" in options:  # positions in episode_list(): a fixed, ordered episode set
            if "episodes" in options:
                raise ValueError("options take 'episodes' or 'episode_index', not both")
            options["episodes"] = self._indexed_episodes(options.pop("episode_index"))
            # what the episode leaves to chance (object yaw, distractors, aux spawns) is drawn from
            # a seed of the episode itself, so a listed episode is the same whatever the reset seed,
            # the slot or the batch it runs in
            seed = [self._listed_episode_seed(env, ep) for env, ep in enumerate(options["episodes"])]
        if "episodes" in options:  # explicit episodes (one per sub-env): rebuild when a layout differs
            eps = options["episodes"]
            if len(eps) != self.num_envs:
                raise ValueError(f"options['episodes'] needs {self.num_envs} episodes, got {len(eps)}")
            built = getattr(self, "layouts", None)
            if built is None or any(l.seed != e["layout"] for l, e in zip(built, eps)) or \
                    any(c != e["category"] for c, e in zip(self.categories, eps)):
                options["reconfigure"] = True
        if seed is not None and self.reconfiguration_freq != 0 and "reconfigure" not in options:
            # a seeded reset fully determines the episode, layout included (pass
            # options={"reconfigure": False} to keep the built layout, e.g. from a worker pool)
            options["reconfigure"] = True
        kept = controller_targets(self.agent.controller) if "env_idx" in options else None
        obs, info = super().reset(seed=seed, options=options)
        if kept is not None:
            # ManiSkill's partial reset ends by resetting every controller of every sub-env (its
            # reset mask is all ones again by then), which would snap the arm targets of the
            # sub-envs still running to their current, sagged joint positions
            running = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
            running[torch.as_tensor(options["env_idx"], device=self.device).long()] = False
            restore_controller_targets(self.agent.controller, kept, running)
        info.update(self.get_info())
        return obs, info

    def _seed_np_random(self, seed) -> None:
        """Seed gymnasium's `np_random` as gymnasium.Env.reset does (ManiSkill's reset never does;
        gymnasium's env checker requires it). A list of per-sub-env seeds seeds it as one sequence."""
        if isinstance(seed, (int, np.integer)):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        else:
            self._np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(s) for s in seed])))
            self._np_random_seed = -1  # gymnasium's marker for a generator not seeded from one int

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        idx = env_idx.cpu().numpy().tolist()
        forced = options.get("episodes")
        eps = []
        for i in idx:
            if forced is not None:
                ep = forced[i]
            elif self._pending[i] is not None:
                ep = self._pending[i]
            else:
                ep = self._choose_episode(i, self._batched_episode_rng[i], self.layouts[i].seed,
                                          self.categories[i])
            self._pending[i] = None
            ep = self._with_rest_spawn(ep, self.layouts[i])
            self.current_episodes[i] = ep
            eps.append(ep)
        b, dev = len(idx), self.device
        with torch.device(dev):
            # robot
            all_qpos = self.agent.robot.get_qpos()
            qpos = all_qpos[env_idx].clone() if all_qpos.shape[0] == self.num_envs \
                else torch.zeros(b, self.agent.robot.max_dof)
            names = [j.name for j in self.agent.robot.active_joints]
            spawn = torch.tensor([e["spawn"] for e in eps], dtype=torch.float32)
            qpos[:, 0:3] = spawn
            qpos[:, self.arm_idx] = torch.tensor(self.rest_pose.arm, dtype=torch.float32)
            qpos[:, names.index("torso_lift_joint")] = TORSO
            qpos[:, names.index("head_pan_joint")] = 0.0
            qpos[:, names.index("head_tilt_joint")] = HEAD_TILT
            qpos[:, names.index("l_gripper_finger_joint")] = 0.05
            qpos[:, names.index("r_gripper_finger_joint")] = 0.05
            self.agent.robot.set_qpos(qpos)
            self.agent.robot.set_qvel(torch.zeros_like(qpos))
            self.agent.robot.set_pose(sapien.Pose())
            # articulations
            fq = torch.tensor([[e["fridge_qpos"]] for e in eps], dtype=torch.float32)
            dq = torch.tensor([[e["drawer_qpos"]] for e in eps], dtype=torch.float32)
            self.fridge.set_qpos(fq)
            self.fridge.set_qvel(torch.zeros_like(fq))
            self.cabinet.set_qpos(dq)
            self.cabinet.set_qvel(torch.zeros_like(dq))
            self.fridge_target[env_idx] = fq[:, 0]
            self.drawer_target[env_idx] = dq[:, 0]
            self._apply_joint_targets(env_idx)
            # object and goal
            obj_p = torch.tensor([self._object_start(i, e) for i, e in zip(idx, eps)], dtype=torch.float32)
            # each sub-env's own episode RNG (under a seeded reset ManiSkill seeds torch's global
            # RNG from sub-env 0's seed alone, so torch.rand would repeat across partial resets)
            yaw = torch.tensor([self._batched_episode_rng[i].uniform(0.0, 2 * math.pi) for i in idx],
                               dtype=torch.float32)
            q = torch.stack([torch.cos(yaw / 2), torch.zeros(b), torch.zeros(b), torch.sin(yaw / 2)], 1)
            self.obj.set_pose(Pose.create_from_pq(obj_p, q))
            self.obj.set_linear_velocity(torch.zeros(b, 3))
            self.obj.set_angular_velocity(torch.zeros(b, 3))
            goal = torch.tensor([self._goal_world(i, e) for i, e in zip(idx, eps)], dtype=torch.float32)
            self.goal_marker.set_pose(Pose.create_from_pq(goal))
            self.obj_start[env_idx] = obj_p
            self.goal_pos[env_idx] = goal
            self.base_start[env_idx] = spawn
            self._reset_episode_flags(env_idx, idx, eps)
        if self.gpu_sim_enabled:  # apply the new state and refresh link poses (no physics step)
            self.scene._gpu_apply_all()
            self.scene.px.gpu_update_articulation_kinematics()
            self.scene._gpu_fetch_all()
        self.agent.controller.reset()
        self._invalidate()
        self._start_episode_progress(env_idx)

    def _shift_arm_target(self, dq: torch.Tensor) -> None:
        """Move the arm controller's accumulated drive targets by dq [B, 7], clamped to the joint
        limits and pushed to the drives as its own deltas are."""
        self.agent.controller.controllers["arm"].shift_target(dq)

    def velocity_reset_targets(self):
        """(dynamic actors, articulations) whose velocities a reset zeroes: the merged views, plus
        every registered entity that no view covers (the robot). Together they hold each dynamic
        body of the scene once."""
        if self._velocity_targets is None:
            scene = self.scene
            actors = _views_and_the_rest(scene.actor_views, scene.actors)
            self._velocity_targets = ([a for a in actors if a.px_body_type == "dynamic"],
                                      _views_and_the_rest(scene.articulation_views, scene.articulations))
        return self._velocity_targets

    def _clear_sim_state(self):
        """As ManiSkill's, through the merged views: its own goes through every per-sub-scene
        object, fridge and cabinet, one masked GPU write each (about 8,000 per reset at 1,024
        sub-scenes)."""
        actors, arts = self.velocity_reset_targets()
        zeros3 = torch.zeros(3, device=self.device)
        for actor in actors:
            actor.set_linear_velocity(zeros3)
            actor.set_angular_velocity(zeros3)
        for art in arts:
            art.set_qvel(torch.zeros(art.max_dof, device=self.device))
            art.set_root_linear_velocity(zeros3)
            art.set_root_angular_velocity(zeros3)
        if self.gpu_sim_enabled:
            self.scene._gpu_apply_all()
            self.scene._gpu_fetch_all()
