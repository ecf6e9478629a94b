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
EASY_HARD_TASK_IDS = ("FetchRearrange-v0",)
# Tasks whose target is named by its category (shape, size and colour): only a colour camera shows it.
RGB_ONLY_TASK_IDS = ("FetchCategoryPick-v0",)
