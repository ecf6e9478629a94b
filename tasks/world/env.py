"""FetchHomeEnv, the home world's ManiSkill env (see the package docstring, tasks/world/__init__.py):
construction and checks, scene loading, episodes and resets, the action, per-step progress,
evaluation, rewards and observations. The scene's bodies are built in tasks/world/scene.py, the
grasp in tasks/world/grasp.py, the state reads in tasks/world/state.py."""
from __future__ import annotations

import gc
import math
import zlib
from typing import Any, Optional, Sequence

import numpy as np
import sapien
import torch
from gymnasium.utils import seeding

from mani_skill.agents.robots.fetch.fetch import FETCH_WHEELS_COLLISION_BIT
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.geometry.rotation_conversions import quaternion_apply
from mani_skill.utils import sapien_utils
from mani_skill.utils.building.ground import build_ground
from mani_skill.utils.structs import Actor, Articulation, Pose
from mani_skill.utils.structs.base import BaseStruct
from mani_skill.utils.structs.types import GPUMemoryConfig, SimConfig

from tasks import episodes as E
from tasks import layout as L
from tasks.layout import into_frame, wrap_angle
from tasks.objects import CATEGORIES
from tasks.world.grasp import GRASP_DIST, HANDLE_COLLISION_BIT, SuctionGrasp
from tasks.world.robot import (ARM_REST, CONTROL_MODES, EE_REST_BASE, GRIPPER_LINKS, HEAD_TILT, MAX_ARM_STEP,
                               REFUSED_FETCH_MODES, SUCTION_CTRL, TORSO, SuctionFetch)
from tasks.world.scene import (LayoutGeometry, build_cabinet, build_fridge, build_goal_marker, build_object,
                               build_static)
from tasks.world.state import WorldState

STATE_DIM = 20
SIM_FREQ, CONTROL_FREQ = 60, 20  # 3 physics substeps per control step
CAMERA_MODES = ("depth", "rgb", "rgb+depth", "rgbd", "sensor_data")
OBS_MODES = ("state", "state_dict", "none") + CAMERA_MODES
# Frame of the ee->object-start and ee->goal vectors: the end-effector now (Habitat's object-start
# and goal sensors: the inverse ee transform applied to the point every step), the robot's base at
# the episode start, or its base now.
TARGET_FRAMES = ("ee", "start", "base")
# "habitat": the object's release is ignored where the task says so (pick tasks: once held; place
# and rearrange: unless the object is within the success distance of its goal), as Habitat's
# rearrangement tasks do; "free": any grip <= 0 releases. Handles are released by grip <= 0 always.
RELEASE_RULES = ("habitat", "free")
# Arm joint step per control step at action 1 (rad); see docs/fidelity.md for how it was chosen.
DEFAULT_ARM_STEP = 0.05


def _views_and_the_rest(views: dict, registered: dict) -> list:
    """The merged views, then each registered struct whose objects no view holds."""
    in_view = {id(o) for v in views.values() for o in v._objs}
    return list(views.values()) + [r for r in registered.values() if not all(id(o) in in_view for o in r._objs)]


class FetchHomeEnv(SuctionGrasp, WorldState, BaseEnv):
    """Base env of the home world; see the package docstring (tasks/world/__init__.py). Tasks come
    from tasks.specs."""

    SUPPORTED_ROBOTS = ["fetch_suction"]
    SUPPORTED_OBS_MODES = OBS_MODES
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    agent: SuctionFetch
    default_task = "rearrange"

    def __init__(self, *args, robot_uids="fetch_suction", task_names: Optional[Sequence[str]] = None,
                 split: str = "train", difficulty: str = "all", receptacles: Optional[Sequence[str]] = None,
                 kinds: Optional[Sequence[str]] = None, camera_size: int = 64, force_threshold: Any = "auto",
                 target_frame: str = "ee", arm_step: float = DEFAULT_ARM_STEP, release_rule: str = "habitat",
                 open_reward: str = "reference",
                 num_tasks_max: int = 1, onehot_index: Any = 0, data_dir: Optional[str] = None, num_envs: int = 1,
                 reconfiguration_freq: Optional[int] = None, control_mode: Optional[str] = None,
                 obs_mode: Optional[str] = None, **kwargs):
        from tasks import specs as S  # local import: specs imports this module

        E.check_split(split)
        E.check_difficulty(difficulty)
        allowed = {"render_mode", "shader_dir", "enable_shadow", "sensor_configs", "human_render_camera_configs",
                   "viewer_camera_configs", "robot_init_qpos_noise", "sim_config", "reward_mode", "sim_backend",
                   "render_backend", "parallel_in_single_scene", "enhanced_determinism"}
        unknown = sorted(set(kwargs) - allowed)
        if unknown:
            raise TypeError(f"{type(self).__name__}: unknown keyword argument(s) {unknown}")
        if "render_backend" not in kwargs and not torch.cuda.is_available():
            # ManiSkill's default asks for a CUDA renderer and warns once per env when it falls back
            kwargs["render_backend"] = "sapien_cpu"
        if obs_mode is not None and obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}: expected one of {OBS_MODES}")
        control_mode = SUCTION_CTRL if control_mode is None else control_mode
        if control_mode not in CONTROL_MODES:
            why = f"this world cannot run it: {REFUSED_FETCH_MODES[control_mode]}" \
                if control_mode in REFUSED_FETCH_MODES else "unknown"
            raise ValueError(f"control_mode {control_mode!r} ({why}): expected one of {CONTROL_MODES}")
        if not isinstance(camera_size, int) or camera_size < 8:
            raise ValueError(f"camera_size must be an int >= 8, got {camera_size!r}")
        if target_frame not in TARGET_FRAMES:
            raise ValueError(f"unknown target_frame {target_frame!r}: expected one of {TARGET_FRAMES}")
        self.target_frame = target_frame
        if isinstance(arm_step, bool) or not isinstance(arm_step, (int, float)) or not 0 < arm_step <= MAX_ARM_STEP:
            raise ValueError(f"arm_step must be a number in (0, {MAX_ARM_STEP}] rad, got {arm_step!r}")
        self.arm_step = float(arm_step)
        if release_rule not in RELEASE_RULES:
            raise ValueError(f"unknown release_rule {release_rule!r}: expected one of {RELEASE_RULES}")
        self.release_rule = release_rule
        if open_reward not in S.OPEN_REWARDS:
            raise ValueError(f"unknown open_reward {open_reward!r}: expected one of {S.OPEN_REWARDS}")
        self.open_reward = open_reward
        names = list(task_names) if task_names is not None else [self.default_task]
        if len(names) not in (1, num_envs):
            raise ValueError(f"task_names has {len(names)} entries; give 1 or num_envs={num_envs}")
        names = names * num_envs if len(names) == 1 else names
        for n in names:
            if n not in S.TASK_SPECS:
                raise ValueError(f"unknown task {n!r}: expected one of {sorted(S.TASK_SPECS)}")
        self.unique_specs = [S.TASK_SPECS[n] for n in dict.fromkeys(names)]
        self._task_of_env = np.array([[s.name for s in self.unique_specs].index(n) for n in names])
        self._distance_fns = {d: S.DISTANCES[d] for s in self.unique_specs for d in s.distances}
        self._ee_at_rest = S.ee_at_rest  # the skills' success condition, reported in info (M3 hands over on it)
        if isinstance(onehot_index, int):
            onehot_index = [onehot_index] * num_envs
        onehot_index = list(onehot_index)
        if len(onehot_index) != num_envs or any(not (0 <= i < num_tasks_max) for i in onehot_index):
            raise ValueError(f"onehot_index must be num_envs={num_envs} ints in [0, num_tasks_max={num_tasks_max})")
        self.num_tasks_max = int(num_tasks_max)
        self._onehot_index_list = onehot_index
        self.split, self.difficulty = split, difficulty
        if force_threshold == "auto":
            force_threshold = 30000.0 if split == "train" else None
        if force_threshold is not None and not (isinstance(force_threshold, (int, float)) and force_threshold > 0):
            raise ValueError(f"force_threshold must be a positive number, None or 'auto', got {force_threshold!r}")
        self.force_threshold = force_threshold
        all_eps = E.load_episodes(split, data_dir)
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
            self.single_action_space = gym.spaces.Box(-1.0, 1.0, (10,), np.float32)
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

    def close(self):
        """Frees the scene (and its GPU buffers) even while this object lives on: drops this
        env's handles into the scene and its episode lists, and lets ManiSkill's gc.collect()
        reach what __init__ froze. gc.freeze() cannot pick objects: the re-freeze also pins the
        current scene of any other live world env in this process, which then outlives that
        env's next rebuild: at most one scene per other env per construction or close of an env
        that freezes (a CPU worker builds its envs once, so a few single-sub-scene scenes at
        start-up; batched envs do not freeze). Measured: an env that freezes (reconfiguration_freq
        1) keeps its last scene alive after close() while the env object lives (its objects stay
        reachable through frozen ones); a CPU worker exits right after closing, so only a process
        that builds many such envs in turn (the test suite) holds them."""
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
            self.layouts.append(L.make_layout(ep["layout"]))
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
        self.geom = LayoutGeometry.of(self.layouts, self.device)

    # ------------------------------------------------------------------------------------------
    def _after_reconfigure(self, options):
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
        self.receptacle = z(torch.long)
        self.hold_offset = Pose.create_from_pq(torch.zeros(B, 3, device=dev),
                                               torch.tensor([[1.0, 0, 0, 0]] * B, device=dev))
        self.prev_ee = torch.zeros(B, 3, device=dev)
        self.obj_start, self.goal_pos = torch.zeros(B, 3, device=dev), torch.zeros(B, 3, device=dev)
        self.base_start = torch.zeros(B, 3, device=dev)
        self.fridge_target, self.drawer_target = z(), z()
        self._zeros3 = torch.zeros(1, 3)
        self.ee_rest_base = torch.tensor(EE_REST_BASE, dtype=torch.float32, device=dev)
        self._snap = {}  # the state-read cache (WorldState), empty once the rebuilt scene is set up
        self.dist_prev = {}
        self.dist_delta = {}
        self.current_episodes = [None] * B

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

    def _listed_episode_seed(self, env: int, ep: dict) -> int:
        return zlib.crc32(f"{self.split}/{self._spec_of(env).name}/{ep['id']}".encode()) % 2**31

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
        kept = self._controller_targets() if "env_idx" in options else None
        obs, info = super().reset(seed=seed, options=options)
        if kept is not None:
            self._restore_controller_targets(kept, options["env_idx"])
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

    def _controller_targets(self) -> dict:
        """Copies of the accumulated joint targets of the controllers (the arm's use_target)."""
        subs = getattr(self.agent.controller, "controllers", {})
        kept = {(name, attr): getattr(c, attr).clone() for name, c in subs.items()
                for attr in ("_start_qpos", "_target_qpos") if isinstance(getattr(c, attr, None), torch.Tensor)}
        # the ee controllers' accumulated target pose (Fetch's pd_ee_target_* modes)
        kept.update({(name, "_target_pose"): c._target_pose.raw_pose.clone() for name, c in subs.items()
                     if isinstance(getattr(c, "_target_pose", None), Pose)})
        return kept

    def _restore_controller_targets(self, kept: dict, env_idx) -> None:
        """ManiSkill's partial reset ends by resetting every controller of every sub-env (its reset
        mask is all ones again by then), which would snap the arm targets of the sub-envs still
        running to their current, sagged joint positions. Put those sub-envs' targets back."""
        running = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        running[torch.as_tensor(env_idx, device=self.device).long()] = False
        subs = self.agent.controller.controllers
        for (name, attr), old in kept.items():
            cur = getattr(subs[name], attr)
            (cur.raw_pose if attr == "_target_pose" else cur)[running] = old[running]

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
            qpos[:, self.arm_idx] = torch.tensor(ARM_REST, dtype=torch.float32)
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
            self.receptacle[env_idx] = torch.tensor([{"fridge": 1, "cabinet": 2}.get(e["obj_receptacle"], 0)
                                                     for e in eps])
            for name in ("holding_obj", "holding_fridge", "holding_drawer", "picked", "placed", "grasp_event",
                         "place_event", "release_event", "first_pick", "first_place"):
                getattr(self, name)[env_idx] = False
            self.stage_steps[env_idx] = 0
            self.max_force[env_idx] = 0.0
            self.opened[env_idx] = torch.tensor([e["kind"] not in ("closed_fridge", "closed_cabinet") for e in eps])
            # task-specific start state (e.g. object held)
            for k, spec in enumerate(self.unique_specs):
                sel = [j for j, i in enumerate(idx) if self._task_of_env[i] == k]
                if sel:
                    spec.initialize(self, env_idx[sel], [eps[j] for j in sel])
        if self.gpu_sim_enabled:  # apply the new state and refresh link poses (no physics step)
            self.scene._gpu_apply_all()
            self.scene.px.gpu_update_articulation_kinematics()
            self.scene._gpu_fetch_all()
        self.agent.controller.reset()
        self._invalidate()
        self.prev_ee[env_idx] = self.ee_pos[env_idx]
        self.stage[env_idx] = self._compute_stage()[env_idx]
        for n, dist in self._distance_fns.items():  # each distance once, as in _update_progress
            cur = dist(self)
            if n not in self.dist_prev:
                self.dist_prev[n], self.dist_delta[n] = cur.clone(), torch.zeros_like(cur)
            self.dist_prev[n][env_idx] = cur[env_idx]
            self.dist_delta[n][env_idx] = 0.0
        for spec in self.unique_specs:
            spec.reset_flags(self, env_idx)

    def _object_start(self, i, ep):
        lay = self.layouts[i]
        return E.object_world(lay, ep["obj_receptacle"], ep["obj_local"], self.categories[i], ep["drawer_qpos"])[:2] + \
            [lay.surface_z(ep["obj_receptacle"]) + CATEGORIES[self.categories[i]].half_height + 0.002]

    def _goal_world(self, i, ep):
        lay = self.layouts[i]
        return E.object_world(lay, ep["goal_receptacle"], ep["goal_local"], self.categories[i])

    # ------------------------------------------------------------------------------------------
    def _step_action(self, action):
        if action is None:
            return super()._step_action(None)
        if self.control_mode != SUCTION_CTRL:
            return self._step_fetch_action(action)
        a = torch.as_tensor(np.asarray(action) if not isinstance(action, torch.Tensor) else action,
                            dtype=torch.float32, device=self.device)
        if a.ndim == 1:
            a = a[None].expand(self.num_envs, -1)
        if a.shape[-1] != 10:
            raise ValueError(f"action must have 10 entries (7 arm, base forward, base yaw, grip), "
                             f"got shape {tuple(a.shape)}")
        a = a.clamp(-1.0, 1.0)
        B = a.shape[0]
        full = torch.zeros(B, 13, device=self.device)
        full[:, :7] = a[:, :7] * (self.arm_step / MAX_ARM_STEP)
        full[:, 7] = 1.0  # fingers open
        full[:, 8] = 0.0  # head pan
        full[:, 9] = HEAD_TILT
        full[:, 10] = TORSO
        full[:, 11] = a[:, 7]
        full[:, 12] = a[:, 8]
        super()._step_action(full)
        self._update_grasp(a[:, 9])
        self._update_progress()
        return a

    def _step_fetch_action(self, action):
        """An action of one of ManiSkill's Fetch modes: Fetch's own controllers take all of it (arm,
        fingers, head, torso, base, as on stock Fetch); the gripper dimension also drives the suction
        grasp: commanding the fingers closed (< 0; 1 opens them, -1 closes them) grips."""
        width = self.single_action_space.shape[0]
        if not isinstance(action, dict) and np.shape(action)[-1:] != (width,):
            raise ValueError(f"action must have {width} entries in control_mode {self.control_mode!r} "
                             f"({self.agent.controller.action_mapping}), got shape {tuple(np.shape(action))}")
        a = super()._step_action(action)  # batched [B, D]
        start, _ = self.agent.controller.action_mapping["gripper"]
        self._update_grasp(-a[:, start].to(self.device).float())
        self._update_progress()
        return a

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


    def _update_progress(self):
        self.first_pick = self.grasp_event & ~self.picked
        self.picked |= self.holding_obj
        self.opened |= self.receptacle_open()
        d_goal = torch.linalg.norm(self.obj_pos - self.goal_pos, dim=1)
        self.place_event = self.release_event & (d_goal < GRASP_DIST)
        self.first_place = self.place_event & ~self.placed
        self.placed |= self.place_event
        new_stage = self._compute_stage()
        self.stage_steps = torch.where(new_stage == self.stage, self.stage_steps + 1,
                                       torch.zeros_like(self.stage_steps))
        self.stage = new_stage
        if self.force_threshold is not None:
            f = self.agent.robot.get_net_contact_forces(self._force_links)
            self.max_force = torch.linalg.norm(f, dim=-1).max(dim=1).values
        # each distance once per step: specs share names (ee_obj, ee_rest, ...), and a second
        # update in the same step would see prev == cur and zero the delta
        for n, dist in self._distance_fns.items():
            cur = dist(self)
            self.dist_delta[n] = self.dist_prev[n] - cur
            self.dist_prev[n] = cur
        for spec in self.unique_specs:
            spec.update_flags(self)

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
        for k, spec in enumerate(self.unique_specs):
            out = torch.where(self.task_id == k, spec.release_blocked(self), out)
        return out

    def _compute_stage(self) -> torch.Tensor:
        out = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        for k, spec in enumerate(self.unique_specs):
            out = torch.where(self.task_id == k, spec.stage(self), out)
        return out

    # ------------------------------------------------------------------------------------------
    def evaluate(self) -> dict:
        B, dev = self.num_envs, self.device
        success = torch.zeros(B, dtype=torch.bool, device=dev)
        fail = torch.zeros(B, dtype=torch.bool, device=dev)
        wrong = torch.zeros(B, dtype=torch.bool, device=dev)
        for k, spec in enumerate(self.unique_specs):
            m = self.task_id == k
            success = torch.where(m, spec.success(self), success)
            fail = torch.where(m, spec.fail(self), fail)
            wrong = torch.where(m, spec.wrong_grasp(self), wrong)
        force = torch.zeros_like(fail) if self.force_threshold is None else self.max_force > self.force_threshold
        fail = (fail | force) & ~success
        # why a failing step fails (an episode's end reason): a drop, the force limit, a wrong grasp
        return dict(success=success, fail=fail, released=fail & self.release_event, fail_force=fail & force,
                    wrong_pick=fail & wrong, picked=self.picked.clone(), opened=self.opened.clone(),
                    placed=self.placed.clone(), holding=self.holding_obj.clone(),
                    plan_receptacle=self.receptacle.clone(), plan_picked=self.picked.clone(),
                    plan_opened=self.opened.clone(), plan_holding=self.holding_obj.clone(),
                    plan_stage=self.stage.clone(), ee_at_rest=self._ee_at_rest(self),
                    receptacle_open=self.receptacle_open(),
                    stage_steps=self.stage_steps.clone(),
                    task_id=self.task_id.clone(), force=self.max_force.clone())

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        r = torch.zeros(self.num_envs, device=self.device)
        for k, spec in enumerate(self.unique_specs):
            r = torch.where(self.task_id == k, spec.reward(self, info) + spec.slack, r)
        return r

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 10.0

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return info["success"].float()

    # ------------------------------------------------------------------------------------------
    def _get_obs_agent(self):
        return dict()

    def contract_obs(self, raw_obs) -> dict:
        """The learner's contract keys (tasks/api.py) from a raw observation of this env."""
        from tasks.observations import to_contract_obs
        return to_contract_obs(raw_obs)

    def _get_obs_extra(self, info: dict):
        qpos = self.robot_qpos
        base, s0 = qpos[:, 0:3], self.base_start
        ee = self.ee_pos
        c0, sn0 = torch.cos(s0[:, 2:3]), torch.sin(s0[:, 2:3])
        c, s = torch.cos(base[:, 2:3]), torch.sin(base[:, 2:3])
        # [ee->obj_start, ee->goal] rotated into the target frame; ee - base into the base frame
        v = torch.stack([self.obj_start - ee, self.goal_pos - ee], 1)  # [B, 2, 3]
        vx, vy = v[..., 0], v[..., 1]
        if self.target_frame == "ee":
            q_inv = self.agent.tcp.pose.inv().q[:, None].expand(-1, 2, -1)
            v_target = quaternion_apply(q_inv, v).reshape(-1, 6)
        else:
            ct, st = (c0, sn0) if self.target_frame == "start" else (c, s)
            v_target = torch.stack([*into_frame(vx, vy, ct, st), v[..., 2]], 2).reshape(-1, 6)
        rx, ry = ee[:, 0:1] - base[:, 0:1], ee[:, 1:2] - base[:, 1:2]
        ee_base = torch.cat([*into_frame(rx, ry, c, s), ee[:, 2:3]], 1)
        dx, dy = base[:, 0:1] - s0[:, 0:1], base[:, 1:2] - s0[:, 1:2]
        ego = torch.cat([*into_frame(dx, dy, c0, sn0), wrap_angle(base[:, 2:3] - s0[:, 2:3])], 1)
        # holding: the ee grasps anything, the object or a handle (the paper's holding sensor; not
        # the object-only plan_holding / info "holding")
        state = torch.cat([v_target, self.holding_anything().float()[:, None], self.ee_rest_base[None] - ee_base,
                           qpos[:, self.arm_idx], ego], 1)
        return dict(state=state, task_onehot=self._onehot)

