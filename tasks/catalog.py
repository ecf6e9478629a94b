"""The world's facts that other code reads without building it: env ids, their tasks and horizons,
and the names and sizes of the contract (tasks/api.py). The standard library only: config
validation and interpreter start-up read it."""

# env id -> (task spec name, horizon in control steps, the env class that hosts it). The host
# "category" is the Category Pick env (distractors, target one-hot); "home" the plain world.
WORLD_ENVS = {
    "FetchRearrange-v0": ("rearrange", 1500, "home"),
    "FetchPick-v0": ("pick", 700, "home"),
    "FetchPlace-v0": ("place", 700, "home"),
    "FetchOpenFridge-v0": ("open_fridge", 600, "home"),
    "FetchOpenCabinet-v0": ("open_cabinet", 600, "home"),
    "FetchPickFromFridge-v0": ("pick_from_fridge", 700, "home"),
    "FetchCategoryPick-v0": ("category_pick", 700, "category"),
    "FetchCoordinatePick-v0": ("coordinate_pick", 700, "category"),
}
MIX_ENV_ID = "FetchHome-v0"  # the world with any task mix (task_names=[...])
MULTITASK_ENV_ID = "FetchMultiTask-v0"  # the batched multi-task env (tasks/multitask/)

MAIN_TASK_IDS = ("FetchRearrange-v0", "FetchCategoryPick-v0")
AUX_TASK_IDS = tuple(i for i in WORLD_ENVS if i not in MAIN_TASK_IDS)
TASK_IDS = MAIN_TASK_IDS + AUX_TASK_IDS
TASK_OF_ENV = {env_id: task for env_id, (task, _, _) in WORLD_ENVS.items()}
TASK_OF_ENV[MIX_ENV_ID] = "rearrange"  # its task without task_names
MAIN_TASKS = tuple(TASK_OF_ENV[e] for e in MAIN_TASK_IDS)  # the main tasks' spec names; the rest are skills
TASK_HORIZONS = {task: steps for task, steps, _ in WORLD_ENVS.values()}  # spec name -> horizon
# Every world env id with its horizon (ManiSkill's max_episode_steps); tasks.registration registers them.
MAX_EPISODE_STEPS = {env_id: steps for env_id, (_, steps, _) in WORLD_ENVS.items()}
MAX_EPISODE_STEPS = {"FetchRearrange-v0": MAX_EPISODE_STEPS.pop("FetchRearrange-v0"),
                     MIX_ENV_ID: TASK_HORIZONS["rearrange"], **MAX_EPISODE_STEPS}
# Tasks whose episodes come in easy (receptacle open at the start) and hard (closed) kinds; the
# others ignore the difficulty and are evaluated on one episode list.
EASY_HARD_TASK_IDS = ("FetchRearrange-v0",)
# Tasks whose target is named by its category (shape, size and colour): only a colour camera shows it.
RGB_ONLY_TASK_IDS = ("FetchCategoryPick-v0",)

# Episodes
SPLITS = ("train", "eval")
DIFFICULTIES = ("easy", "hard", "all")
EASY_KINDS = ("plain", "open_cabinet", "open_fridge")
HARD_KINDS = ("closed_fridge", "closed_cabinet")
KINDS = EASY_KINDS + HARD_KINDS
RECEPTACLE_IDS = {"open": 0, "fridge": 1, "cabinet": 2}  # where an episode's object starts

# The contract's observation and action
STATE_DIM = 20  # obs["state"]: tasks/api.py lists its parts
ACTION_DIM = 10  # 7 arm joint deltas, base forward velocity, base yaw rate, grip
CAMERA_MODES = ("depth", "rgb", "rgb+depth", "rgbd", "sensor_data")  # the world's modes with its head camera
WORLD_OBS_MODES = ("state", "state_dict", "none") + CAMERA_MODES  # what FetchHomeEnv takes
CONTRACT_OBS_MODES = ("state", "depth", "rgb", "rgbd")  # what the learner may ask the batched env for
# The batched env's backends (tasks/multitask/): a physx_cpu worker pool, one physx_cuda batch, or the
# kinematic twin (tasks/kinematic/: state and ray-cast depth, no colour renderer)
SIM_BACKENDS = ("physx_cpu", "physx_cuda", "kinematic")
NO_COLOUR_BACKENDS = ("kinematic",)

# The world's rules (FetchHomeEnv kwargs)
# Frame of the ee->object-start and ee->goal vectors: the end-effector now (Habitat's object-start
# and goal sensors), the robot's base at the episode start, or its base now.
TARGET_FRAMES = ("ee", "start", "base")
# The default: base learns Pick faster than ee in this world (docs/fidelity.md, row 2).
DEFAULT_TARGET_FRAME = "base"
# "habitat": the object's release is ignored where the task says so (pick tasks: once held; place
# and rearrange: unless the object is within the success distance of its goal), as Habitat's
# rearrangement tasks do; "free": any grip <= 0 releases. Handles are released by grip <= 0 always.
RELEASE_RULES = ("habitat", "free")
# The Open tasks' reward: "reference" adds, as the setup the paper's numbers came from, 10 x the
# per-step decrease of |joint - open threshold| until the receptacle has been opened and ends an
# episode on a wrong grasp (penalty 5; which grasp is wrong: OPEN_GRASP_RULES); "paper" is the
# appendix's formula alone.
OPEN_REWARDS = ("reference", "paper")
# The arm's rest pose (tasks.world.robot.REST_POSES): "tucked" over the base (ours), or "forward",
# ahead at counter height (the resting position of the setup the paper's numbers came from).
REST_POSE_NAMES = ("tucked", "forward")
DEFAULT_REST_POSE = "forward"
# Whether the robot's links collide with each other in physx. The setup the paper's numbers came
# from loads the Fetch without self-collision (habitat-sim's URDF import flags are 0) and counts
# only contacts with other objects toward its force limit; ManiSkill's Fetch collides with itself.
DEFAULT_SELF_COLLISION = False
# Which grasps an Open task counts as wrong (an ending, penalty 5 under open_reward "reference"),
# and what its success asks of the gripper. "first_grasp", as the setup the paper's numbers came
# from: only the episode's first grasp, if it is not the task's handle; success needs the gripper
# empty. "any_grasp" (ours until 2026-12-24): every step holding the object or the other
# receptacle's handle; success whatever the gripper holds.
OPEN_GRASP_RULES = ("first_grasp", "any_grasp")
DEFAULT_OPEN_GRASP_RULE = "first_grasp"
# What the force limit (training only) is compared with. "accumulated", as the setup the paper's
# numbers came from (habitat-lab's RobotForce / ForceTerminate): the episode's sum of the rises of
# the robot's largest contact force, each rise of more than FORCE_RISE_MIN counted from the last
# counted level (a fall lowers that level), so repeated bumps add up. "instant" (ours): the step's
# largest robot-link contact force (the default until 2026-12-25).
FORCE_RULES = ("accumulated", "instant")
DEFAULT_FORCE_RULE = "accumulated"
FORCE_RISE_MIN = 20.0  # N: habitat-lab's RobotForce min_force
# What a held fridge or drawer handle does to the arm (tasks/world/grasp.py): "constraint" (the
# setup the paper's numbers came from holds the handle with a point-to-point constraint on the ee:
# here the arm's drive targets are pulled each step toward putting the ee back on the handle; the
# default since 2026-12-25, with the world's suction_ctrl arm) or "free" (ours before: the door turns
# with the ee's bearing about the hinge, the drawer with its motion along the slide, and the ee may
# move off the handle until the grip breaks; the default with Fetch's own control modes).
HANDLE_HOLDS = ("free", "constraint")
DEFAULT_HANDLE_HOLD = "constraint"
# How the base meets the static scene (tasks/world/base_motion.py): "navmesh" (the setup the
# paper's numbers came from moves the base through the navmesh's step filter, so it never reaches
# the static furniture: here a control step that would take the base's footprint circle into a
# piece's footprint or a wall does not move the base; the default since 2026-12-25) or "physical"
# (ours before: physx drives the base, which presses on the furniture and walls it runs into, and
# those contacts count toward the force limit).
BASE_MOTIONS = ("physical", "navmesh")
DEFAULT_BASE_MOTION = "navmesh"
# The training force limit per task kind, as in the setup the paper's numbers came from (its
# ForceTerminate max_accum_force): a main task (MAIN_TASKS) and a skill (every other task).
DEFAULT_FORCE_LIMITS = {"main": 30000.0, "skill": 10000.0}  # N
SAME_LIMIT = "same"  # a skill limit that is whatever the main tasks' limit is (the envs' default)


def force_kind(task: str) -> str:
    """"main" or "skill": which force limit the task (a spec name) trains under."""
    return "main" if task in MAIN_TASKS else "skill"
