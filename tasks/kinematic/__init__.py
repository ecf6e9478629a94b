"""The world's kinematic twin: FetchHomeEnv's world (tasks/world/) as a batched torch env without a
physics engine (docs/world.md, "The kinematic twin").

Modules: env (KinematicHomeEnv: state, step, reset; the world's mixins reused), fk (Fetch's forward
kinematics from ManiSkill's URDF, and a pinocchio-like model for the oracle), motion (the base and
arm responses fitted to physx_cpu), geometry (the layouts' boxes, footprints and surfaces as tensors,
and the collision queries), facade (the SAPIEN-shaped handles the scripted oracle reads), vector
(make_multitask_env's sim_backend="kinematic": VectorTaskEnv over the twin), primitives (the
scene's shapes as batched tensors for rendering), raycast (depth images by ray casting),
robot_proxies (box / cylinder stand-ins for the Fetch's links in those images).
"""
