"""Resume policy: which checkpoint a run continues from, and whether it fits the run (same tasks,
settings, state layout and process count). Nothing here writes, so a refused resume leaves the
run directory as it was."""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from omegaconf import OmegaConf

from auxdistill.checkpoint import RANK_STATE_KEYS, CheckpointError, load_checkpoint, state_version_change
from auxdistill.config.schema import TrainConfig, with_trained_world
from auxdistill.rundir import RunDir

# What a resumed run must share with its checkpoint (the rest of scale.*, logging and worker counts
# may change; the env batch may not, since the saved episodes and the update plan are laid out in it).
RESUME_KEYS = ("task", "aux", "method", "policy", "ppo", "obs", "world", "seed", "sim.backend", "sim.toy_env",
               "sim.force_threshold", "sim.skill_force_threshold", "scale.envs_per_task")
# ...except how the update is laid out in memory, which gives the same update (a resumed run may
# move to a GPU with less memory), and how evaluation splits its episodes, which training ignores.
RESUME_FREE_KEYS = ("ppo.micro_batch_envs", "ppo.depth_storage", "task.eval_easy_hard")
# Keys added with a default other than the behaviour of the versions before them: a checkpoint
# without the key ran this value (the full KL, before the per-dimension mean became the default).
# The world's rules have their own record of that (auxdistill.config.schema.with_trained_world).
BEHAVIOUR_BEFORE_KEY = {("method", "distill_kl_reduction"): "sum"}


@dataclass(frozen=True)
class ResumeSettings:
    """mode: "auto" (the run directory's own checkpoint, if any), "never", or a checkpoint file or
    run directory. config: the run's composed config, kept in its checkpoints and compared with
    theirs on resume (empty: nothing is compared)."""

    mode: str = "auto"
    config: dict = field(default_factory=dict)


def _flatten(d, prefix: str = "") -> Dict[str, object]:
    out: Dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_changes(old: dict, new: dict, keys=RESUME_KEYS) -> List[str]:
    """'key: old -> new' for each dotted key under `keys` that differs (none when either config
    is empty, e.g. a runner built without one)."""
    if not old or not new:
        return []
    a, b = _flatten(old), _flatten(new)

    def compared(key: str) -> bool:
        return key not in RESUME_FREE_KEYS and any(key == k or key.startswith(k + ".") for k in keys)

    return [f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in sorted(set(a) | set(b))
            if compared(k) and a.get(k) != b.get(k)]


def _short(change: str, limit: int = 60) -> str:
    """One 'key: old -> new' line of config_changes, cut for an error message."""
    return change if len(change) <= limit else change[: limit - 3] + "..."


def with_schema_defaults(config: dict) -> dict:
    """A checkpoint's config with the keys that later versions added filled in: with what the
    versions before the key did (the world it was trained in, BEHAVIOUR_BEFORE_KEY), else with
    their schema defaults (a default that keeps the old behaviour is no change)."""
    if not config:
        return config
    config = with_trained_world(config)
    for (group, key), before in BEHAVIOUR_BEFORE_KEY.items():
        if isinstance(config.get(group), dict) and key not in config[group]:
            config[group][key] = before
    try:
        return OmegaConf.to_container(OmegaConf.merge(OmegaConf.structured(TrainConfig), config))
    except Exception:  # noqa: BLE001 - keys the schema no longer has: compare as stored
        return config


def check_fits(path: Path, ck: dict, task_names: Sequence[str], config: dict, world_size: int) -> None:
    """CheckpointError naming what keeps checkpoint `ck` from resuming this run."""
    if ck.get("task_names") != list(task_names):
        raise CheckpointError(f"checkpoint {path} was trained on tasks {ck.get('task_names')}, "
                              f"this run has {list(task_names)}")
    changed = config_changes(with_schema_defaults(ck.get("config") or {}), with_schema_defaults(config))
    if changed:
        shown = "; ".join(_short(c) for c in changed[:2]) + (f"; {len(changed) - 2} more" if len(changed) > 2 else "")
        raise CheckpointError(f"checkpoint {path} was trained with other settings ({shown}): "
                              f"give a new hydra.run.dir, or resume with its settings")
    moved = state_version_change(ck, path)
    if moved:
        raise CheckpointError(f"{moved}: resuming would feed the policy inputs it was not trained "
                              f"on; use a new run directory")
    saved_world = ck.get("world_size")  # None: a checkpoint from before it was stored
    if saved_world is not None and saved_world != world_size:
        raise CheckpointError(
            f"checkpoint {path} was written by {saved_world} data-parallel process(es), this run "
            f"has {world_size}: the update count, learning-rate schedule and step budget "
            f"are per process count; resume with {saved_world} or use a new run directory")


class ResumeCheck:
    """The checkpoint a run resumes from, loaded once and checked to fit."""

    def __init__(self, settings: ResumeSettings, run_dir: RunDir, task_names: Sequence[str], world_size: int):
        self.settings, self.run_dir = settings, run_dir
        self.task_names, self.world_size = list(task_names), world_size
        self._checked: Optional[Tuple[Path, dict]] = None

    @property
    def source(self) -> Optional[Path]:
        """The path of the checkpoint checkpoint() loaded."""
        return self._checked[0] if self._checked is not None else None

    def path(self) -> Optional[Path]:
        mode = self.settings.mode
        if mode == "never":
            return None
        if mode == "auto":
            return self.run_dir.checkpoint if self.run_dir.checkpoint.exists() else None
        return RunDir.checkpoint_of(mode)

    def checkpoint(self) -> Optional[dict]:
        """The checkpoint to resume from, or None for a fresh start; CheckpointError where it does
        not fit, or where resume=never would start over on a run."""
        if self.settings.mode == "never":
            held = [f for f in (self.run_dir.checkpoint, self.run_dir.metrics) if f.exists()]
            if held:
                raise CheckpointError(
                    f"resume=never, but {self.run_dir.path} already holds a run "
                    f"({', '.join(str(f.relative_to(self.run_dir.path)) for f in held)}): starting over "
                    f"there would mix two runs' logs; give a new hydra.run.dir or remove that run")
        path = self.path()
        if path is None:
            return None
        if self._checked is None or self._checked[0] != path:
            ck = load_checkpoint(path)
            check_fits(path, ck, self.task_names, self.settings.config, self.world_size)
            self._checked = (path, ck)
        return self._checked[1]

    def release(self) -> None:
        """Drops the loaded checkpoint (the model holds it now)."""
        self._checked = None


def rank_state_of(path: Path, rank: int, update: int) -> Optional[dict]:
    """Rank `rank`'s (> 0) saved part of the checkpoint at `path`, or None (with a note) where
    there is none for its update: a rank the saving run did not have, or a crash between the
    ranks' saves."""
    own = RunDir.rank_checkpoint(path, rank)
    state = load_checkpoint(own, required=RANK_STATE_KEYS) if own.exists() else None
    if state is None or state["update"] != update:
        print(f"note: rank {rank}: {own} holds no rollout state for update {update}; "
              "this rank resumes from fresh episodes", file=sys.stderr)
        return None
    return state


def restore_trained_config(run_dir: RunDir) -> None:
    """Hydra rewrites .hydra/config.yaml before a job starts; where the job then refused to run
    in a directory that holds a run, this puts back the config that run was trained with (the
    tables read the run's sweep, variant and seed from there)."""
    if not run_dir.checkpoint.exists():
        return
    try:
        saved = load_checkpoint(run_dir.checkpoint).get("config")
    except CheckpointError:
        return
    if saved:
        run_dir.write_hydra_config(saved)
