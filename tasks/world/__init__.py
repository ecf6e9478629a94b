"""The Fetch home-rearrangement world: FetchHomeEnv (ManiSkill3 BaseEnv), hosting one task spec per
sub-scene. docs/world.md describes the scene, the robot and its control modes, the suction grasp,
episodes, kwargs, observations and info.

Modules: env (construction, scene loading, resets), actions (the action), grasp (the suction grasp
and the handle drives), progress (the step's events, the world-state record and the specs'
evaluation of it), state_obs (the observation), episode_lists (the fixed episode lists), scene
(the bodies), shapes (the bodies' box shapes, for scene and the kinematic twin), state (batched
state reads), robot (the fetch_suction agent and its controllers).
"""
from tasks.catalog import CAMERA_MODES, STATE_DIM, TARGET_FRAMES, WORLD_OBS_MODES as OBS_MODES
from tasks.world.env import CONTROL_FREQ, SIM_FREQ, FetchHomeEnv
from tasks.world.grasp import GRASP_DIST, HANDLE_BREAK_DIST
from tasks.world.robot import ARM_REST, BASE_YAW_SCALE, EE_REST_BASE, HEAD_TILT, TORSO, SuctionFetch
from tasks.world.state import DRAWER_OPEN_THRESHOLD, FRIDGE_OPEN_THRESHOLD

__all__ = ["ARM_REST", "BASE_YAW_SCALE", "CAMERA_MODES", "CONTROL_FREQ", "DRAWER_OPEN_THRESHOLD", "EE_REST_BASE",
           "FRIDGE_OPEN_THRESHOLD", "FetchHomeEnv", "GRASP_DIST", "HANDLE_BREAK_DIST", "HEAD_TILT", "OBS_MODES",
           "SIM_FREQ", "STATE_DIM", "SuctionFetch", "TARGET_FRAMES", "TORSO"]
