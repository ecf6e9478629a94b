"""What the policy diagnostics (closest_approach.py, episode_endings.py) share: the checks of their
common options, and the checkpoint of a state policy with its training config. A bad option or a
checkpoint they cannot run exits with one line and status 2; a missing or unreadable checkpoint
prints one line and gives None (the script returns 2)."""
from __future__ import annotations

import sys
from typing import NoReturn, Optional, Tuple


def usage_exit(prog: str, problem: str) -> NoReturn:
    from auxdistill.cli import usage_error

    sys.exit(usage_error(prog, problem))


def check_run_options(prog: str, split: str, episodes: int) -> None:
    if split not in ("train", "eval"):
        usage_exit(prog, f"--split must be train or eval, got {split!r}")
    if episodes < 1:
        usage_exit(prog, f"--episodes must be >= 1, got {episodes}")


def load_state_checkpoint(prog: str, path: str) -> Optional[Tuple[dict, object]]:
    """(checkpoint, its TrainConfig) of a checkpoint file, a policy export or a run directory."""
    from auxdistill.checkpoint import POLICY_KEYS, CheckpointError, load_checkpoint, resolve_checkpoint
    from auxdistill.evaluate import train_config_of

    try:
        ck = load_checkpoint(resolve_checkpoint(path), required=POLICY_KEYS)  # no optimizer state needed
    except CheckpointError as exc:
        print(f"checkpoint error: {exc}", file=sys.stderr)
        return None
    cfg = train_config_of(ck)
    if cfg.obs.mode != "state":
        usage_exit(prog, f"the checkpoint was trained on obs.mode={cfg.obs.mode!r}; this script runs state only")
    return ck, cfg
