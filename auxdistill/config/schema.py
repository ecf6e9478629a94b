"""Typed config schemas. Every default lives here exactly once; YAML files in conf/ only state
what differs from these defaults (Hydra merges them onto the schema, so a typo in a key or a
wrongly typed value fails at composition with a message naming it)."""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, replace
from typing import List, Optional

from omegaconf import MISSING

from tasks.catalog import CONTRACT_OBS_MODES as OBS_MODES  # noqa: F401  (the world's facts, stated there)
from tasks.catalog import (BASE_MOTIONS, DEFAULT_BASE_MOTION, DEFAULT_FORCE_LIMITS,  # noqa: F401
                           DEFAULT_FORCE_RULE, DEFAULT_HANDLE_HOLD, DEFAULT_OPEN_GRASP_RULE, DEFAULT_REST_POSE,
                           DEFAULT_SELF_COLLISION, DEFAULT_TARGET_FRAME, DIFFICULTIES, FORCE_RULES, HANDLE_HOLDS,
                           OPEN_GRASP_RULES, OPEN_REWARDS, RELEASE_RULES, REST_POSE_NAMES, SPLITS)
from tasks.catalog import TARGET_FRAMES  # noqa: F401
from tasks.catalog import EASY_KINDS as EASY_EPISODE_KINDS
from tasks.catalog import HARD_KINDS as HARD_EPISODE_KINDS
from tasks.catalog import RECEPTACLE_IDS
from tasks.catalog import NO_COLOUR_BACKENDS, SIM_BACKENDS  # noqa: F401

RECEPTACLES = tuple(RECEPTACLE_IDS)
EPISODE_KINDS = EASY_EPISODE_KINDS + HARD_EPISODE_KINDS
DEPTH_STORAGE = ("int16_mm", "float32")
KL_REDUCTIONS = ("sum", "mean")
METHODS = ("auxdistill", "no_distill", "monolithic", "rl_curriculum")


@dataclass
class RelevanceRule:
    """Preconditions under which an aux task is relevant to a main-task step (paper table
    "tab:aux-skills"). A step is relevant when each plan-state field is in the listed values."""

    receptacle: List[str] = field(default_factory=lambda: list(RECEPTACLES))
    picked: List[bool] = field(default_factory=lambda: [False, True])
    opened: List[bool] = field(default_factory=lambda: [False, True])


@dataclass
class AuxTaskSpec:
    name: str = MISSING  # short name used in logs and tables, e.g. "pick"
    env_id: str = MISSING  # registered ManiSkill env id, e.g. "FetchPick-v0"
    relevant_when: RelevanceRule = field(default_factory=RelevanceRule)


@dataclass
class TaskConfig:
    """The main task."""

    name: str = "rearrange"
    env_id: str = "FetchRearrange-v0"
    split: str = "train"
    difficulty: str = "all"
    # Restrict the episode distribution to these object receptacles...
    receptacles: List[str] = field(default_factory=lambda: list(RECEPTACLES))
    # ...and to these episode kinds (Table 2: every easy kind and closed_fridge): plain (an open
    # surface), open_cabinet / open_fridge (easy: the receptacle starts open), closed_fridge /
    # closed_cabinet (hard).
    kinds: List[str] = field(default_factory=lambda: list(EPISODE_KINDS))
    # Easy : hard episodes of an evaluation over both difficulties (Table 1: 100 : 200, its All
    # column pools them; Tables 2 and 4 average easy and hard equally, hence 1 : 1 there).
    eval_easy_hard: List[int] = field(default_factory=lambda: [1, 2])
    # Width of the task one-hot: the maximum number of tasks, as in the paper.
    max_tasks: int = 8


@dataclass
class AuxConfig:
    """The set of auxiliary tasks trained beside the main task and distilled from."""

    name: str = "none"
    tasks: List[AuxTaskSpec] = field(default_factory=list)


@dataclass
class MethodConfig:
    name: str = "auxdistill"
    distill_coef: float = 0.1  # lambda in the paper's Eq. 1
    # The KL over the action: "mean" over the 10 action dimensions (the public reference's
    # normalisation, the one the paper's lambda values (0.1; Table 4's 0.01 .. 1.0) were chosen in)
    # or "sum" (the full diagonal-Gaussian KL, Eq. 1 as written: a lambda acts 10x as strongly).
    distill_kl_reduction: str = "mean"
    train_aux_tasks: bool = True  # False: monolithic RL, every env on the main task
    # RL Curriculum: fraction of the step budget spent on the aux tasks alone before the main
    # task is trained alone under a new task id with a restarted lr schedule. 0 disables it.
    curriculum_aux_fraction: float = 0.0


@dataclass
class PolicyConfig:
    visual_encoder: str = "resnet_small"  # resnet_small | resnet18 | resnet50 (skipped in state mode)
    visual_base_width: int = 16
    visual_feature_dim: int = 256
    hidden_size: int = 128
    num_layers: int = 2
    critic_hidden: int = 128
    init_log_std: float = -0.5
    prev_action_embed: int = 32  # width of the previous action's embedding, where obs.prev_action


@dataclass
class PPOConfig:
    rollout_steps: int = 128
    epochs: int = 2
    num_minibatches: int = 2
    # Env sequences per forward/backward pass: a minibatch of more envs is run in parts whose
    # gradients add up to the minibatch's (the same update; memory bounded by the part). None: one pass.
    micro_batch_envs: Optional[int] = None
    # How the rollout keeps depth: "int16_mm" (half of float32's bytes; lossless for ManiSkill's
    # int16-millimetre cameras, refused for depth that is not whole mm) or "float32".
    depth_storage: str = "int16_mm"
    clip: float = 0.2
    value_coef: float = 0.5
    entropy_coef: float = 0.001
    gamma_main: float = 0.999
    gamma_aux: float = 0.99
    gae_lambda: float = 0.95
    lr: float = 3e-4
    # The linear lr decay reaches 0 after this multiple of the run's env steps (of the longest
    # stage's, for the RL Curriculum): 1.0 ends the run at 0; the paper's Category Pick decays over
    # 200M steps while training 140M (sweeps/table3_category_pick.yaml), so it ends at 0.3 x lr.
    lr_decay_horizon: float = 1.0
    max_grad_norm: float = 0.2
    normalize_advantage: bool = True
    clip_value_loss: bool = True
    popart_beta: float = 3e-4


@dataclass
class SimConfig:
    backend: str = "physx_cpu"
    num_workers: int = 2  # CPU worker processes hosting physx_cpu instances
    device: str = "cpu"  # torch device of the learner
    # Contact force limits (N, training only; None disables) under world.force_rule, per task kind
    # as in the setup the paper's numbers came from (docs/fidelity.md row 10): force_threshold for
    # the main tasks (Rearrange, Category Pick), skill_force_threshold for the skills (Pick, Place,
    # Open Fridge, Open Cabinet, Pick from Fridge, Coordinate Pick).
    force_threshold: Optional[float] = DEFAULT_FORCE_LIMITS["main"]
    skill_force_threshold: Optional[float] = DEFAULT_FORCE_LIMITS["skill"]
    # Replace every catalog env id by its toy twin (auxdistill/envs/toy.py): fast tests, smoke
    # runs without ManiSkill. The real ids still go through validation unchanged.
    toy_env: bool = False
    # Updates between rebuilds of every sub-scene (new layouts and objects; the episodes in progress
    # are cut, bootstrapped like a truncation). A physx_cuda batch builds its scenes once, and each
    # sub-scene can only draw episodes of its built layout and object (one or two for Open and
    # Pick from Fridge); physx_cpu workers draw a new scene every episode anyway. 0: never.
    rebuild_every: int = 0
    # Where the policy trains when that is not `backend` (None: in `backend`). Galactic's protocol:
    # train_backend=kinematic trains on the kinematic twin while every evaluation (during training,
    # at the end, auxdistill-eval's default) runs in `backend`, the physics world.
    train_backend: Optional[str] = None

    def for_training(self) -> "SimConfig":
        """The sim the training envs are built with."""
        return self if self.train_backend is None else replace(self, backend=self.train_backend)


@dataclass
class ObsConfig:
    mode: str = "state"
    camera_size: int = 64
    # Frame of the ee->object-start and ee->goal vectors in the state: "base" (the robot's base now;
    # it learns Pick faster than "ee" here, docs/fidelity.md row 2), "ee" (the end-effector now, as
    # Habitat's sensors in the setup the paper's numbers came from) or "start" (the robot's base at
    # the episode start). The toy env has none.
    target_frame: str = DEFAULT_TARGET_FRAME
    # Feed the previous action (clipped, zero at an episode's first step) to the policy's LSTM
    # through a linear embedding of policy.prev_action_embed units, as the setup the paper's numbers
    # came from does (docs/fidelity.md row 7a; auxdistill/envs/prev_action.py).
    prev_action: bool = False


@dataclass
class WorldConfig:
    """Rules of the home world where it departs from ManiSkill's defaults (docs/fidelity.md). The
    toy env has none of them."""

    # Arm joint step per control step at action 1 (rad; at most 0.1). The targets are clamped to
    # the joint limits.
    arm_step: float = 0.05
    # "habitat": pick tasks keep a held object whatever the grip, place and rearrange release it
    # only within the success distance of its goal; "free": any grip <= 0 releases it.
    release_rule: str = "habitat"
    # Open Fridge / Open Cabinet reward: "reference" adds the joint-progress shaping and ends an
    # episode on a wrong grasp (penalty 5); "paper" is the appendix's formula alone.
    open_reward: str = "reference"
    # The arm's rest pose: "tucked" over the base, or "forward", ahead at counter height (the
    # resting position of the setup the paper's numbers came from; docs/fidelity.md row 4).
    rest_pose: str = DEFAULT_REST_POSE
    # Whether the robot's links collide with each other in physx (false: the setup the paper's
    # numbers came from; docs/fidelity.md row 8). The kinematic twin never models it.
    self_collision: bool = DEFAULT_SELF_COLLISION
    # Which grasps end an Open task as wrong, and whether its success needs the gripper empty:
    # "first_grasp" (the setup the paper's numbers came from: only the episode's first grasp, where
    # it is not the task's handle; success with nothing held) or "any_grasp" (ours until
    # 2026-12-24: any step holding the object or the other handle; success whatever is held).
    open_grasp_rule: str = DEFAULT_OPEN_GRASP_RULE
    # What the force limits (sim.force_threshold, sim.skill_force_threshold) are compared with
    # while training: "accumulated" (the setup the paper's numbers came from: the episode's sum of
    # rises of the robot's largest contact force, each over 20 N; docs/fidelity.md row 10) or
    # "instant" (ours until 2026-12-25: the step's largest robot-link contact force).
    force_rule: str = DEFAULT_FORCE_RULE
    # What a held fridge or drawer handle does to the arm: "constraint" (the default since
    # 2026-12-25: as the point-to-point hold constraint of the setup the paper's numbers came from,
    # the arm's targets are pulled to keep the ee on the handle) or "free" (ours before: the ee may
    # move off the handle until the grip breaks; docs/fidelity.md row 11).
    handle_hold: str = DEFAULT_HANDLE_HOLD
    # How the base meets the static scene: "navmesh" (the default since 2026-12-25: as the navmesh
    # step filter of the setup the paper's numbers came from, a step that would take the base into
    # the static scene does not happen; the twin's base always stops so) or "physical" (ours
    # before: physx's base presses on the furniture and walls it runs into, and those contacts
    # count toward the force limit; docs/fidelity.md row 12).
    base_motion: str = DEFAULT_BASE_MOTION


# The world's rules before world.* existed (state v2 and older checkpoints were trained in it).
LEGACY_WORLD = WorldConfig(arm_step=0.1, release_rule="free", open_reward="paper", rest_pose="tucked",
                           self_collision=True, open_grasp_rule="any_grasp",
                           force_rule="instant", handle_hold="free", base_motion="physical")
# The rules added after world.* itself: a stored config whose world lacks one ran LEGACY_WORLD's value.
LATER_WORLD_RULES = ("rest_pose", "self_collision", "open_grasp_rule", "force_rule", "handle_hold", "base_motion")


def with_trained_world(config: dict) -> dict:
    """A stored training config (a plain dict) with the world it was trained in filled in:
    LEGACY_WORLD where it has no world.*, LEGACY_WORLD's value of each rule it predates, and where
    it predates sim.skill_force_threshold, its one limit for every task (sim.force_threshold)."""
    config = copy.deepcopy(config)
    legacy = asdict(LEGACY_WORLD)
    if "world" not in config:
        config["world"] = legacy
    for key in LATER_WORLD_RULES:
        config["world"].setdefault(key, legacy[key])
    sim = config.get("sim")
    if isinstance(sim, dict) and "force_threshold" in sim:
        sim.setdefault("skill_force_threshold", sim["force_threshold"])
    return config


@dataclass
class ScaleConfig:
    name: str = "cpu"
    total_steps: int = 200_000  # env steps over all tasks (aux-task steps count)
    envs_per_task: int = 2  # M sub-environments for each trained task, M * (N + 1) in all
    eval_episodes: int = 20
    eval_every: int = 0  # updates between evaluations; 0 evaluates only at the end
    checkpoint_every: int = 10  # updates between checkpoints
    eval_envs: int = 2  # parallel sub-envs used by evaluation
    eval_record_episodes: int = 2  # evaluation episodes written to the rerun recording


@dataclass
class TrainConfig:
    task: TaskConfig = field(default_factory=TaskConfig)
    aux: AuxConfig = field(default_factory=AuxConfig)
    method: MethodConfig = field(default_factory=MethodConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    obs: ObsConfig = field(default_factory=ObsConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    seed: int = 0
    # Grouping keys for results/: the sweep a run belongs to and its variant within the sweep.
    sweep: str = "default"
    variant: str = "${method.name}"
    record_rerun: bool = True
    # "auto": resume from <run dir>/checkpoints/last.pt when it exists; "never"; or a checkpoint
    # file / run directory to resume from.
    resume: str = "auto"
    progress_bar: bool = True


@dataclass
class EvalConfig:
    """auxdistill-eval checkpoint=... split=... difficulty=... episodes=N"""

    checkpoint: str = MISSING  # a checkpoint file or a run directory (uses checkpoints/last.pt)
    split: str = "eval"
    difficulty: str = "all"
    # None: the run's scale.eval_episodes / scale.eval_envs, i.e. the evaluation the run wrote at
    # its end (the episode lists are fixed, so it is reproduced exactly)
    episodes: Optional[int] = None
    envs: Optional[int] = None  # parallel sub-envs
    seed: int = 12345
    out: Optional[str] = None  # eval.json path; default: the eval.json of the checkpoint's run directory
    toy_env: Optional[bool] = None  # None: as in the training config
    # both | stochastic (actions sampled, the noise seeded from the episode: the paper's protocol,
    # the tables' default) | deterministic (the action mean); all go into one eval.json
    protocol: str = "both"
    # The transfer protocol: evaluate in another world backend than the run trained in (e.g. a
    # policy trained on the kinematic twin, sim=kinematic, on physx_cpu: Galactic's protocol).
    # None: the run's own. Results then go to <run dir>/eval_<backend>.json unless out= says.
    sim_backend: Optional[str] = None
    num_workers: Optional[int] = None  # physx_cpu worker processes; None: the run's sim.num_workers
