"""Names of every environment this package registers (kept import-light for config validation)."""

MAIN_TASK_IDS = ("FetchRearrange-v0", "FetchCategoryPick-v0")
AUX_TASK_IDS = (
    "FetchPick-v0",
    "FetchPlace-v0",
    "FetchOpenFridge-v0",
    "FetchOpenCabinet-v0",
    "FetchPickFromFridge-v0",
    "FetchCoordinatePick-v0",
)
TASK_IDS = MAIN_TASK_IDS + AUX_TASK_IDS
# Tasks whose episodes come in easy (receptacle open at the start) and hard (closed) kinds; the
# others ignore the difficulty and are evaluated on one episode list.
# Every world env id with its horizon (ManiSkill's max_episode_steps), the one place it is stated:
# tasks.registration registers these ids, in any process (see there).
MAX_EPISODE_STEPS = {
    "FetchRearrange-v0": 1500, "FetchHome-v0": 1500, "FetchPick-v0": 700, "FetchPlace-v0": 700,
    "FetchOpenFridge-v0": 600, "FetchOpenCabinet-v0": 600, "FetchPickFromFridge-v0": 700,
    "FetchCategoryPick-v0": 700, "FetchCoordinatePick-v0": 700,
}
MULTITASK_ENV_ID = "FetchMultiTask-v0"  # the batched multi-task env (tasks/multitask/)
EASY_HARD_TASK_IDS = ("FetchRearrange-v0",)
# Tasks whose target is named by its category (shape, size and colour): only a colour camera shows it.
RGB_ONLY_TASK_IDS = ("FetchCategoryPick-v0",)
