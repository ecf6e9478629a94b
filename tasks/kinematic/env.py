"""KinematicHomeEnv: the home world (tasks/world/, docs/world.md) as a batched kinematic twin in
torch, for state or depth observations: no physics engine and no scene to build, B sub-envs stepped
by tensor operations (CPU or CUDA), each of them free to start any episode of its task at any reset.

The same world: the layouts, episode lists and splits, object categories, receptacles, the 10-D
action and the 20-D state (every target_frame) come from the same code as FetchHomeEnv, and so do
the grasp (tasks/world/grasp.py), the progress, the world-state record, the task specs' rewards,
success, failure and plan stages (tasks/world/progress.py, tasks/task_specs.py) and the episode
start (flags, the tasks' start states): this class gives those mixins the state they read (the
StateReads accessors, ee_pose / obj_pose, _set_object_pose, _contact_force_max) from its tensors.

Its physics, per control step (20 Hz):
  * arm: the joint targets accumulate action x arm_step, clamped to the joint limits (as
    ClampedDeltaJointPosController), and the joints follow them as a first-order lag fitted to physx
    (tasks/kinematic/motion.py). A step that would put one of ARM_SPHERES into a static box
    (tasks.world.shapes.static_parts) is blocked: the arm joints keep their previous values (and,
    if the base's motion carried the arm in, the base keeps its pose too). Where the gripper
    (GRIPPER_SPHERES) would enter a box, the base is pushed back instead (GRIPPER_PUSH_MAX per step).
  * force limit: physx fails an episode where a non-wheel link's contact force (or, under
    force_rule "accumulated", the episode's sum of its rises) exceeds its task's limit. The arm's
    own joint drives cannot press that hard; the base's drive can, when it drives the arm against a
    piece. So an arm step blocked by a box is no force event, but ARM_PRESS_STEPS steps in a row on
    which the arm would be in a box even with its own motion undone (the base drives it in, and is
    stopped) report ARM_BLOCK_FORCE (1e6 N) as the step's force: with a limit set (10 kN skills,
    30 kN main tasks on train) that fails the episode, with none (eval) it does not. Measured with
    three Pick policies on the same 16 train episodes (sampled actions): physx's instant force limit
    of 30 kN ended 0, 1 and 6 of them; this rule 0, 1 and 2; failing on any blocked arm step, 10, 2
    and 4. The twin has no contact force below that, so it ends none of the episodes that the
    accumulated rule ends in physx for an arm that keeps rubbing the furniture.
  * base: forward speed and yaw from the action through the measured base response (motion.py); a
    circle of BASE_RADIUS against the layout's piece footprints and the walls: a step that would
    overlap one keeps the base where it was (speed zeroed; the turn still happens).
  * fridge door and drawer: each joint takes its drive target (moved by a held handle in the grasp
    step) at the next step, as physx's stiff drive reaches it; an object standing in the drawer
    rides along.
  * object: held, it follows the ee at its grasp-time offset (the grasp mixin); let go, it lands
    at the next step on the highest surface below it (piece tops, the fridge's floor or shelf, the
    drawer's bottom, else the floor), upright at its yaw; it never moves otherwise (nothing pushes
    it). Its velocity reads 0.
Not modelled: collisions of the arm with the fridge door, the drawer and the object, of the base
with the open door / drawer, and anything being pushed.

reset(seed=int | [B ints], options={"env_idx", "episode_index", "episodes", "reconfigure"}): every
reset sub-env draws a fresh episode (layout and object included) from its seed, as the physx CPU env
does with a seeded reset, with the same episode and object yaw for the same seed (reconfigure=False
keeps the sub-env's layout and object); listed episodes (episode_index) take their own seeds. obs:
{"state" [B, 20], "task_onehot" [B, num_tasks_max]} (the contract form of tasks/api.py), and with
obs_mode="depth" "depth" [B, 1, camera_size, camera_size] float32 metres: the head camera ray-cast
(tasks/kinematic/raycast.py) from the twin's FK poses of head_camera_link and the robot's links and
the scene's door, drawer and object, in ManiSkill's int16 millimetres, through to_contract_obs as
FetchHomeEnv's depth goes (docs/world.md). There is no colour renderer: rgb modes are refused.
"""
from __future__ import annotations

import functools
import math
from typing import Any, Optional, Sequence

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector.utils import batch_space
from mani_skill.utils.structs import Pose

from tasks import episodes, layout
from tasks.catalog import (ACTION_DIM, DEFAULT_BASE_MOTION, DEFAULT_FORCE_RULE, DEFAULT_HANDLE_HOLD,
                           DEFAULT_OPEN_GRASP_RULE, DEFAULT_REST_POSE, DEFAULT_SELF_COLLISION, DEFAULT_TARGET_FRAME,
                           SAME_LIMIT, STATE_DIM)
from tasks.kinematic import geometry
from tasks.kinematic.geometry import BASE_RADIUS
from tasks.kinematic.facade import KinematicAgent, KinematicObject
from tasks.kinematic.fk import ACTIVE_JOINTS, EE_LINK, FetchKinematics, matrix_to_quat
from tasks.kinematic.motion import ARM_TRACK, CONTROL_DT, arm_step as arm_follow, base_step
from tasks.kinematic.primitives import Primitives, SceneGeometry
from tasks.kinematic.raycast import depth_to_camera_mm, render_depth
from tasks.kinematic.robot_proxies import fetch_link_proxies
from tasks.observations import CAMERA
from tasks.objects import CATEGORIES
from tasks.registry import TASK_SPECS
from tasks.world.episode_lists import EpisodeLists
from tasks.world.grasp import SuctionGrasp
from tasks.world.options import check_rules, onehot_per_env, task_force_limits, tasks_per_env
from tasks.world.progress import DISTANCE_FNS, TaskProgress
from tasks.world.robot import HEAD_CAMERA, HEAD_CAMERA_LINK as CAMERA_LINK, HEAD_TILT, REST_POSES, SUCTION_CTRL, TORSO
from tasks.world.scene import LayoutGeometry
from tasks.world.state import StateReads
from tasks.world.state_obs import StateObservation

DEFAULT_ARM_STEP = 0.05  # as tasks.world.env.DEFAULT_ARM_STEP (a test checks they agree)
ARM_BLOCK_FORCE = 1.0e6  # N, the force the arm pressed into a box reports (see the module docstring)
ARM_PRESS_STEPS = 10  # steps in a row the base holds the arm in a box before that is a force event
# collision spheres of the arm: (link, offset along the link's x, radius), on the upper arm, elbow,
# forearm and wrist flex; the gripper assembly (wrist_roll_link onwards, tasks.world.robot.GRIPPER_LINKS)
# has none: it reaches down to objects on a surface and into the fridge and drawer (with a sphere
# on the wrist roll link the Pick oracle's grasp from a counter front was blocked by the counter top)
ARM_SPHERES = (("upperarm_roll_link", 0.0, 0.06), ("elbow_flex_link", 0.0, 0.06), ("forearm_roll_link", 0.1, 0.05),
               ("wrist_flex_link", 0.0, 0.045))
# the gripper's contact spheres (link, offset along its x, radius): where the gripper would enter a
# static box the robot's base gives way, pushed back along the contact's horizontal normal by up to
# GRIPPER_PUSH_MAX per step, as on physx, where the arm's joint drives out-push the base's velocity
# drive (measured: the Pick oracle's grasp at a counter front, FetchPick-v0 eval episode 0, pushes
# the base back ~8-11 mm per step for ~30 steps, with 100-230 N on gripper_link / wrist_roll_link)
GRIPPER_SPHERES = (("wrist_roll_link", 0.0, 0.04), ("gripper_link", -0.05, 0.04))
GRIPPER_PUSH_MAX = 0.01
REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
OBS_MODES = ("state", "state_dict", "depth")  # the twin's; the colour ones need a renderer it lacks
COLOUR_MODES = ("rgb", "rgb+depth", "rgbd", "sensor_data")
IGNORED_KWARGS = ("sim_backend", "render_backend", "render_mode", "sensor_configs")
TORSO_J, HEAD_PAN_J, HEAD_TILT_J = (ACTIVE_JOINTS.index(n) for n in ("torso_lift_joint", "head_pan_joint",
                                                                     "head_tilt_joint"))
FINGERS_J = [ACTIVE_JOINTS.index(n) for n in ("r_gripper_finger_joint", "l_gripper_finger_joint")]


@functools.lru_cache(maxsize=None)
def _layout(seed: int) -> layout.Layout:
    return layout.make_layout(seed)


@functools.lru_cache(maxsize=None)
def _geometry_row(seed: int) -> LayoutGeometry:
    return LayoutGeometry.of([_layout(seed)], "cpu")


@functools.lru_cache(maxsize=None)
def _scene_row(seed: int) -> SceneGeometry:
    """The ray caster's primitives of one layout (CPU; SceneGeometry.put copies them to a batch)."""
    return SceneGeometry.of([_layout(seed)], "cpu")


def _to_device(geom: SceneGeometry, dev: torch.device) -> SceneGeometry:
    """geom with its tensors on dev."""
    def move(v):
        if isinstance(v, torch.Tensor):
            return v.to(dev)
        if isinstance(v, Primitives):
            return Primitives(*(t.to(dev) for t in v.fields()))
        if isinstance(v, tuple):
            return tuple(move(t) for t in v)
        return v

    for k, v in vars(geom).items():
        setattr(geom, k, move(v))
    geom.device = dev
    return geom


def _yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    z = torch.zeros_like(yaw)
    return torch.stack([torch.cos(yaw / 2), z, z, torch.sin(yaw / 2)], -1)


class KinematicHomeEnv(TaskProgress, StateObservation, EpisodeLists, SuctionGrasp, StateReads, gym.Env):
    """The kinematic twin of FetchHomeEnv (see the module docstring)."""

    metadata = {"render_modes": []}
    default_task = "rearrange"
    gpu_sim_enabled = False
    control_mode = SUCTION_CTRL

    def __init__(self, num_envs: int = 1, task_names: Optional[Sequence[str]] = None, split: str = "train",
                 difficulty: str = "all", receptacles: Optional[Sequence[str]] = None,
                 kinds: Optional[Sequence[str]] = None, force_threshold: Any = "auto",
                 skill_force_threshold: Any = SAME_LIMIT,
                 target_frame: str = DEFAULT_TARGET_FRAME,
                 arm_step: float = DEFAULT_ARM_STEP, release_rule: str = "habitat", open_reward: str = "reference",
                 rest_pose: str = DEFAULT_REST_POSE, self_collision: bool = DEFAULT_SELF_COLLISION,
                 open_grasp_rule: str = DEFAULT_OPEN_GRASP_RULE, force_rule: str = DEFAULT_FORCE_RULE,
                 handle_hold: Optional[str] = None, base_motion: str = DEFAULT_BASE_MOTION,
                 num_tasks_max: int = 1, onehot_index: Any = 0, data_dir: Optional[str] = None,
                 obs_mode: str = "state", reward_mode: str = "normalized_dense", control_mode: Optional[str] = None,
                 camera_size: int = 64, device: Any = "cpu", max_episode_steps: Optional[int] = None,
                 arm_track: float = ARM_TRACK, base_radius: float = BASE_RADIUS, **kwargs):
        unknown = sorted(set(kwargs) - set(IGNORED_KWARGS))
        if unknown:
            raise TypeError(f"KinematicHomeEnv: unknown keyword argument(s) {unknown}")
        if obs_mode in COLOUR_MODES:
            raise ValueError(f"the kinematic twin has no colour renderer (its ray caster, tasks/kinematic/raycast.py, "
                             f"gives depth only), so not obs_mode={obs_mode!r}: use obs_mode='depth' or 'state', or a "
                             "physx backend for rgb")
        if obs_mode not in OBS_MODES:
            raise ValueError(f"the kinematic twin takes obs_mode {OBS_MODES}, not {obs_mode!r}")
        if control_mode not in (None, SUCTION_CTRL):
            raise ValueError(f"the kinematic twin runs control_mode {SUCTION_CTRL!r} only, not {control_mode!r}")
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"unknown reward_mode {reward_mode!r}: expected one of {REWARD_MODES}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs={num_envs} must be >= 1")
        episodes.check_split(split)
        episodes.check_difficulty(difficulty)
        # the twin has no contact between the robot's links either way (self_collision is physx's
        # rule), and its base stops short of the static scene either way (base_motion "navmesh" is
        # its rule; under "physical" physx's base presses on furniture, a contact it cannot model)
        handle_hold = DEFAULT_HANDLE_HOLD if handle_hold is None else handle_hold  # the twin runs suction_ctrl
        check_rules(camera_size, target_frame, arm_step, release_rule, open_reward, rest_pose, self_collision,
                    open_grasp_rule, force_rule, handle_hold, base_motion)
        self.num_envs, self.device = int(num_envs), torch.device(device)
        self.obs_mode, self.camera_size = obs_mode, int(camera_size)
        self.target_frame, self.arm_step = target_frame, float(arm_step)
        self.release_rule, self.open_reward, self.reward_mode = release_rule, open_reward, reward_mode
        self.open_grasp_rule, self.force_rule, self.handle_hold = open_grasp_rule, force_rule, handle_hold
        self.base_motion = base_motion
        self.rest_pose = REST_POSES[rest_pose]
        self.arm_track, self.base_radius = float(arm_track), float(base_radius)
        self.max_episode_steps = max_episode_steps
        names = tasks_per_env(task_names, self.default_task, self.num_envs, TASK_SPECS)
        self.unique_specs = [TASK_SPECS[n] for n in dict.fromkeys(names)]
        for spec in self.unique_specs:
            if spec.needs_distractors:
                raise ValueError(f"task {spec.name!r} needs distractor objects, which the kinematic twin does not "
                                 "have: use FetchCategoryPick-v0 / FetchCoordinatePick-v0 on physx")
        self._task_of_env = np.array([[s.name for s in self.unique_specs].index(n) for n in names])
        self._distance_fns = {d: DISTANCE_FNS[d] for s in self.unique_specs for d in s.distances}
        self._onehot_index_list = onehot_per_env(onehot_index, self.num_envs, num_tasks_max)
        self.num_tasks_max = int(num_tasks_max)
        self.split, self.difficulty = split, difficulty
        self._force_limit_of_spec = task_force_limits(force_threshold, skill_force_threshold, split,
                                                      [s.name for s in self.unique_specs])
        all_eps = episodes.load_episodes(split, data_dir)
        self.episodes = {spec.name: spec.filter_episodes(all_eps, difficulty, receptacles, kinds)
                         for spec in self.unique_specs}
        self._index_episodes()
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.action_space = batch_space(self.single_action_space, n=self.num_envs)
        self.observation_space = gym.spaces.Dict({
            "state": gym.spaces.Box(-np.inf, np.inf, (self.num_envs, STATE_DIM), np.float32),
            "task_onehot": gym.spaces.Box(0.0, 1.0, (self.num_envs, self.num_tasks_max), np.float32),
            **({"depth": gym.spaces.Box(0.0, HEAD_CAMERA["far"], (self.num_envs, 1, self.camera_size, self.camera_size),
                                        np.float32)} if obs_mode == "depth" else {})})
        self.kin = FetchKinematics()
        self.agent = KinematicAgent(self, self.kin)
        self.obj = KinematicObject(self)
        self._alloc()

    # ------------------------------------------------------------------------------------------
    # state
    def _alloc(self) -> None:
        B, dev = self.num_envs, self.device
        self._alloc_episode_state()
        first = self.episodes[self.unique_specs[0].name][0]
        self.layouts = [_layout(first["layout"])] * B
        self.categories = [int(first["category"])] * B
        self.scene_t = geometry.SceneTensors.rows(self.layouts, dev)
        g = _geometry_row(first["layout"])
        self.geom = LayoutGeometry(**{k: v.expand(B, *v.shape[1:]).clone().to(dev) for k, v in vars(g).items()})
        lim = self.kin.qlimits().to(dev)[self.arm_idx.cpu()]
        self._arm_lo, self._arm_hi = lim[:, 0], lim[:, 1]
        self._qpos = torch.zeros(B, len(ACTIVE_JOINTS), device=dev)
        self.arm_target = torch.zeros(B, 7, device=dev)
        self._base_vel = torch.zeros(B, 2, device=dev)
        self._fq, self._dq = torch.zeros(B, device=dev), torch.zeros(B, device=dev)
        self._obj_p = torch.zeros(B, 3, device=dev)
        self._obj_q = torch.tensor([[1.0, 0, 0, 0]], device=dev).repeat(B, 1)
        self._obj_v = torch.zeros(B, 3, device=dev)
        self._obj_rest = torch.ones(B, dtype=torch.bool, device=dev)
        self._obj_in_drawer = torch.zeros(B, dtype=torch.bool, device=dev)
        self._half_h = torch.zeros(B, device=dev)
        self._force_now = torch.zeros(B, device=dev)
        self._pressed_steps = torch.zeros(B, dtype=torch.long, device=dev)
        self._elapsed = torch.zeros(B, dtype=torch.long, device=dev)
        self._sphere_links = tuple(dict.fromkeys(s[0] for s in ARM_SPHERES + GRIPPER_SPHERES))
        self._sphere_r = torch.tensor([s[2] for s in ARM_SPHERES], device=dev)
        self._grip_r = torch.tensor([s[2] for s in GRIPPER_SPHERES], device=dev)
        self._main_rng = np.random.RandomState(2022)
        self._ee_p, self._ee_q = torch.zeros(B, 3, device=dev), torch.tensor([[1.0, 0, 0, 0]], device=dev).repeat(B, 1)
        self._was_reset = False
        if self.obs_mode == "depth":  # the scenes' primitives (per layout, cached) and the last depth image
            self.scene_geom = _to_device(_scene_row(first["layout"]).repeat(B), dev)
            self._cat_t = torch.full((B,), int(first["category"]), dtype=torch.long, device=dev)
            self._depth_mm = torch.zeros(B, self.camera_size, self.camera_size, dtype=torch.int16, device=dev)
            self._camera_links = (CAMERA_LINK,) + tuple(fetch_link_proxies())

    def ee_pose(self):
        return Pose.create_from_pq(self._ee_p, self._ee_q)

    def obj_pose(self):
        return Pose.create_from_pq(self._obj_p, self._obj_q)

    @property
    def ee_pos(self) -> torch.Tensor:
        return self._ee_p

    @property
    def robot_qpos(self) -> torch.Tensor:
        return self._qpos

    @property
    def obj_pos(self) -> torch.Tensor:
        return self._obj_p

    @property
    def obj_vel(self) -> torch.Tensor:
        return self._obj_v

    @property
    def fridge_qpos(self) -> torch.Tensor:
        return self._fq

    @property
    def drawer_qpos(self) -> torch.Tensor:
        return self._dq

    @property
    def elapsed_steps(self) -> torch.Tensor:
        return self._elapsed

    # the grasp mixin's writes to the simulator
    def _set_object_pose(self, mask: torch.Tensor, pose: Pose) -> None:
        self._obj_p[mask], self._obj_q[mask] = pose.p, pose.q
        self._obj_rest[mask] = True
        self._obj_in_drawer[mask] = False

    def _shift_arm_target(self, dq: torch.Tensor) -> None:
        """Move the arm's drive targets by dq [B, 7], kept within the joint limits."""
        self.arm_target = torch.maximum(torch.minimum(self.arm_target + dq, self._arm_hi), self._arm_lo)

    def _apply_joint_targets(self, env_idx=None) -> None:
        """Nothing to push: the joints take fridge_target / drawer_target at the next step."""

    def _follow_held_object(self) -> None:
        tgt = self.ee_pose() * self.hold_offset
        m = self.holding_obj[:, None]
        self._obj_p = torch.where(m, tgt.p, self._obj_p)
        self._obj_q = torch.where(m, tgt.q, self._obj_q)
        self._obj_rest = self._obj_rest & ~self.holding_obj  # let go, it falls
        self._obj_in_drawer = self._obj_in_drawer & ~self.holding_obj

    def _contact_force_max(self) -> torch.Tensor:
        return self._force_now

    # ------------------------------------------------------------------------------------------
    # kinematics
    def _fk(self, qpos: torch.Tensor) -> dict:
        return self.kin.link_poses(qpos, (EE_LINK,) + self._sphere_links)

    def _sphere_centres(self, poses: dict, spheres=ARM_SPHERES) -> torch.Tensor:
        out = []
        for link, off, _ in spheres:
            p, R = poses[link]
            out.append(p + R[:, :, 0] * off)
        return torch.stack(out, 1)

    def _set_ee(self, poses: dict) -> None:
        p, R = poses[EE_LINK]
        self._ee_p, self._ee_q = p, matrix_to_quat(R)

    def _physics(self, a: torch.Tensor) -> None:
        """One control step of the robot, the joints and the object (see the module docstring)."""
        q, arm = self._qpos, self.arm_idx
        self._shift_arm_target(a[:, :7] * self.arm_step)
        arm_new = arm_follow(q[:, arm], self.arm_target, self.arm_track)
        disp, vel, yaw = base_step(self._base_vel, a[:, 7], q[:, 2], a[:, 8])
        xy = q[:, 0:2] + disp
        foot = geometry.base_footprints(self.scene_t, self._fq, self._dq)
        base_blocked = geometry.base_hits(xy, self.base_radius, self.scene_t, foot)
        xy = torch.where(base_blocked[:, None], q[:, 0:2], xy)
        vel = torch.where(base_blocked[:, None], torch.zeros_like(vel), vel)
        qn = q.clone()
        qn[:, 0:2], qn[:, 2], qn[:, arm] = xy, yaw, arm_new
        poses = self._fk(qn)
        push = geometry.sphere_push(self._sphere_centres(poses, GRIPPER_SPHERES), self._grip_r, self.scene_t)
        n = push.norm(dim=1, keepdim=True)
        if bool((n > 0).any()):  # the gripper pushes the base back (see GRIPPER_SPHERES)
            push = push * (GRIPPER_PUSH_MAX / n.clamp(min=GRIPPER_PUSH_MAX))
            pushed = qn[:, 0:2] + push
            ok = (n[:, 0] > 0) & ~geometry.base_hits(pushed, self.base_radius, self.scene_t, foot)
            qn[:, 0:2] = torch.where(ok[:, None], pushed, qn[:, 0:2])
            vel = torch.where(ok[:, None], push / CONTROL_DT, vel)
            poses = self._fk(qn)
        hit = geometry.spheres_hit(self._sphere_centres(poses), self._sphere_r, self.scene_t)
        still = torch.zeros_like(hit)
        if bool(hit.any()):
            qn[:, arm] = torch.where(hit[:, None], q[:, arm], arm_new)
            poses = self._fk(qn)
            still = hit & geometry.spheres_hit(self._sphere_centres(poses), self._sphere_r, self.scene_t)
            if bool(still.any()):  # the base carried the arm into a box: the base stays too
                qn[:, 0:3] = torch.where(still[:, None], q[:, 0:3], qn[:, 0:3])
                vel = torch.where(still[:, None], torch.zeros_like(vel), vel)
                poses = self._fk(qn)
        self._pressed_steps = torch.where(still, self._pressed_steps + 1, 0)
        self._force_now = torch.where(self._pressed_steps >= ARM_PRESS_STEPS, ARM_BLOCK_FORCE, 0.0)
        self._qpos, self._base_vel = qn, vel
        self._set_ee(poses)
        # the joints reach their drive targets; the drawer carries what stands in it
        d_old = self._dq
        self._fq, self._dq = self.fridge_target.clone(), self.drawer_target.clone()
        ride = self._obj_in_drawer & ~self.holding_obj
        shift = torch.cat([self.scene_t.drawer_axis * (self._dq - d_old)[:, None], torch.zeros_like(d_old)[:, None]], 1)
        self._obj_p = torch.where(ride[:, None], self._obj_p + shift, self._obj_p)
        self._drop_released()
        self._invalidate()

    def _drop_released(self) -> None:
        """Objects let go (not held, not at rest) land on the surface below them, upright."""
        fall = ~self.holding_obj & ~self._obj_rest
        if not bool(fall.any()):
            return
        p, qo = self._obj_p, self._obj_q
        w, x, y, z = qo.unbind(-1)
        yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        top = geometry.surface_below(p, p[:, 2] - self._half_h, self._dq, self.scene_t)
        landed = torch.cat([p[:, 0:2], (top + self._half_h)[:, None]], 1)
        self._obj_p = torch.where(fall[:, None], landed, p)
        self._obj_q = torch.where(fall[:, None], _yaw_quat(yaw), qo)
        self._obj_in_drawer = torch.where(fall, geometry.in_drawer(self._obj_p, self._dq, self.scene_t),
                                          self._obj_in_drawer)
        self._obj_rest = self._obj_rest | fall

    # ------------------------------------------------------------------------------------------
    # gym API
    def step(self, action):
        if not self._was_reset:
            raise RuntimeError("KinematicHomeEnv.step before reset(): call reset() first")
        a = torch.as_tensor(np.asarray(action) if not isinstance(action, torch.Tensor) else action,
                            dtype=torch.float32, device=self.device)
        if a.ndim == 1:
            a = a[None].expand(self.num_envs, -1)
        if tuple(a.shape) != (self.num_envs, ACTION_DIM):
            raise ValueError(f"action must be [{self.num_envs}, {ACTION_DIM}] (7 arm, base forward, base yaw, grip), "
                             f"got shape {tuple(a.shape)}")
        a = a.clamp(-1.0, 1.0)
        self._physics(a)
        self._update_grasp(a[:, 9])
        self._obj_rest = self._obj_rest & ~self.release_event  # let go: it lands at the next step
        self._update_progress()
        self._elapsed += 1
        info = self.get_info()
        obs = self.get_obs(info)
        reward = self.get_reward(obs, a, info)
        terminated = info["success"] | info["fail"]
        truncated = torch.zeros_like(terminated) if self.max_episode_steps is None \
            else self._elapsed >= int(self.max_episode_steps)
        return obs, reward, terminated, truncated, info

    def get_info(self) -> dict:
        info = dict(elapsed_steps=self._elapsed.clone())
        info.update(self.evaluate())
        return info

    def get_obs(self, info: Optional[dict] = None, rows: Optional[torch.Tensor] = None) -> dict:
        """The contract observation; with obs_mode "depth" the head camera's depth is rendered anew
        for the sub-envs `rows` (long indices; None: all), the others keep their last image."""
        extra = self._get_obs_extra(info or {})
        if self.obs_mode != "depth":
            return self.contract_obs(extra)
        self._render_depth(rows)
        return self.contract_obs({"extra": extra, "sensor_data": {CAMERA: {"depth": self._depth_mm[..., None]}}})

    def _render_depth(self, rows: Optional[torch.Tensor] = None) -> None:
        """Ray-cast the head camera of the sub-envs rows (None: all) into self._depth_mm (int16 mm, as
        ManiSkill's depth texture): the scene at its current door angle, drawer position and object
        pose, the robot's link proxies and the camera at their forward-kinematics poses."""
        poses = self.kin.link_poses(self._qpos if rows is None else self._qpos[rows], self._camera_links)
        raw = {k: torch.cat([p, matrix_to_quat(R)], 1) for k, (p, R) in poses.items()}
        obj = torch.cat([self._obj_p, self._obj_q], 1)
        prims = self.scene_geom.primitives(self._fq, self._dq, obj, self._cat_t)
        if rows is not None:
            prims = prims.rows(rows)
        cam = raw.pop(CAMERA_LINK)
        size = self.camera_size
        depth = render_depth(prims, cam[:, :3], cam[:, 3:], size, size, HEAD_CAMERA["fov"], HEAD_CAMERA["near"],
                             HEAD_CAMERA["far"], robot_link_poses=raw, quantize=False)
        if rows is None:
            self._depth_mm = depth_to_camera_mm(depth)
        else:
            self._depth_mm[rows] = depth_to_camera_mm(depth)

    def get_reward(self, obs, action, info) -> torch.Tensor:
        if self.reward_mode == "normalized_dense":
            return self.compute_normalized_dense_reward(obs, action, info)
        if self.reward_mode == "dense":
            return self.compute_dense_reward(obs, action, info)
        if self.reward_mode == "sparse":
            return self.compute_sparse_reward(obs, action, info)
        return torch.zeros(self.num_envs, device=self.device)

    def _seeds(self, seed, idx: list) -> list:
        """One episode seed per reset sub-env, as ManiSkill derives them (an int seeds sub-env 0,
        the others from a RandomState of it; a list gives one per sub-env; None draws them)."""
        B = self.num_envs
        if seed is None:
            return [int(self._main_rng.randint(2**31)) for _ in idx]
        if isinstance(seed, (int, np.integer)):
            seed = [int(seed)] + (np.random.RandomState(int(seed)).randint(2**31, size=B - 1).tolist() if B > 1 else [])
        seed = [int(s) for s in seed]
        if len(seed) == B:
            return [seed[i] for i in idx]
        if len(seed) == len(idx):
            return seed
        raise ValueError(f"reset(seed=...) takes an int or {B} seeds (one per sub-env), got {len(seed)}")

    def reset(self, seed=None, options: Optional[dict] = None):
        options = dict(options) if options else {}
        B = self.num_envs
        env_idx = options.get("env_idx")
        idx = list(range(B)) if env_idx is None else [int(i) for i in torch.as_tensor(env_idx).reshape(-1).tolist()]
        if isinstance(seed, (int, np.integer)):
            self._main_rng = np.random.RandomState(int(seed))
        seeds = self._seeds(seed, idx)
        if "episode_index" in options and "episodes" in options:
            raise ValueError("options take 'episodes' or 'episode_index', not both")
        if "episode_index" in options:
            listed = self._indexed_episodes(options["episode_index"])
            eps = [listed[i] for i in idx]
            seeds = [self._listed_episode_seed(i, e) for i, e in zip(idx, eps)]
        elif "episodes" in options:
            forced = options["episodes"]
            if len(forced) != B:
                raise ValueError(f"options['episodes'] needs {B} episodes, got {len(forced)}")
            eps = [forced[i] for i in idx]
        else:
            keep = options.get("reconfigure") is False and self._was_reset
            eps = [self._choose_episode(i, np.random.RandomState(s), *((self.layouts[i].seed, self.categories[i])
                                                                        if keep else ()))
                   for i, s in zip(idx, seeds)]
        yaws = [np.random.RandomState(s).uniform(0.0, 2 * math.pi) for s in seeds]
        self._initialize_episode(idx, eps, yaws)
        self._was_reset = True
        info = self.get_info()
        info["reconfigure"] = True
        rows = None if env_idx is None else torch.tensor(idx, dtype=torch.long, device=self.device)
        return self.get_obs(info, rows), info

    def _initialize_episode(self, idx: list, eps: list, yaws: list) -> None:
        """The start state of the sub-envs idx, as FetchHomeEnv._initialize_episode sets it."""
        dev = self.device
        lays = [_layout(ep["layout"]) for ep in eps]
        eps = [self._with_rest_spawn(ep, lay) for ep, lay in zip(eps, lays)]
        for i, ep, lay in zip(idx, eps, lays):
            self.layouts[i], self.categories[i], self.current_episodes[i] = lay, int(ep["category"]), ep
            self.scene_t.put(i, lay)
            if self.obs_mode == "depth":
                if self.scene_geom.layouts[i].seed != lay.seed:  # only a changed layout's primitives
                    self.scene_geom.put(i, _scene_row(lay.seed))
                self._cat_t[i] = int(ep["category"])
            for k, v in vars(_geometry_row(lay.seed)).items():
                getattr(self.geom, k)[i] = v[0].to(dev)
        env_idx = torch.tensor(idx, dtype=torch.long, device=dev)
        with torch.device(dev):
            spawn = torch.tensor([e["spawn"] for e in eps], dtype=torch.float32)
            qpos = torch.zeros(len(idx), len(ACTIVE_JOINTS))
            qpos[:, 0:3] = spawn
            qpos[:, self.arm_idx] = torch.tensor(self.rest_pose.arm, dtype=torch.float32)
            qpos[:, TORSO_J], qpos[:, HEAD_PAN_J], qpos[:, HEAD_TILT_J] = TORSO, 0.0, HEAD_TILT
            qpos[:, FINGERS_J] = 0.05
            self._qpos[env_idx] = qpos
            self.arm_target[env_idx] = torch.tensor(self.rest_pose.arm, dtype=torch.float32)
            self._base_vel[env_idx] = 0.0
            fq = torch.tensor([e["fridge_qpos"] for e in eps], dtype=torch.float32)
            dq = torch.tensor([e["drawer_qpos"] for e in eps], dtype=torch.float32)
            self._fq[env_idx], self._dq[env_idx] = fq, dq
            self.fridge_target[env_idx], self.drawer_target[env_idx] = fq, dq
            obj_p = torch.tensor([self._object_start(i, e) for i, e in zip(idx, eps)], dtype=torch.float32)
            self._obj_p[env_idx] = obj_p
            self._obj_q[env_idx] = _yaw_quat(torch.tensor(yaws, dtype=torch.float32))
            self._obj_rest[env_idx] = False  # it settles onto its surface in the first step
            self._obj_in_drawer[env_idx] = torch.tensor([e["obj_receptacle"] == "cabinet" for e in eps])
            self._half_h[env_idx] = torch.tensor([CATEGORIES[self.categories[i]].half_height for i in idx])
            goal = torch.tensor([self._goal_world(i, e) for i, e in zip(idx, eps)], dtype=torch.float32)
            self.obj_start[env_idx], self.goal_pos[env_idx], self.base_start[env_idx] = obj_p, goal, spawn
            self._force_now[env_idx] = 0.0
            self._pressed_steps[env_idx] = 0
            self._elapsed[env_idx] = 0
            self._set_ee(self._fk(self._qpos))
            self._reset_episode_flags(env_idx, idx, eps)
        self._invalidate()
        self._start_episode_progress(env_idx)

    def close(self) -> None:
        pass
