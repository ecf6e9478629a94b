"""One validation step for cross-field rules; afterwards the config is read-only.

Errors are raised as ConfigError with one line naming the bad key and value; entry points print
that line and exit with status 2 (no traceback)."""
from __future__ import annotations

import dataclasses
import re
import typing

from omegaconf import DictConfig, ListConfig, OmegaConf

from auxdistill.config import schema


class ConfigError(ValueError):
    """A config value is invalid. The message is one readable line."""


def _check_choice(key: str, value, choices) -> None:
    if value not in choices:
        raise ConfigError(f"{key}={value!r} is not one of {', '.join(map(str, choices))}")


def total_envs(cfg: DictConfig) -> int:
    """All sub-environments: M per task of the main + aux set, as in the paper. Monolithic RL puts
    all of them on the main task (same compute); the RL Curriculum's first stage uses M per aux
    task."""
    return cfg.scale.envs_per_task * (1 + len(cfg.aux.tasks))


def _check_known_keys(node, schema_type, path: str = "") -> None:
    """Every key is a field of the schema dataclass (Hydra's `+key=value` adds keys that the
    schema would otherwise silently carry and ignore)."""
    hints = typing.get_type_hints(schema_type)
    for key in node.keys():
        full = f"{path}{key}"
        if key not in hints:
            raise ConfigError(f"{full} is not a config key (known under {path.rstrip('.') or 'the root'}: "
                              f"{', '.join(sorted(hints))})")
        child = _dataclass_in(hints[key])
        value = node[key]
        if child is not None and isinstance(value, DictConfig):
            _check_known_keys(value, child, f"{full}.")
        elif child is not None and isinstance(value, ListConfig):
            for i, item in enumerate(value):
                if isinstance(item, DictConfig):
                    _check_known_keys(item, child, f"{full}[{i}].")


def _dataclass_in(tp):
    """The dataclass a field holds (directly, in a list or as Optional), or None."""
    if typing.get_origin(tp) in (list, typing.Union):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        tp = args[0] if len(args) == 1 else None
    return tp if dataclasses.is_dataclass(tp) else None


def _at_least(key: str, value, low, what: str = "") -> None:
    if value < low:
        raise ConfigError(f"{key}={value} must be >= {low}{what}")


def check_task_difficulty(key: str, env_id: str, difficulty: str) -> None:
    """ConfigError for difficulty easy / hard on a task without easy and hard episodes."""
    from tasks.catalog import EASY_HARD_TASK_IDS

    if difficulty != "all" and env_id not in EASY_HARD_TASK_IDS:
        raise ConfigError(f"{key}={difficulty}: {env_id} has no easy and hard episodes "
                          f"(only {', '.join(EASY_HARD_TASK_IDS)}); use {key}=all")


def validate(cfg: DictConfig, known_env_ids: tuple[str, ...] | None = None) -> DictConfig:
    """Checks cross-field rules and freezes cfg. known_env_ids defaults to the tasks catalog."""
    from tasks.catalog import EASY_HARD_TASK_IDS, RGB_ONLY_TASK_IDS, TASK_IDS

    if known_env_ids is None:
        known_env_ids = TASK_IDS

    _check_known_keys(cfg, schema.TrainConfig)
    _check_choice("method.name", cfg.method.name, schema.METHODS)
    if cfg.method.distill_coef < 0:
        raise ConfigError(f"method.distill_coef={cfg.method.distill_coef} must be >= 0 (lambda)")
    _check_choice("method.distill_kl_reduction", cfg.method.distill_kl_reduction, schema.KL_REDUCTIONS)
    if cfg.method.name != "auxdistill" and cfg.method.distill_coef != 0:
        raise ConfigError(f"method={cfg.method.name} does not distil: method.distill_coef must be 0 "
                          f"(got {cfg.method.distill_coef}); lambda applies to method=auxdistill")
    if not 0.0 <= cfg.method.curriculum_aux_fraction < 1.0:
        raise ConfigError(
            f"method.curriculum_aux_fraction={cfg.method.curriculum_aux_fraction} must be in [0, 1)"
        )
    # The knobs that make a method what its name says (a run trains what its table row claims).
    if (cfg.method.curriculum_aux_fraction > 0) != (cfg.method.name == "rl_curriculum"):
        raise ConfigError(f"method.curriculum_aux_fraction={cfg.method.curriculum_aux_fraction} with "
                          f"method={cfg.method.name}: only rl_curriculum (and it always) trains a curriculum")
    if (not cfg.method.train_aux_tasks) != (cfg.method.name == "monolithic"):
        raise ConfigError(f"method.train_aux_tasks={cfg.method.train_aux_tasks} with method={cfg.method.name}: "
                          f"only monolithic (and it always) leaves the aux tasks untrained")
    _check_choice("task.env_id", cfg.task.env_id, known_env_ids)
    _check_choice("task.split", cfg.task.split, schema.SPLITS)
    _check_choice("task.difficulty", cfg.task.difficulty, schema.DIFFICULTIES)
    check_task_difficulty("task.difficulty", cfg.task.env_id, cfg.task.difficulty)
    ratio = list(cfg.task.eval_easy_hard)
    if len(ratio) != 2 or min(ratio) < 1:
        raise ConfigError(f"task.eval_easy_hard={ratio} must be two integers >= 1 (easy : hard episodes)")
    if not cfg.task.receptacles:
        raise ConfigError("task.receptacles is empty: name at least one of open, fridge, cabinet")
    for r in cfg.task.receptacles:
        _check_choice("task.receptacles", r, schema.RECEPTACLES)
    if not cfg.task.kinds:
        raise ConfigError(f"task.kinds is empty: name at least one of {', '.join(schema.EPISODE_KINDS)}")
    for k in cfg.task.kinds:
        _check_choice("task.kinds", k, schema.EPISODE_KINDS)
    if cfg.task.env_id in EASY_HARD_TASK_IDS:  # each difficulty trained or evaluated needs a kind
        needed = {"easy": schema.EASY_EPISODE_KINDS, "hard": schema.HARD_EPISODE_KINDS}
        for d, kinds in needed.items():
            if cfg.task.difficulty in ("all", d) and not set(kinds) & set(cfg.task.kinds):
                raise ConfigError(f"task.kinds={list(cfg.task.kinds)} holds no {d} kind ({', '.join(kinds)}), "
                                  f"but task.difficulty={cfg.task.difficulty} trains or evaluates {d} episodes")

    names = [t.name for t in cfg.aux.tasks]
    if len(set(names)) != len(names):
        raise ConfigError(f"aux.tasks has duplicate names: {names}")
    for i, t in enumerate(cfg.aux.tasks):
        _check_choice(f"aux.tasks[{i}].env_id (aux task {t.name!r})", t.env_id, known_env_ids)
        if t.env_id == cfg.task.env_id:
            raise ConfigError(f"aux task {t.name!r} uses the main task's env {t.env_id}")
        for r in t.relevant_when.receptacle:
            _check_choice(f"aux.tasks[{i}].relevant_when.receptacle", r, schema.RECEPTACLES)
    if cfg.method.name in ("auxdistill", "no_distill", "rl_curriculum") and not cfg.aux.tasks:
        raise ConfigError(f"method={cfg.method.name} needs aux tasks, but aux={cfg.aux.name} is empty")
    needed_ids = 1 + len(cfg.aux.tasks) + (1 if cfg.method.curriculum_aux_fraction > 0 else 0)
    if cfg.task.max_tasks < needed_ids:
        raise ConfigError(
            f"task.max_tasks={cfg.task.max_tasks} is smaller than the {needed_ids} task ids needed"
        )

    if cfg.scale.envs_per_task < 1:
        raise ConfigError(f"scale.envs_per_task={cfg.scale.envs_per_task} must be >= 1")
    num_envs = total_envs(cfg)
    if num_envs % cfg.ppo.num_minibatches:
        raise ConfigError(
            f"{num_envs} envs ({cfg.scale.envs_per_task} per task) are not divisible by "
            f"ppo.num_minibatches={cfg.ppo.num_minibatches} (minibatches split whole envs)"
        )
    if cfg.ppo.micro_batch_envs is not None and cfg.ppo.micro_batch_envs < 1:
        raise ConfigError(f"ppo.micro_batch_envs={cfg.ppo.micro_batch_envs} must be >= 1 (or null: one pass)")
    if cfg.scale.total_steps < 1:
        raise ConfigError(f"scale.total_steps={cfg.scale.total_steps} must be >= 1")
    for key in ("rollout_steps", "epochs", "num_minibatches"):
        if getattr(cfg.ppo, key) < 1:
            raise ConfigError(f"ppo.{key}={getattr(cfg.ppo, key)} must be >= 1")
    for key in ("gamma_main", "gamma_aux", "gae_lambda"):
        if not 0.0 <= getattr(cfg.ppo, key) <= 1.0:
            raise ConfigError(f"ppo.{key}={getattr(cfg.ppo, key)} must be in [0, 1]")
    if cfg.ppo.lr <= 0:
        raise ConfigError(f"ppo.lr={cfg.ppo.lr} must be > 0")
    if cfg.ppo.lr_decay_horizon < 1.0:
        raise ConfigError(f"ppo.lr_decay_horizon={cfg.ppo.lr_decay_horizon} must be >= 1 (below 1 the rate "
                          f"would reach 0 before the run ends)")
    _check_choice("obs.mode", cfg.obs.mode, schema.OBS_MODES)
    _check_choice("obs.target_frame", cfg.obs.target_frame, schema.TARGET_FRAMES)
    if not 0.0 < cfg.world.arm_step <= 0.1:
        raise ConfigError(f"world.arm_step={cfg.world.arm_step} must be in (0, 0.1] rad")
    _check_choice("world.release_rule", cfg.world.release_rule, schema.RELEASE_RULES)
    _check_choice("world.open_reward", cfg.world.open_reward, schema.OPEN_REWARDS)
    _check_choice("world.rest_pose", cfg.world.rest_pose, schema.REST_POSE_NAMES)
    _check_choice("world.open_grasp_rule", cfg.world.open_grasp_rule, schema.OPEN_GRASP_RULES)
    _check_choice("world.force_rule", cfg.world.force_rule, schema.FORCE_RULES)
    _check_choice("world.handle_hold", cfg.world.handle_hold, schema.HANDLE_HOLDS)
    _check_choice("world.base_motion", cfg.world.base_motion, schema.BASE_MOTIONS)
    _check_choice("ppo.depth_storage", cfg.ppo.depth_storage, schema.DEPTH_STORAGE)
    if cfg.task.env_id in RGB_ONLY_TASK_IDS and cfg.obs.mode not in ("rgb", "rgbd"):
        raise ConfigError(f"task.env_id={cfg.task.env_id} names its target by category (colour, shape, "
                          f"size), which obs.mode={cfg.obs.mode!r} cannot show: use obs=rgb")
    if cfg.obs.camera_size < 16:
        raise ConfigError(f"obs.camera_size={cfg.obs.camera_size} must be >= 16")
    for key in ("backend", "train_backend"):
        backend = getattr(cfg.sim, key)
        if backend is None:  # train_backend unset: training runs in sim.backend
            continue
        _check_choice(f"sim.{key}", backend, schema.SIM_BACKENDS)
        if backend in schema.NO_COLOUR_BACKENDS and cfg.obs.mode in ("rgb", "rgbd") and not cfg.sim.toy_env:
            raise ConfigError(f"sim.{key}={backend} has no colour renderer (its ray caster gives depth only), "
                              f"so not obs.mode={cfg.obs.mode!r}: use obs=depth or obs=state, or sim=cpu / sim=gpu for rgb")
    if cfg.sim.num_workers < 1:
        raise ConfigError(f"sim.num_workers={cfg.sim.num_workers} must be >= 1")
    if not re.fullmatch(r"cpu|cuda(:\d+)?", str(cfg.sim.device)):
        raise ConfigError(f"sim.device={cfg.sim.device!r} is not cpu, cuda or cuda:<k>")
    for key in ("force_threshold", "skill_force_threshold"):
        limit = getattr(cfg.sim, key)
        if limit is not None and not limit > 0:
            raise ConfigError(f"sim.{key}={limit} must be > 0 N, or null for no limit")
    _at_least("sim.rebuild_every", cfg.sim.rebuild_every, 0, " (0: never)")
    _check_choice("policy.visual_encoder", cfg.policy.visual_encoder,
                  ("resnet_small", "resnet18", "resnet50"))
    for key in ("num_layers", "hidden_size", "critic_hidden", "visual_base_width", "visual_feature_dim",
                "prev_action_embed"):
        _at_least(f"policy.{key}", getattr(cfg.policy, key), 1)
    if cfg.ppo.clip <= 0:
        raise ConfigError(f"ppo.clip={cfg.ppo.clip} must be > 0")
    if not 0 < cfg.ppo.popart_beta <= 1:
        raise ConfigError(f"ppo.popart_beta={cfg.ppo.popart_beta} must be in (0, 1] (the statistics' step size)")
    if cfg.ppo.max_grad_norm <= 0:
        raise ConfigError(f"ppo.max_grad_norm={cfg.ppo.max_grad_norm} must be > 0")
    for key in ("value_coef", "entropy_coef"):
        _at_least(f"ppo.{key}", getattr(cfg.ppo, key), 0)
    for key in ("checkpoint_every", "eval_envs", "eval_episodes"):
        _at_least(f"scale.{key}", getattr(cfg.scale, key), 1)
    for key in ("eval_every", "eval_record_episodes"):
        _at_least(f"scale.{key}", getattr(cfg.scale, key), 0, " (0: off)" if key == "eval_every" else "")

    OmegaConf.set_readonly(cfg, True)
    return cfg
