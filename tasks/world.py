"""FetchHomeEnv: the Fetch home-rearrangement world (ManiSkill3 BaseEnv), hosting one task per sub-scene.

Scene (per sub-scene, built from primitives; see tasks/layout.py): walls, counter, table, side table,
two obstacles, a cabinet carcass and a fridge carcass as ONE static actor; a fridge articulation
(fixed root + hinged door with a handle), a cabinet articulation (fixed root + sliding drawer with a
handle), one target object (category from tasks/objects.py), a goal marker (visual only, hidden
from the robot's camera) and ManiSkill's Fetch. Every sub-scene has this same topology; sub-scenes
differ by poses and sizes (each sub-scene's actors are built with set_scene_idxs and merged, as
ManiSkill's own scene builders do), so physx_cuda batched views work. The fridge and drawer joints
carry a stiff PD drive whose target is latched, so they never move on their own (settled); holding
a handle moves the drive target.

Robot and action: the env's action space is 10-D in [-1, 1]: 7 arm joint deltas (x 0.1 rad, on a
target-accumulating PD controller so the arm does not sag), base forward velocity (x 1 m/s), base
yaw rate (x 1.5 rad/s), grip. It is expanded to the 13-D `suction_ctrl` controller of the
`fetch_suction` agent (torso and head held at fixed absolute targets, the fingers open).

Suction grasp (batched tensors, no per-sub-env loop): after each control step, where grip > 0 and
nothing is held, the ee (gripper_link) attaches to the object if within GRASP_DIST (0.15 m), else to
the fridge or drawer handle if within GRASP_DIST; grip <= 0 releases. The object cannot be grasped
while it is enclosed: inside the fridge with the door below FRIDGE_OPEN_THRESHOLD, or inside the
cabinet carcass (the drawer not pulled out far enough to bring it out); the gripper passes through
the door and drawer panels (it ignores their collisions so that it can hold a handle), so without
this rule it could take the object through a closed door. A held object follows the ee
kinematically (its grasp-time pose relative to the ee is kept; velocities zeroed). A held handle
drives its joint: the ee's motion since the last step is projected onto the handle's direction of
motion (drawer: its slide axis, the grip breaks when the ee is more than HANDLE_BREAK_DIST from
the handle) or the door turns by the change of the ee's bearing about the hinge (the grip breaks when
the ee's distance from the hinge axis differs from the handle's by more than HANDLE_BREAK_DIST); the
joint's drive target moves by that amount (limited per step).

Tasks: each sub-scene runs one task spec (tasks/specs.py; `task_names=[...]`, one per sub-scene or
one for all). The spec samples the episode (from the versioned episode cache, tasks/episodes.py),
sets its start state, and gives reward, success, failure, horizon and plan stages.

Episodes and layouts: a sub-scene's layout (room, furniture sizes and poses) and object category are
fixed when the scene is built; resets in between draw episodes of that layout and, where the task
has them, of that object category (placements are checked per object size). On CPU (num_envs=1)
the default reconfiguration_freq is 1 (a new layout every episode; a rebuild costs ~0.1 s); a
seeded reset rebuilds (unless options["reconfigure"] is given), so `reset(seed=s)` fully
determines the episode; `reset(options=
{"episodes": [ep, ...]})` runs given episodes (rebuilding when the layout or category differs),
`reset(options={"episode_index": [i, ...]})` the i-th episodes of each sub-env's `episode_list`. On
GPU (num_envs > 1) the default is 0 (layouts fixed for the run, one per sub-scene).

Physics: sim 60 Hz, control 20 Hz (3 substeps; SIM_FREQ / CONTROL_FREQ).

kwargs (besides ManiSkill's num_envs, obs_mode, control_mode (only "suction_ctrl"), reward_mode,
render_mode, sim_backend, reconfiguration_freq, sensor_configs, ...): task_names, split ("train" |
"eval"), difficulty ("easy" | "hard" | "all"), receptacles (subset of the object receptacles, or
None), kinds (subset of the episode kinds of tasks.episodes.KINDS, or None), camera_size (head
camera resolution, default 64), force_threshold (newtons; "auto" = 30 kN on the train split and
none on eval, as in the paper; None disables), target_frame ("start" |
"base", the frame of the target vectors in the state, see Observations), num_tasks_max (one-hot
width), onehot_index (int or one per sub-scene), data_dir (episode cache root). Unknown kwargs, an
unknown split / difficulty / task / obs_mode raise one clear error naming the problem.

Observations (`obs_mode` "state" or a camera mode "depth" / "rgb" / "rgb+depth" / "rgbd"): the
agent part is empty; `extra` holds "state" [B, 20] (ee->object-start 3, ee->goal 3, holding 1,
ee->rest 3, arm joints 7, base egomotion 3 -- the two target vectors (targets fixed at episode
start) expressed in the robot's start frame, or with target_frame="base" in its current base frame,
ee->rest in the current base frame, egomotion (dx, dy, dyaw) of the base in its start frame) and
"task_onehot" [B, num_tasks_max]. With a camera mode the head depth/RGB camera (camera_size^2) is
in sensor_data["fetch_head"].
`tasks.observations.to_contract_obs(raw_obs)` (also `env.contract_obs(raw_obs)`) maps any of these
raw observations to the learner's contract keys (tasks/api.py).

info (every step and at reset; tensors [B]): success, fail, picked, opened, placed, holding,
plan_receptacle (0 open, 1 fridge, 2 cabinet: where the object started), plan_picked (sticky),
plan_opened (sticky; True when the receptacle started open), plan_holding, plan_stage, ee_at_rest
(the end-effector within the rest tolerance), receptacle_open (the object's receptacle open now, not
sticky; True for open surfaces; with ee_at_rest and holding, the skills' success), task_id,
stage_steps, force (max contact force on the robot, when a force threshold is set).
"""
from __future__ import annotations

import gc
import math
import zlib
from typing import Any, Optional, Sequence

import numpy as np
import sapien
import torch

from mani_skill.agents.controllers import (PDBaseForwardVelControllerConfig, PDJointPosControllerConfig,
                                           PDJointPosMimicControllerConfig)
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.fetch.fetch import FETCH_WHEELS_COLLISION_BIT, Fetch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building.ground import build_ground
from mani_skill.utils.structs import Actor, Articulation, Pose
from mani_skill.utils.structs.base import BaseStruct
from mani_skill.utils.structs.types import GPUMemoryConfig, SimConfig

from tasks import episodes as E
from tasks import layout as L
from tasks.objects import CATEGORIES

GRASP_DIST = 0.15
HANDLE_COLLISION_BIT = 28
GRIPPER_LINKS = ("gripper_link", "l_gripper_finger_link", "r_gripper_finger_link", "wrist_roll_link")
HANDLE_BREAK_DIST = 0.4
FRIDGE_OPEN_THRESHOLD = 1.22
DRAWER_OPEN_THRESHOLD = 0.45
TORSO = 0.30
HEAD_TILT = 0.65
# arm rest configuration (shoulder_pan, shoulder_lift, upperarm_roll, elbow_flex, forearm_roll,
# wrist_flex, wrist_roll): ee in front of the body above the base, clear of furniture
ARM_REST = (1.32, 1.40, -0.20, 1.72, 0.0, 1.66, 0.0)
BASE_YAW_SCALE = 1.5
MAX_DRAWER_STEP = 0.05
MAX_DOOR_STEP = 0.12
STATE_DIM = 20
SIM_FREQ, CONTROL_FREQ = 60, 20  # 3 physics substeps per control step
CAMERA_MODES = ("depth", "rgb", "rgb+depth", "rgbd", "sensor_data")
OBS_MODES = ("state", "state_dict", "none") + CAMERA_MODES
# Frame of the ee->object-start and ee->goal vectors: the robot's base at the episode start, or
# its base now (then the vector turns with the robot and maps linearly onto arm motions).
TARGET_FRAMES = ("start", "base")


@register_agent()
class SuctionFetch(Fetch):
    """ManiSkill's Fetch with one head camera and the `suction_ctrl` controller (arm target-delta
    joint PD, open fingers, torso/head at absolute targets, base forward/yaw velocity)."""

    uid = "fetch_suction"
    camera_size = 64

    @property
    def _sensor_configs(self):
        return [CameraConfig(uid="fetch_head", pose=Pose.create_from_pq([0, 0, 0], [1, 0, 0, 0]),
                             width=self.camera_size, height=self.camera_size, fov=1.6, near=0.01, far=10,
                             entity_uid="head_camera_link")]

    @property
    def _controller_configs(self):
        arm = PDJointPosControllerConfig(self.arm_joint_names, -0.1, 0.1, self.arm_stiffness, self.arm_damping,
                                         self.arm_force_limit, use_delta=True, use_target=True)
        grip = PDJointPosMimicControllerConfig(self.gripper_joint_names, -0.01, 0.05, self.gripper_stiffness,
                                               self.gripper_damping, self.gripper_force_limit,
                                               mimic={"r_gripper_finger_joint": {"joint": "l_gripper_finger_joint"}})
        body = PDJointPosControllerConfig(self.body_joint_names, None, None, 1e5, 1e4, 1e5, normalize_action=False)
        base = PDBaseForwardVelControllerConfig(self.base_joint_names, lower=[-1, -BASE_YAW_SCALE],
                                                upper=[1, BASE_YAW_SCALE], damping=1000, force_limit=500)
        return dict(suction_ctrl=dict(arm=arm, gripper=grip, body=body, base=base))  # built fresh each call


def _quat_yaw(yaw: float) -> list:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def _views_and_the_rest(views: dict, registered: dict) -> list:
    """The merged views, then each registered struct whose objects no view holds."""
    in_view = {id(o) for v in views.values() for o in v._objs}
    return list(views.values()) + [r for r in registered.values() if not all(id(o) in in_view for o in r._objs)]


class FetchHomeEnv(BaseEnv):
    """Base env of the home world; see the module docstring. Tasks come from tasks.specs."""

    SUPPORTED_ROBOTS = ["fetch_suction"]
    SUPPORTED_OBS_MODES = OBS_MODES
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    agent: SuctionFetch
    default_task = "rearrange"

    def __init__(self, *args, robot_uids="fetch_suction", task_names: Optional[Sequence[str]] = None,
                 split: str = "train", difficulty: str = "all", receptacles: Optional[Sequence[str]] = None,
                 kinds: Optional[Sequence[str]] = None, camera_size: int = 64, force_threshold: Any = "auto",
                 target_frame: str = "start",
                 num_tasks_max: int = 1, onehot_index: Any = 0, data_dir: Optional[str] = None, num_envs: int = 1,
                 reconfiguration_freq: Optional[int] = None, control_mode: Optional[str] = None,
                 obs_mode: Optional[str] = None, **kwargs):
        from tasks import specs as S  # local import: specs imports this module

        E.check_split(split)
        E.check_difficulty(difficulty)
        allowed = {"render_mode", "shader_dir", "enable_shadow", "sensor_configs", "human_render_camera_configs",
                   "viewer_camera_configs", "robot_init_qpos_noise", "sim_config", "reward_mode", "sim_backend",
                   "render_backend", "parallel_in_single_scene", "enhanced_determinism", "render_mode",
                   "reward_mode"}
        unknown = sorted(set(kwargs) - allowed)
        if unknown:
            raise TypeError(f"{type(self).__name__}: unknown keyword argument(s) {unknown}")
        if "render_backend" not in kwargs and not torch.cuda.is_available():
            # ManiSkill's default asks for a CUDA renderer and warns once per env when it falls back
            kwargs["render_backend"] = "sapien_cpu"
        if obs_mode is not None and obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}: expected one of {OBS_MODES}")
        if control_mode not in (None, "suction_ctrl"):
            raise ValueError(f"unknown control_mode {control_mode!r}: this env only supports 'suction_ctrl' "
                             "(10-D action: 7 arm deltas, base forward, base yaw, grip)")
        if not isinstance(camera_size, int) or camera_size < 8:
            raise ValueError(f"camera_size must be an int >= 8, got {camera_size!r}")
        if target_frame not in TARGET_FRAMES:
            raise ValueError(f"unknown target_frame {target_frame!r}: expected one of {TARGET_FRAMES}")
        self.target_frame = target_frame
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
                         control_mode="suction_ctrl", obs_mode=obs_mode, **kwargs)
        import gymnasium as gym
        from gymnasium.vector.utils import batch_space
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (10,), np.float32)
        self.action_space = batch_space(self.single_action_space, n=self.num_envs) if self.num_envs > 1 \
            else self.single_action_space

    # ------------------------------------------------------------------------------------------
    @property
    def _default_sim_config(self):
        return SimConfig(sim_freq=SIM_FREQ, control_freq=CONTROL_FREQ, spacing=12,
                         gpu_memory_config=GPUMemoryConfig(max_rigid_contact_count=2 ** 21, max_rigid_patch_count=2 ** 19))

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
            statics.append(self._build_static(i, lay))
            fridges.append(self._build_fridge(i, lay))
            cabinets.append(self._build_cabinet(i, lay))
            objs.append(self._build_object(i, CATEGORIES[self.categories[i]]))
        self.static = Actor.merge(statics, "static")
        self.fridge = Articulation.merge(fridges, "fridge", merge_links=True)
        self.cabinet = Articulation.merge(cabinets, "cabinet", merge_links=True)
        self.obj = Actor.merge(objs, "object")
        self.goal_marker = self._build_goal_marker()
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
        self._make_layout_tensors()

    def _color(self, rgba):
        return sapien.render.RenderMaterial(base_color=list(rgba))

    def _build_static(self, i, lay: L.Layout):
        b = self.scene.create_actor_builder()
        b.set_scene_idxs([i])
        b.initial_pose = sapien.Pose()  # shapes carry their own poses (room frame at the origin)
        W, D, T, H = lay.width, lay.depth, L.WALL_THICK, L.WALL_HEIGHT
        wall_col = self._color((0.8, 0.78, 0.72, 1))
        for cx, cy, hx, hy in ((0, D / 2 + T / 2, W / 2 + T, T / 2), (0, -D / 2 - T / 2, W / 2 + T, T / 2),
                               (W / 2 + T / 2, 0, T / 2, D / 2), (-W / 2 - T / 2, 0, T / 2, D / 2)):
            pose = sapien.Pose([cx, cy, H / 2])
            b.add_box_collision(pose, [hx, hy, H / 2])
            b.add_box_visual(pose, [hx, hy, H / 2], material=wall_col)

        def box(piece, center, half, rgba, visual=True):
            q = _quat_yaw(piece.yaw)
            c = piece.to_world(np.array(center, dtype=np.float64))
            pose = sapien.Pose([float(c[0]), float(c[1]), float(center[2])], q)
            b.add_box_collision(pose, half)
            if visual:
                b.add_box_visual(pose, half, material=self._color(rgba))

        for kind, rgba in (("counter", (0.55, 0.45, 0.35, 1)), ("table", (0.45, 0.3, 0.2, 1)),
                           ("side_table", (0.35, 0.45, 0.55, 1)), ("bin", (0.3, 0.3, 0.3, 1)),
                           ("plant", (0.2, 0.5, 0.25, 1))):
            p = lay.pieces[kind]
            d, w, h = p.size
            box(p, [0, 0, h / 2], [d / 2, w / 2, h / 2], rgba)
        # cabinet carcass: plinth under the drawer, top plate, two sides, back
        p = lay.pieces["cabinet"]
        d, w, h = p.size
        col = (0.75, 0.75, 0.78, 1)
        z0 = L.DRAWER_BOTTOM_Z - 0.08
        box(p, [0, 0, z0 / 2], [d / 2, w / 2, z0 / 2], col)
        box(p, [0, 0, h - 0.02], [d / 2, w / 2, 0.02], col)
        box(p, [0, w / 2 - 0.02, (z0 + h) / 2], [d / 2, 0.02, (h - z0) / 2], col)
        box(p, [0, -w / 2 + 0.02, (z0 + h) / 2], [d / 2, 0.02, (h - z0) / 2], col)
        box(p, [-d / 2 + 0.02, 0, (z0 + h) / 2], [0.02, w / 2, (h - z0) / 2], col)
        # fridge carcass: back, sides, top, bottom, one shelf
        p = lay.pieces["fridge"]
        d, w, h = p.size
        t = L.FRIDGE_WALL
        col = (0.92, 0.92, 0.95, 1)
        box(p, [-d / 2 + t / 2, 0, h / 2], [t / 2, w / 2, h / 2], col)
        box(p, [0, w / 2 - t / 2, h / 2], [d / 2, t / 2, h / 2], col)
        box(p, [0, -w / 2 + t / 2, h / 2], [d / 2, t / 2, h / 2], col)
        box(p, [0, 0, h - t / 2], [d / 2, w / 2, t / 2], col)
        box(p, [0, 0, 0.1], [d / 2, w / 2, 0.1], col)
        box(p, [0, 0, L.FRIDGE_SHELF_Z - 0.015], [d / 2 - t, w / 2 - t, 0.015], (0.8, 0.85, 0.9, 1))
        return b.build_static(name=f"static_{i}")

    def _articulation_root(self, i, p):
        """Builder of a fixed articulation for layout piece p in sub-scene i, with its body link."""
        ab = self.scene.create_articulation_builder()
        ab.set_scene_idxs([i])
        ab.initial_pose = sapien.Pose([p.x, p.y, 0.0], _quat_yaw(p.yaw))
        root = ab.create_link_builder()
        root.set_name("body")
        root.set_mass_and_inertia(10.0, sapien.Pose(), [1.0, 1.0, 1.0])
        return ab, root

    def _build_fridge(self, i, lay: L.Layout):
        p = lay.pieces["fridge"]
        d, w, h = p.size
        s = p.hinge_side
        ab, root = self._articulation_root(i, p)
        door = ab.create_link_builder(root)
        door.set_name("door")
        T = L.FRIDGE_DOOR_T
        col = self._color((0.85, 0.88, 0.92, 1))
        panel = sapien.Pose([T / 2, -s * w / 2, h / 2 + 0.01])
        door.add_box_collision(panel, [T / 2, w / 2 - 0.005, h / 2 - 0.02], density=200)
        door.add_box_visual(panel, [T / 2, w / 2 - 0.005, h / 2 - 0.02], material=col)
        handle = sapien.Pose([T + 0.025, -s * (w - 0.07), L.FRIDGE_HANDLE_Z])
        door.add_box_collision(handle, [0.025, 0.015, 0.12], density=200)
        door.add_box_visual(handle, [0.025, 0.015, 0.12], material=self._color((0.2, 0.2, 0.2, 1)))
        # joint axis (joint frame x) = s * z: positive angles swing the door outwards
        q = [0.7071068, 0, -0.7071068, 0] if s > 0 else [0.7071068, 0, 0.7071068, 0]
        door.set_joint_name("door_hinge")
        door.set_joint_properties("revolute", limits=[[0.0, L.FRIDGE_OPEN_MAX]],
                                  pose_in_parent=sapien.Pose([d / 2 + 0.003, s * w / 2, 0.0], q),
                                  pose_in_child=sapien.Pose([0, 0, 0], q), friction=0.0, damping=0.0)
        return ab.build(name=f"fridge_{i}", fix_root_link=True)

    def _build_cabinet(self, i, lay: L.Layout):
        p = lay.pieces["cabinet"]
        d, w, h = p.size
        ab, root = self._articulation_root(i, p)
        dr = ab.create_link_builder(root)
        dr.set_name("drawer")
        col = self._color((0.65, 0.5, 0.35, 1))
        DD, zb, wh = L.DRAWER_DEPTH, L.DRAWER_BOTTOM_Z, L.DRAWER_WALL_H
        cx = d / 2 - DD / 2 - 0.02
        iw = w / 2 - 0.045
        parts = [([cx, 0, zb - 0.01], [DD / 2, iw, 0.01]),  # bottom
                 ([cx - DD / 2 + 0.01, 0, zb + wh / 2], [0.01, iw, wh / 2]),  # back
                 ([cx, iw - 0.01, zb + wh / 2], [DD / 2, 0.01, wh / 2]),
                 ([cx, -iw + 0.01, zb + wh / 2], [DD / 2, 0.01, wh / 2]),
                 ([d / 2 - 0.01, 0, zb + 0.05], [0.01, w / 2 - 0.046, 0.09])]  # front panel
        for c, half in parts:
            dr.add_box_collision(sapien.Pose(c), half, density=200)
            dr.add_box_visual(sapien.Pose(c), half, material=col)
        handle = sapien.Pose([d / 2 + 0.025, 0, L.DRAWER_HANDLE_Z])
        dr.add_box_collision(handle, [0.025, 0.1, 0.015], density=200)
        dr.add_box_visual(handle, [0.025, 0.1, 0.015], material=self._color((0.2, 0.2, 0.2, 1)))
        dr.set_joint_name("drawer_slide")
        dr.set_joint_properties("prismatic", limits=[[0.0, L.DRAWER_OPEN_MAX]], pose_in_parent=sapien.Pose(),
                                pose_in_child=sapien.Pose(), friction=0.0, damping=0.0)
        return ab.build(name=f"cabinet_{i}", fix_root_link=True)

    def _object_builder(self, i, cat, initial_pose):
        """An actor builder of object category `cat` in sub-scene i (targets and distractors)."""
        b = self.scene.create_actor_builder()
        b.set_scene_idxs([i])
        mat = sapien.pysapien.physx.PhysxMaterial(0.8, 0.7, 0.0)
        if cat.shape == "box":
            b.add_box_collision(half_size=list(cat.dims), material=mat, density=cat.density)
            b.add_box_visual(half_size=list(cat.dims), material=self._color(cat.color))
        else:
            up = sapien.Pose(q=[0.7071068, 0, 0.7071068, 0])  # cylinder axis x -> z
            b.add_cylinder_collision(up, radius=cat.dims[0], half_length=cat.dims[1], material=mat, density=cat.density)
            b.add_cylinder_visual(up, radius=cat.dims[0], half_length=cat.dims[1], material=self._color(cat.color))
        b.initial_pose = initial_pose
        return b

    def _build_object(self, i, cat):
        return self._object_builder(i, cat, sapien.Pose([0, 0, 2.0 + i])).build(name=f"object_{i}")

    def _build_goal_marker(self):
        """One visual-only actor over all sub-scenes (not a merge of per-scene actors: ManiSkill can
        hide only unmerged actors, and on GPU a hidden actor's set_pose is deferred until it is
        shown, so the sensors never see the marker)."""
        b = self.scene.create_actor_builder()
        b.add_sphere_visual(radius=0.04, material=self._color((0.1, 0.9, 0.1, 0.6)))
        b.initial_pose = sapien.Pose([0, 0, -1.0])
        return b.build_kinematic(name="goal_marker")

    def _make_layout_tensors(self):
        dev = self.device
        f_hinge, f_sign, f_handle, c_axis, c_handle, hh = [], [], [], [], [], []
        f_bear, f_rad, c_closed = [], [], []
        boxes = {"fridge": [], "cabinet": []}  # x, y, cos yaw, sin yaw, half depth, half width, height
        for lay, cat in zip(self.layouts, self.categories):
            for kind, rows in boxes.items():
                q = lay.pieces[kind]
                rows.append([q.x, q.y, math.cos(q.yaw), math.sin(q.yaw), q.size[0] / 2, q.size[1] / 2, q.size[2]])
            p = lay.pieces["fridge"]
            d, w, h = p.size
            hw = p.to_world(np.array([d / 2 + 0.003, p.hinge_side * w / 2]))
            f_hinge.append([hw[0], hw[1], L.FRIDGE_HANDLE_Z])
            f_sign.append(float(p.hinge_side))
            f_handle.append([L.FRIDGE_DOOR_T + 0.025, -p.hinge_side * (w - 0.07), L.FRIDGE_HANDLE_Z])
            hp = p.to_world(np.array([d / 2 + 0.003 + L.FRIDGE_DOOR_T + 0.025, p.hinge_side * w / 2 - p.hinge_side * (w - 0.07)]))
            f_bear.append(math.atan2(hp[1] - hw[1], hp[0] - hw[0]))
            f_rad.append(float(np.hypot(hp[1] - hw[1], hp[0] - hw[0])))
            c = lay.pieces["cabinet"]
            c_axis.append([math.cos(c.yaw), math.sin(c.yaw), 0.0])
            c_handle.append([c.size[0] / 2 + 0.025, 0.0, L.DRAWER_HANDLE_Z])
            ch = c.to_world(np.array([c.size[0] / 2 + 0.025, 0.0]))
            c_closed.append([ch[0], ch[1], L.DRAWER_HANDLE_Z])
            hh.append(CATEGORIES[cat].half_height)
        t = lambda x: torch.tensor(x, dtype=torch.float32, device=dev)  # noqa: E731
        self.fridge_hinge, self.fridge_sign = t(f_hinge), t(f_sign)
        self.fridge_handle_local, self.cabinet_axis, self.drawer_handle_local = t(f_handle), t(c_axis), t(c_handle)
        self.obj_half_height = t(hh)
        self.fridge_handle_bearing, self.fridge_handle_radius = t(f_bear), t(f_rad)
        self.drawer_handle_closed = t(c_closed)
        self.fridge_box, self.cabinet_box = t(boxes["fridge"]), t(boxes["cabinet"])
        self.ee_rest_base = t(list(EE_REST_BASE))
        self._snap = {}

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
        self.hold_offset = Pose.create_from_pq(torch.zeros(B, 3, device=dev), torch.tensor([[1.0, 0, 0, 0]] * B, device=dev))
        self.prev_ee = torch.zeros(B, 3, device=dev)
        self.obj_start, self.goal_pos = torch.zeros(B, 3, device=dev), torch.zeros(B, 3, device=dev)
        self.base_start = torch.zeros(B, 3, device=dev)
        self.fridge_target, self.drawer_target = z(), z()
        self._zeros3 = torch.zeros(1, 3)
        self._snap = {}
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

    def _controller_targets(self) -> dict:
        """Copies of the accumulated joint targets of the controllers (the arm's use_target)."""
        subs = getattr(self.agent.controller, "controllers", {})
        return {(name, attr): getattr(c, attr).clone() for name, c in subs.items()
                for attr in ("_start_qpos", "_target_qpos") if isinstance(getattr(c, attr, None), torch.Tensor)}

    def _restore_controller_targets(self, kept: dict, env_idx) -> None:
        """ManiSkill's partial reset ends by resetting every controller of every sub-env (its reset
        mask is all ones again by then), which would snap the arm targets of the sub-envs still
        running to their current, sagged joint positions. Put those sub-envs' targets back."""
        running = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        running[torch.as_tensor(env_idx, device=self.device).long()] = False
        subs = self.agent.controller.controllers
        for (name, attr), old in kept.items():
            cur = getattr(subs[name], attr)
            cur[running] = old[running]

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
            qpos = self.agent.robot.get_qpos()[env_idx].clone() if self.agent.robot.get_qpos().shape[0] == self.num_envs \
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
            self.receptacle[env_idx] = torch.tensor([{"fridge": 1, "cabinet": 2}.get(e["obj_receptacle"], 0) for e in eps])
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
    # geometry accessors (batched). Reads are cached until the state changes (a control step, a
    # reset, a held object being moved), which keeps the per-step Python cost low on physx_cpu.
    def _cached(self, key, fn):
        c = self._snap
        v = c.get(key)
        if v is None:
            v = c[key] = fn()
        return v

    def _invalidate(self, *keys):
        if not keys:
            self._snap = {}
        for k in keys:
            self._snap.pop(k, None)

    @property
    def ee_pos(self) -> torch.Tensor:
        return self._cached("ee", lambda: self.agent.tcp.pose.p)

    @property
    def robot_qpos(self) -> torch.Tensor:
        return self._cached("qpos", lambda: self.agent.robot.get_qpos())

    @property
    def base_pose(self) -> torch.Tensor:
        return self.robot_qpos[:, 0:3]

    @property
    def obj_pos(self) -> torch.Tensor:
        return self._cached("obj", lambda: self.obj.pose.p)

    @property
    def obj_vel(self) -> torch.Tensor:
        return self._cached("objv", lambda: self.obj.linear_velocity)

    @property
    def fridge_qpos(self) -> torch.Tensor:
        return self._cached("fq", lambda: self.fridge.get_qpos()[:, 0])

    @property
    def drawer_qpos(self) -> torch.Tensor:
        return self._cached("dq", lambda: self.cabinet.get_qpos()[:, 0])

    def fridge_handle_pos(self) -> torch.Tensor:
        """Analytic: the handle turns about the hinge by the door angle (sign = hinge side)."""
        def f():
            ang = self.fridge_handle_bearing + self.fridge_sign * self.fridge_qpos
            return torch.stack([self.fridge_hinge[:, 0] + self.fridge_handle_radius * torch.cos(ang),
                                self.fridge_hinge[:, 1] + self.fridge_handle_radius * torch.sin(ang),
                                self.fridge_hinge[:, 2]], 1)
        return self._cached("fh", f)

    def drawer_handle_pos(self) -> torch.Tensor:
        return self._cached("dh", lambda: self.drawer_handle_closed + self.cabinet_axis * self.drawer_qpos[:, None])

    def receptacle_handle_pos(self) -> torch.Tensor:
        """Handle of the object's receptacle (fridge or drawer; the drawer for open receptacles)."""
        return torch.where((self.receptacle == 1)[:, None], self.fridge_handle_pos(), self.drawer_handle_pos())

    def ee_rest_world(self) -> torch.Tensor:
        """World position of the ee at its rest configuration for the current base pose."""
        base = self.base_pose
        c, s = torch.cos(base[:, 2]), torch.sin(base[:, 2])
        r = self.ee_rest_base
        return torch.stack([base[:, 0] + c * r[0] - s * r[1], base[:, 1] + s * r[0] + c * r[1],
                            torch.full_like(base[:, 0], r[2])], 1)

    @property
    def holding(self) -> torch.Tensor:
        return self.holding_obj

    @staticmethod
    def _inside(box: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """pos [B, 3] within the footprint and height of the layout piece box [B, 7]."""
        dx, dy = pos[:, 0] - box[:, 0], pos[:, 1] - box[:, 1]
        lx = box[:, 2] * dx + box[:, 3] * dy  # the piece's local frame (front = +x)
        ly = -box[:, 3] * dx + box[:, 2] * dy
        return (lx.abs() < box[:, 4]) & (ly.abs() < box[:, 5]) & (pos[:, 2] > 0.0) & (pos[:, 2] < box[:, 6])

    def obj_enclosed(self) -> torch.Tensor:
        """The object is out of the gripper's reach behind a panel: in the fridge with the door
        closed (below the open threshold), or in the cabinet carcass (a drawer object leaves it as
        the drawer is pulled out)."""
        p = self.obj_pos
        in_fridge = self._inside(self.fridge_box, p) & (self.fridge_qpos < FRIDGE_OPEN_THRESHOLD)
        return in_fridge | self._inside(self.cabinet_box, p)

    def receptacle_open(self) -> torch.Tensor:
        fo = self.fridge_qpos >= FRIDGE_OPEN_THRESHOLD
        do = self.drawer_qpos >= DRAWER_OPEN_THRESHOLD
        return torch.where(self.receptacle == 1, fo, torch.where(self.receptacle == 2, do, torch.ones_like(fo)))

    # ------------------------------------------------------------------------------------------
    def _step_action(self, action):
        if action is None:
            return super()._step_action(None)
        a = torch.as_tensor(np.asarray(action) if not isinstance(action, torch.Tensor) else action,
                            dtype=torch.float32, device=self.device)
        if a.ndim == 1:
            a = a[None].expand(self.num_envs, -1)
        if a.shape[-1] != 10:
            raise ValueError(f"action must have 10 entries (7 arm, base forward, base yaw, grip), got shape {tuple(a.shape)}")
        a = a.clamp(-1.0, 1.0)
        B = a.shape[0]
        full = torch.zeros(B, 13, device=self.device)
        full[:, :7] = a[:, :7]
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

    def _set_masked(self, mask: torch.Tensor, fn):
        """Run a setter on the sub-envs in `mask` only (GPU: through the scene reset mask)."""
        if not bool(mask.any()):
            return
        if self.gpu_sim_enabled:
            old = self.scene._reset_mask
            self.scene._reset_mask = mask
            fn(mask)
            self.scene._reset_mask = old
        else:
            fn(mask)

    def _apply_joint_targets(self, env_idx=None):
        """Push fridge_target / drawer_target of the sub-envs in env_idx (default all) to the joint
        drives. Through the articulation, not the joint: a merged joint's GPU setter indexes all B
        sub-scenes' joint slots and cannot take a subset of 2 .. B-1 of them."""
        jf, jc = self.fridge.active_joints[0], self.cabinet.active_joints[0]
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[env_idx if env_idx is not None else slice(None)] = True

        def setter(m):
            self.fridge.set_joint_drive_targets(self.fridge_target[m][:, None], joints=[jf])
            self.cabinet.set_joint_drive_targets(self.drawer_target[m][:, None], joints=[jc])
        self._set_masked(mask, setter)

    def _update_grasp(self, grip: torch.Tensor):
        self._invalidate()
        ee = self.ee_pos
        want = grip > 0
        anything = self.holding_obj | self.holding_fridge | self.holding_drawer
        was_obj = self.holding_obj
        self.holding_obj = self.holding_obj & want
        self.holding_fridge = self.holding_fridge & want
        self.holding_drawer = self.holding_drawer & want
        self.release_event = was_obj & ~self.holding_obj
        free = want & ~anything
        self.grasp_event = torch.zeros_like(want)
        if bool(free.any()):  # attach
            d_obj = torch.linalg.norm(self.obj_pos - ee, dim=1)
            fh, dh = self.fridge_handle_pos(), self.drawer_handle_pos()
            d_f, d_d = torch.linalg.norm(fh - ee, dim=1), torch.linalg.norm(dh - ee, dim=1)
            new_obj = free & (d_obj < GRASP_DIST) & ~self.obj_enclosed()
            new_f = free & ~new_obj & (d_f < GRASP_DIST) & (d_f <= d_d)
            new_d = free & ~new_obj & ~new_f & (d_d < GRASP_DIST)
            self.grasp_event = new_obj
            if bool(new_obj.any()):
                ee_pose = self.agent.tcp.pose
                off = ee_pose.inv() * self.obj.pose
                self.hold_offset = Pose.create_from_pq(torch.where(new_obj[:, None], off.p, self.hold_offset.p),
                                                       torch.where(new_obj[:, None], off.q, self.hold_offset.q))
            self.holding_obj = self.holding_obj | new_obj
            self.holding_fridge = self.holding_fridge | new_f
            self.holding_drawer = self.holding_drawer | new_d
        changed = False
        if bool(self.holding_drawer.any()):  # handle drive
            delta = ee - self.prev_ee
            step = (delta * self.cabinet_axis).sum(1).clamp(-MAX_DRAWER_STEP, MAX_DRAWER_STEP)
            tgt = (self.drawer_target + step).clamp(0.0, L.DRAWER_OPEN_MAX)
            self.drawer_target = torch.where(self.holding_drawer, tgt, self.drawer_target)
            d_d = torch.linalg.norm(self.drawer_handle_pos() - ee, dim=1)
            self.holding_drawer = self.holding_drawer & (d_d < HANDLE_BREAK_DIST)
            changed = True
        if bool(self.holding_fridge.any()):
            # the door turns with the ee's bearing about the hinge (radial ee motion does nothing)
            a = (self.prev_ee - self.fridge_hinge)[:, :2]
            b = (ee - self.fridge_hinge)[:, :2]
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            dot = (a * b).sum(1)
            step = (self.fridge_sign * torch.atan2(cross, dot)).clamp(-MAX_DOOR_STEP, MAX_DOOR_STEP)
            tgt = (self.fridge_target + step).clamp(0.0, L.FRIDGE_OPEN_MAX)
            self.fridge_target = torch.where(self.holding_fridge, tgt, self.fridge_target)
            self.holding_fridge = self.holding_fridge & \
                ((torch.linalg.norm(b, dim=1) - self.fridge_handle_radius).abs() < HANDLE_BREAK_DIST)
            changed = True
        if changed:
            self._apply_joint_targets()
        if bool(self.holding_obj.any()):  # kinematic follow of the held object
            tgt = self.agent.tcp.pose * self.hold_offset
            mask = self.holding_obj

            def setter(m):
                if self.gpu_sim_enabled:
                    p = tgt.p[m]
                    self.obj.set_pose(Pose.create_from_pq(p, tgt.q[m]))
                    self.obj.set_linear_velocity(torch.zeros_like(p))  # sized by p: no second host sync
                    self.obj.set_angular_velocity(torch.zeros_like(p))
                else:
                    self.obj.set_pose(tgt)
                    self.obj.set_linear_velocity(self._zeros3)
                    self.obj.set_angular_velocity(self._zeros3)
            self._set_masked(mask, setter)
            self._invalidate("obj", "objv")
            changed = True
        if changed and self.gpu_sim_enabled:  # push the writes to the GPU buffers (apply, then fetch)
            self.scene._gpu_apply_all()
            self.scene.px.gpu_update_articulation_kinematics()
            self.scene._gpu_fetch_all()
        self.prev_ee = ee

    def _update_progress(self):
        self.first_pick = self.grasp_event & ~self.picked
        self.picked |= self.holding_obj
        self.opened |= self.receptacle_open()
        d_goal = torch.linalg.norm(self.obj_pos - self.goal_pos, dim=1)
        self.place_event = self.release_event & (d_goal < GRASP_DIST)
        self.first_place = self.place_event & ~self.placed
        self.placed |= self.place_event
        new_stage = self._compute_stage()
        self.stage_steps = torch.where(new_stage == self.stage, self.stage_steps + 1, torch.zeros_like(self.stage_steps))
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
        for k, spec in enumerate(self.unique_specs):
            m = self.task_id == k
            success = torch.where(m, spec.success(self), success)
            fail = torch.where(m, spec.fail(self), fail)
        if self.force_threshold is not None:
            fail = fail | (self.max_force > self.force_threshold)
        return dict(success=success, fail=fail & ~success, picked=self.picked.clone(), opened=self.opened.clone(),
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
        ct, st = (c0, sn0) if self.target_frame == "start" else (c, s)
        v_target = torch.stack([ct * vx + st * vy, -st * vx + ct * vy, v[..., 2]], 2).reshape(-1, 6)
        rx, ry = ee[:, 0:1] - base[:, 0:1], ee[:, 1:2] - base[:, 1:2]
        ee_base = torch.cat([c * rx + s * ry, -s * rx + c * ry, ee[:, 2:3]], 1)
        dx, dy = base[:, 0:1] - s0[:, 0:1], base[:, 1:2] - s0[:, 1:2]
        ego = torch.cat([c0 * dx + sn0 * dy, -sn0 * dx + c0 * dy, _wrap(base[:, 2:3] - s0[:, 2:3])], 1)
        state = torch.cat([v_target, self.holding_obj.float()[:, None], self.ee_rest_base[None] - ee_base,
                           qpos[:, self.arm_idx], ego], 1)
        return dict(state=state, task_onehot=self._onehot)


# ee (gripper_link) position in the base frame at ARM_REST with TORSO (measured; see tests)
EE_REST_BASE = (0.052, -0.129, 1.037)
