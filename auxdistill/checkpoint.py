"""Atomic checkpoints (write to a temp file in the same folder, then rename) and loading with a
clear error for a missing, truncated or foreign file; a policy export (what evaluation needs, without
the optimizer and the rollout in progress) small enough to keep in git:

    python -m auxdistill.checkpoint RUN_DIR_OR_CHECKPOINT OUT.pt
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from omegaconf import MISSING

from auxdistill.rundir import RunDir, write_atomic

FORMAT = "auxdistill-checkpoint-v1"
REQUIRED = ("format", "model", "optimizer", "update", "env_steps", "config")
# What evaluation reads (auxdistill-eval, M3 skills): a training checkpoint or a policy export.
POLICY_KEYS = ("format", "model", "env_steps", "config", "eval_onehot", "action_dim")
# A data-parallel rank's own part (rank > 0: RNGs, rollout in progress, episode windows).
RANK_STATE_KEYS = ("format", "update", "stage", "algo_rng", "runner")


class CheckpointError(RuntimeError):
    """The checkpoint cannot be used. The message says which file and why."""


def state_version_change(ckpt: dict, path) -> str | None:
    """What differs between the state observations `ckpt`'s policy was trained on and this
    code's (tasks.api.STATE_VERSION), or None; a checkpoint without the key predates it (v1)."""
    from tasks.api import STATE_VERSION, STATE_VERSIONS

    saved = int(ckpt.get("state_version", 1))
    if saved == STATE_VERSION:
        return None
    return (f"checkpoint {path} was trained on state observations v{saved} "
            f"({STATE_VERSIONS.get(saved, 'unknown')}); this code's are v{STATE_VERSION} "
            f"({STATE_VERSIONS[STATE_VERSION]})")


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    return write_atomic(path, lambda tmp: torch.save({"format": FORMAT, **payload}, tmp), fsync=True)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or a run directory holding checkpoints/last.pt."""
    p = RunDir.checkpoint_of(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p} does not exist")
    return p


def load_checkpoint(path: str | Path, map_location="cpu", required=REQUIRED) -> dict:
    p = resolve_checkpoint(path)
    try:
        data = torch.load(p, map_location=map_location, weights_only=False)
    except Exception as exc:  # truncated zip, pickling garbage, ...
        reason = (str(exc).strip().splitlines() or [""])[0][:80]
        raise CheckpointError(f"checkpoint {p} is corrupt or unreadable ({type(exc).__name__}: {reason}); "
                              f"remove it to start over, or resume from another") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {p} is not an {FORMAT} file")
    missing = [k for k in required if k not in data]
    if missing:
        raise CheckpointError(f"checkpoint {p} lacks {missing}")
    return data


def export_policy(src: str | Path, dst: str | Path) -> Path:
    """The policy part of checkpoint `src` (a file or a run directory) written to `dst`."""
    ckpt = load_checkpoint(src, required=POLICY_KEYS)
    keep = POLICY_KEYS + ("popart", "state_version", "task_names", "world_size", "update")
    return save_checkpoint(dst, {k: ckpt[k] for k in keep if k in ckpt and k != "format"})


@dataclass
class ExportOptions:
    source: str = MISSING  # a checkpoint file or a run directory (its checkpoints/last.pt)
    out: str = MISSING  # the policy file to write


def main(argv=None) -> int:
    from auxdistill.cli import parse_command, usage_error

    prog = "python -m auxdistill.checkpoint"
    opts = parse_command(ExportOptions, argv, __doc__, prog, positional=("source", "out"))
    if isinstance(opts, int):
        return opts
    try:
        out = export_policy(opts.source, opts.out)
    except CheckpointError as exc:
        return usage_error(prog, exc)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
