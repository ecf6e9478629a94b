"""The Fetch home-rearrangement world: FetchHomeEnv (ManiSkill3 BaseEnv), hosting one task per sub-scene.

Modules: env (FetchHomeEnv), scene (the bodies, from primitives), grasp (the suction grasp and the
handle drives), state (batched state reads), robot (the fetch_suction agent and its fixed pose).

Scene (per sub-scene, built from primitives; see tasks/layout.py): walls, counter, table, side table,
two obstacles, a cabinet carcass and a fridge carcass as ONE static actor; a fridge articulation
(fixed root + hinged door with a handle), a cabinet articulation (fixed root + sliding drawer with a
handle), one target object (category from tasks/objects.py), a goal marker (visual only, hidden
from the robot's camera) and ManiSkill's Fetch. Every sub-scene has this same topology; sub-scenes
differ by poses and sizes (each sub-scene's actors are built with set_scene_idxs and merged, as
ManiSkill's own scene builders do), so physx_cuda batched views work. The fridge and drawer joints
carry a stiff PD drive whose target is latched, so they never move on their own (settled); holding
a handle moves the drive target.

Robot and action (`control_mode`): the default, `suction_ctrl`, is the paper's 10-D action in
[-1, 1]: 7 arm joint deltas (x `arm_step` rad, default 0.05, on a target-accumulating PD controller
whose target is clamped to the joint limits, so the arm neither sags nor winds up), base forward
velocity (x 1 m/s), base yaw rate (x 1.5 rad/s), grip (> 0 grips). It is expanded to the 13-D
`suction_ctrl` controller of the `fetch_suction` agent (torso and head held at their start targets,
the fingers open).
ManiSkill's Fetch modes also run (all but two, below; tasks.world.robot.FETCH_MODES), with Fetch's own
controllers, ranges and action layout [arm | gripper | head pan, head tilt, torso | base forward,
base yaw], as on stock Fetch envs (`arm_step` and the clamp are suction_ctrl's only):
  pd_joint_delta_pos, pd_joint_target_delta_pos, pd_joint_delta_pos_stiff_body: 13-D, arm 7 joint
      deltas (x 0.1 rad; the target variant accumulates its target; stiff_body takes head/torso as
      absolute positions, unnormalised);
  pd_joint_pos: 13-D, arm 7 absolute joint positions (rad, unnormalised, bounded by the joint limits);
  pd_joint_vel: 13-D, arm 7 joint velocities (x 1 rad/s);  pd_joint_delta_pos_vel: 20-D, arm 7 joint
      deltas (x 0.1 rad) + 7 joint velocities;
  pd_ee_delta_pos / pd_ee_target_delta_pos: 9-D, arm = ee position delta (x 0.1 m, in the arm's root
      frame); pd_ee_delta_pose / pd_ee_target_delta_pose: 12-D, ee position delta (x 0.1 m) + rotation
      delta (x 0.1 rad).
  In all of them the gripper dimension is Fetch's finger target (1 open, -1 closed) and also drives
  the suction grasp: below 0 (the fingers closing) grips, >= 0 releases, by the same rules as
  suction_ctrl's grip. Head and torso are Fetch's body deltas (x 0.1 rad / m per step; the torso
  stays within its 0..0.386 m range): they move, and the head camera moves with the head; every
  episode still starts at TORSO / HEAD_TILT, and the ee's rest point (EE_REST_BASE, measured at
  TORSO) stays fixed in the base frame, so a raised torso moves the ee away from it. Base: forward
  velocity (x 1 m/s) and yaw rate (x 3.14 rad/s), Fetch's ranges. The observation is the same in
  every mode (below).
  Fetch's other two modes are refused, as they fail on stock Fetch too (mani-skill 3.0.1):
  pd_ee_delta_pose_align (its frame raises in ManiSkill's controller) and pd_joint_pos_vel (its
  normalised positions span Fetch's infinite roll-joint limits: NaN targets). An unknown or refused
  mode raises one line naming the accepted ones.

Suction grasp: see tasks/world/grasp.py. In short, grip > 0 attaches the ee to the object or a
handle within GRASP_DIST (0.15 m), never to an object enclosed behind a closed door or drawer; a
held object follows the ee, a held handle drives its joint.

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

kwargs (besides ManiSkill's num_envs, obs_mode, control_mode (see above), reward_mode,
render_mode, sim_backend, reconfiguration_freq, sensor_configs, ...): task_names, split ("train" |
"eval"), difficulty ("easy" | "hard" | "all"), receptacles (subset of the object receptacles, or
None), kinds (subset of the episode kinds of tasks.episodes.KINDS, or None), camera_size (head
camera resolution, default 64), force_threshold (newtons; "auto" = 30 kN on the train split and
none on eval, as in the paper; None disables), target_frame ("ee" | "start" | "base", the frame of
the target vectors in the state, see Observations), arm_step (suction_ctrl's rad per control step at arm action 1,
default 0.05, at most 0.1; the arm's joint targets are clamped to the joint limits), release_rule
("habitat": pick tasks keep a held object, place / rearrange release it only within 0.15 m of the
goal; "free": any grip <= 0 releases), open_reward ("reference" | "paper", the Open tasks' reward;
tasks/aux_tasks.py), num_tasks_max (one-hot
width), onehot_index (int or one per sub-scene), data_dir (episode cache root). Unknown kwargs, an
unknown split / difficulty / task / obs_mode raise one clear error naming the problem.

Observations (`obs_mode` "state" or a camera mode "depth" / "rgb" / "rgb+depth" / "rgbd"): the
agent part is empty; `extra` holds "state" [B, 20] (ee->object-start 3, ee->goal 3, holding 1,
ee->rest 3, arm joints 7, base egomotion 3 -- the two target vectors (targets fixed at episode
start) expressed in the current ee frame (default, Habitat's sensors), or with target_frame="start"
in the robot's start frame, with "base" in its current base frame;
holding (state[:, 6]) is 1 while the ee grasps anything, the object or the fridge / drawer handle
(SuctionGrasp.holding_anything; the paper's holding sensor), unlike info holding / plan_holding,
which are the object only; ee->rest in the current base frame, egomotion (dx, dy, dyaw) of the base
in its start frame) and
"task_onehot" [B, num_tasks_max]. With a camera mode the head depth/RGB camera (camera_size^2) is
in sensor_data["fetch_head"].
`tasks.observations.to_contract_obs(raw_obs)` (also `env.contract_obs(raw_obs)`) maps any of these
raw observations to the learner's contract keys (tasks/api.py).

info (every step and at reset; tensors [B]): success, fail, picked, opened, placed, holding,
plan_receptacle (0 open, 1 fridge, 2 cabinet: where the object started), plan_picked (sticky),
plan_opened (sticky; True when the receptacle started open), plan_holding, plan_stage, ee_at_rest
(the end-effector within the rest tolerance), receptacle_open (the object's receptacle open now, not
sticky; True for open surfaces; with ee_at_rest and holding, the skills' success), task_id,
stage_steps, force (max contact force on the robot, when a force threshold is set), and why a
failing step fails: released (the object dropped), fail_force (the force limit), wrong_pick (a grip
at what the task must not grip).
"""
from tasks.world.env import (CAMERA_MODES, CONTROL_FREQ, OBS_MODES, SIM_FREQ, STATE_DIM, TARGET_FRAMES,
                             FetchHomeEnv)
from tasks.world.grasp import GRASP_DIST, HANDLE_BREAK_DIST
from tasks.world.robot import ARM_REST, BASE_YAW_SCALE, EE_REST_BASE, HEAD_TILT, TORSO, SuctionFetch
from tasks.world.state import DRAWER_OPEN_THRESHOLD, FRIDGE_OPEN_THRESHOLD

__all__ = ["ARM_REST", "BASE_YAW_SCALE", "CAMERA_MODES", "CONTROL_FREQ", "DRAWER_OPEN_THRESHOLD", "EE_REST_BASE",
           "FRIDGE_OPEN_THRESHOLD", "FetchHomeEnv", "GRASP_DIST", "HANDLE_BREAK_DIST", "HEAD_TILT", "OBS_MODES",
           "SIM_FREQ", "STATE_DIM", "SuctionFetch", "TARGET_FRAMES", "TORSO"]
