"""The checks of FetchHomeEnv's keyword arguments: each bad value raises one error that names it
and the accepted ones."""
from __future__ import annotations

import torch

from tasks.catalog import (BASE_MOTIONS, DEFAULT_FORCE_LIMITS, FORCE_RULES, HANDLE_HOLDS, OPEN_GRASP_RULES,
                           OPEN_REWARDS, RELEASE_RULES, REST_POSE_NAMES, SAME_LIMIT, TARGET_FRAMES, WORLD_OBS_MODES,
                           force_kind)
from tasks.world.robot import CONTROL_MODES, MAX_ARM_STEP, REFUSED_FETCH_MODES, SUCTION_CTRL

# ManiSkill's BaseEnv keyword arguments the world passes through
MANISKILL_KWARGS = {"render_mode", "shader_dir", "enable_shadow", "sensor_configs", "human_render_camera_configs",
                    "viewer_camera_configs", "robot_init_qpos_noise", "sim_config", "reward_mode", "sim_backend",
                    "render_backend", "parallel_in_single_scene", "enhanced_determinism"}


def check_maniskill_kwargs(owner: str, kwargs: dict) -> None:
    """Refuses unknown kwargs; without CUDA, defaults the renderer to SAPIEN's CPU one (in place)."""
    unknown = sorted(set(kwargs) - MANISKILL_KWARGS)
    if unknown:
        raise TypeError(f"{owner}: unknown keyword argument(s) {unknown}")
    if "render_backend" not in kwargs and not torch.cuda.is_available():
        # ManiSkill's default asks for a CUDA renderer and warns once per env when it falls back
        kwargs["render_backend"] = "sapien_cpu"


def check_modes(obs_mode: str | None, control_mode: str | None) -> str:
    """The control mode to run (suction_ctrl when None), after checking both modes."""
    if obs_mode is not None and obs_mode not in WORLD_OBS_MODES:
        raise ValueError(f"unknown obs_mode {obs_mode!r}: expected one of {WORLD_OBS_MODES}")
    control_mode = SUCTION_CTRL if control_mode is None else control_mode
    if control_mode not in CONTROL_MODES:
        why = f"this world cannot run it: {REFUSED_FETCH_MODES[control_mode]}" \
            if control_mode in REFUSED_FETCH_MODES else "unknown"
        raise ValueError(f"control_mode {control_mode!r} ({why}): expected one of {CONTROL_MODES}")
    return control_mode


def check_rules(camera_size, target_frame, arm_step, release_rule, open_reward, rest_pose, self_collision,
                open_grasp_rule, force_rule, handle_hold, base_motion) -> None:
    if not isinstance(camera_size, int) or camera_size < 8:
        raise ValueError(f"camera_size must be an int >= 8, got {camera_size!r}")
    if target_frame not in TARGET_FRAMES:
        raise ValueError(f"unknown target_frame {target_frame!r}: expected one of {TARGET_FRAMES}")
    if isinstance(arm_step, bool) or not isinstance(arm_step, (int, float)) or not 0 < arm_step <= MAX_ARM_STEP:
        raise ValueError(f"arm_step must be a number in (0, {MAX_ARM_STEP}] rad, got {arm_step!r}")
    if release_rule not in RELEASE_RULES:
        raise ValueError(f"unknown release_rule {release_rule!r}: expected one of {RELEASE_RULES}")
    if open_reward not in OPEN_REWARDS:
        raise ValueError(f"unknown open_reward {open_reward!r}: expected one of {OPEN_REWARDS}")
    if rest_pose not in REST_POSE_NAMES:
        raise ValueError(f"unknown rest_pose {rest_pose!r}: expected one of {REST_POSE_NAMES}")
    if not isinstance(self_collision, bool):
        raise ValueError(f"self_collision must be True or False, got {self_collision!r}")
    if open_grasp_rule not in OPEN_GRASP_RULES:
        raise ValueError(f"unknown open_grasp_rule {open_grasp_rule!r}: expected one of {OPEN_GRASP_RULES}")
    if force_rule not in FORCE_RULES:
        raise ValueError(f"unknown force_rule {force_rule!r}: expected one of {FORCE_RULES}")
    if handle_hold not in HANDLE_HOLDS:
        raise ValueError(f"unknown handle_hold {handle_hold!r}: expected one of {HANDLE_HOLDS}")
    if base_motion not in BASE_MOTIONS:
        raise ValueError(f"unknown base_motion {base_motion!r}: expected one of {BASE_MOTIONS}")


def tasks_per_env(task_names, default: str, num_envs: int, known) -> list:
    """One task name per sub-scene from task_names (one per sub-scene or one for all; None: default)."""
    names = list(task_names) if task_names is not None else [default]
    if len(names) not in (1, num_envs):
        raise ValueError(f"task_names has {len(names)} entries; give 1 or num_envs={num_envs}")
    names = names * num_envs if len(names) == 1 else names
    for n in names:
        if n not in known:
            raise ValueError(f"unknown task {n!r}: expected one of {sorted(known)}")
    return names


def onehot_per_env(onehot_index, num_envs: int, num_tasks_max: int) -> list:
    if isinstance(onehot_index, int):
        onehot_index = [onehot_index] * num_envs
    onehot_index = list(onehot_index)
    if len(onehot_index) != num_envs or any(not (0 <= i < num_tasks_max) for i in onehot_index):
        raise ValueError(f"onehot_index must be num_envs={num_envs} ints in [0, num_tasks_max={num_tasks_max})")
    return onehot_index


def _checked_limit(name: str, value, accepted: str):
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0):
        raise ValueError(f"{name} must be a positive number, {accepted}, got {value!r}")
    return None if value is None else float(value)


def force_limits(force_threshold, skill_force_threshold, split: str) -> dict:
    """{"main": N or None, "skill": N or None}: the contact force limit of each task kind
    (tasks.catalog.force_kind). force_threshold is the main tasks'; skill_force_threshold the skills',
    or SAME_LIMIT for force_threshold's. "auto" is the reference's limit of the kind
    (DEFAULT_FORCE_LIMITS) on the train split and none on eval; None is no limit."""
    def resolve(name: str, value, kind: str, accepted: str):
        if isinstance(value, str) and value == "auto":
            value = DEFAULT_FORCE_LIMITS[kind] if split == "train" else None
        return _checked_limit(name, value, accepted)

    limits = {"main": resolve("force_threshold", force_threshold, "main", "None or 'auto'")}
    same = isinstance(skill_force_threshold, str) and skill_force_threshold == SAME_LIMIT
    limits["skill"] = resolve("skill_force_threshold", force_threshold if same else skill_force_threshold, "skill",
                              f"None, 'auto' or {SAME_LIMIT!r}")
    return limits


def task_force_limits(force_threshold, skill_force_threshold, split: str, task_names) -> list:
    """The force limit (N or None) of each task spec name, that of its kind (force_limits)."""
    limits = force_limits(force_threshold, skill_force_threshold, split)
    return [limits[force_kind(name)] for name in task_names]
