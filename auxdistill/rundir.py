"""The run directory's format (docs/run_directory.md): where each file lives, what it holds, and
the one atomic way every file is written. Shared by the trainer (writer) and the table/figure
scripts (readers); it knows no robot.

    status.json    {"status": "running" | "completed" | "failed", "error": str | null, "steps": int}
    metrics.jsonl  one JSON row per update and evaluation
    eval.json      per protocol, split and difficulty: the evaluation cells
    git.json       {"commit", "dirty", "diff"} of the code that ran
    checkpoints/last.pt (+ last.rank<k>.pt for data-parallel ranks > 0)
"""
from __future__ import annotations

import json
import logging
import math
import os
import subprocess
import sys
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, Optional, Tuple, Type, Union

STATUS_FILE = "status.json"
# The per-episode flags an eval.json cell averages (auxdistill.evaluate.summarize), beside its
# "episodes". failed: the task's failure condition ended the episode (a drop, the force limit, a
# wrong pick); wrong_pick: a grip at a Category Pick distractor.
EPISODE_RATES = ("success", "picked", "opened", "placed", "failed", "wrong_pick")
RUNNING, COMPLETED, FAILED = "running", "completed", "failed"
# eval.json holds two evaluation protocols (docs/run_directory.md): "results" the sampled actions,
# their noise seeded from the episode (the paper's protocol, habitat-baselines' deterministic=False;
# what the tables show), "results_deterministic" the action mean. A file written before both were
# kept holds one protocol under "results", named by "policy" (absent: deterministic).
STOCHASTIC, DETERMINISTIC = "stochastic", "deterministic"
PROTOCOLS = (STOCHASTIC, DETERMINISTIC)
STATUSES = (RUNNING, COMPLETED, FAILED)

log = logging.getLogger(__name__)
PathLike = Union[str, os.PathLike]


@dataclass(frozen=True)
class RunDir:
    """The paths of one run directory."""

    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))

    @property
    def checkpoint(self) -> Path:
        return self.path / "checkpoints" / "last.pt"

    @property
    def metrics(self) -> Path:
        return self.path / "metrics.jsonl"

    @property
    def eval_json(self) -> Path:
        return self.path / "eval.json"

    @property
    def status(self) -> Path:
        return self.path / STATUS_FILE

    @property
    def recording(self) -> Path:
        return self.path / "recording.rrd"

    @property
    def git(self) -> Path:
        return self.path / "git.json"

    @property
    def hydra_config(self) -> Path:
        return self.path / ".hydra" / "config.yaml"

    @staticmethod
    def checkpoint_of(path: PathLike) -> Path:
        """A checkpoint file as given, or the checkpoint of a run directory."""
        p = Path(path)
        return RunDir(p).checkpoint if p.is_dir() else p

    @staticmethod
    def rank_checkpoint(checkpoint: Path, rank: int) -> Path:
        """Where rank `rank` > 0 of a data-parallel run keeps its part of `checkpoint`."""
        return checkpoint.with_name(f"{checkpoint.stem}.rank{rank}{checkpoint.suffix}")

    def write_hydra_config(self, config: dict) -> None:
        from omegaconf import OmegaConf

        OmegaConf.save(OmegaConf.create(config), self.hydra_config)


# ---- writing ------------------------------------------------------------------------------------
def write_atomic(path: PathLike, write: Callable[[Path], None], fsync: bool = False) -> Path:
    """write(tmp) into a temp file beside `path`, then renames it into place: readers never see
    half a file, and a failure (a full disk, a kill) leaves the old file and no temp file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: PathLike, obj: Any, indent: int = 1, newline: bool = True) -> None:
    text = json.dumps(obj, indent=indent) + ("\n" if newline else "")
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


# ---- status.json --------------------------------------------------------------------------------
def write_status(run_dir: PathLike, status: str, error: Optional[str] = None, steps: int = 0) -> None:
    if status not in STATUSES:
        raise ValueError(f"status={status!r} is not one of {', '.join(STATUSES)}")
    path = RunDir(run_dir).status
    data = {"status": status, "error": error, "steps": int(steps)}
    try:
        write_json_atomic(path, data)
    except OSError:
        if status == RUNNING or not path.is_file():
            raise
        # A full disk has no room for a second file: overwrite status.json in place (truncating it
        # frees its blocks), so that a failure is still recorded.
        path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


class StatusError(ValueError):
    """status.json is missing, unreadable or malformed; the message says which."""


def read_status(run_dir: PathLike) -> dict:
    """Returns the validated status dict; raises StatusError with a one-line reason otherwise."""
    path = RunDir(run_dir).status
    if not path.is_file():
        raise StatusError(f"no {STATUS_FILE}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StatusError(f"corrupt {STATUS_FILE} ({type(exc).__name__})") from None
    if not isinstance(data, dict) or data.get("status") not in STATUSES:
        raise StatusError(f"malformed {STATUS_FILE} (status={data.get('status') if isinstance(data, dict) else data!r})")
    data.setdefault("error", None)
    data.setdefault("steps", 0)
    return data


ERROR_CHARS = 300


def format_error(exc: BaseException) -> str:
    """An exception as one short line (status.json, the tables' warnings): its first line, cut at
    ERROR_CHARS (torch's distribution errors carry whole tensor dumps)."""
    text = str(exc).strip()
    line = f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}".strip().rstrip(":")
    return line if len(line) <= ERROR_CHARS else line[: ERROR_CHARS - 3] + "..."


def is_multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except Exception:  # outside Hydra
        return False


@dataclass
class RunStatus:
    """Handle yielded by record_status; the job sets `steps` as it goes."""

    run_dir: Path
    steps: int = 0
    failed: bool = False
    error: Optional[str] = None


def report_failure(run_dir: PathLike, error: str, exc: BaseException, explained: bool = False) -> None:
    """A failure a multirun job records and goes on from: its traceback to the job's log (unless
    its message says it all), one line to stderr."""
    if not explained:
        log.error("run failed, recorded in %s:\n%s", RunDir(run_dir).status, "".join(traceback.format_exception(exc)))
    print(f"run {Path(run_dir)} failed: {error}", file=sys.stderr)


@contextmanager
def record_status(run_dir: PathLike, reraise: Optional[bool] = None,
                  explained: Tuple[Type[BaseException], ...] = ()) -> Iterator[RunStatus]:
    """Marks a job running, then completed, or failed with the error on an exception.

    A job of a multirun must not stop its sweep (Hydra re-raises a failed job's exception when it
    collects a batch), so reraise=None re-raises only outside a multirun. The `explained`
    exception types log no traceback. SystemExit / KeyboardInterrupt always propagate."""
    handle = RunStatus(Path(run_dir))
    write_status(handle.run_dir, RUNNING)
    try:
        yield handle
    except Exception as exc:  # noqa: BLE001 - recorded, then re-raised or reported
        handle.failed, handle.error = True, format_error(exc)
        write_status(handle.run_dir, FAILED, handle.error, handle.steps)
        if reraise if reraise is not None else not is_multirun():
            raise
        report_failure(handle.run_dir, handle.error, exc, isinstance(exc, explained))
    except BaseException as exc:
        write_status(handle.run_dir, FAILED, format_error(exc) or type(exc).__name__, handle.steps)
        raise
    else:
        write_status(handle.run_dir, COMPLETED, None, handle.steps)


def remove_unused_run_dir(run_dir: PathLike, stop_at: Optional[PathLike] = None) -> bool:
    """Removes a run directory that holds only what Hydra writes before the job starts (.hydra/
    and train.log), then its parents left empty, up to stop_at (default: the working directory);
    True when it was removed. A directory holding anything else (a run) is left alone."""
    run_dir = Path(run_dir).absolute()
    if not run_dir.is_dir():
        return False
    hydra_files = {"config.yaml", "hydra.yaml", "overrides.yaml"}
    for entry in run_dir.iterdir():
        if entry.name == ".hydra" and entry.is_dir() and {e.name for e in entry.iterdir()} <= hydra_files:
            continue
        if entry.name.endswith(".log") and entry.is_file():
            continue
        return False
    for entry in run_dir.iterdir():
        if entry.is_dir():
            for f in entry.iterdir():
                f.unlink()
            entry.rmdir()
        else:
            entry.unlink()
    stop = Path(stop_at or Path.cwd()).absolute()
    folder = run_dir
    while folder != stop and stop in folder.parents:
        try:
            folder.rmdir()
        except OSError:  # not empty: someone else's
            break
        folder = folder.parent
    return True


# ---- metrics.jsonl, git.json --------------------------------------------------------------------
class MetricsLog:
    def __init__(self, run_dir: PathLike):
        self.path = RunDir(run_dir).metrics

    def truncate_after(self, update: int) -> None:
        """On resume: drop lines of updates after the checkpoint (they will be redone)."""
        if not self.path.exists():
            return
        keep = []
        for line in self.path.read_text().splitlines():
            try:
                if json.loads(line).get("update", 0) <= update:
                    keep.append(line)
            except json.JSONDecodeError:
                pass  # a line cut by a kill
        text = "".join(k + "\n" for k in keep)
        write_atomic(self.path, lambda tmp: tmp.write_text(text))  # a kill mid-write keeps the old log

    def write(self, row: Dict) -> None:
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
        with open(self.path, "a") as f:
            f.write(json.dumps(clean) + "\n")


# Run outputs, not code: a run started from a checkout holding other runs' files (a benchmark
# worktree, say) would otherwise record their checkpoints and metrics as its code's diff.
NOT_CODE = ":(exclude)results"


def write_git(run_dir: PathLike, repo: Optional[Path] = None) -> None:
    """<run dir>/git.json: the code version a run ran (HEAD, whether tracked files differ from it,
    and that diff), leaving out results/. `repo`: the checkout (default: this package's)."""
    repo = Path(__file__).resolve().parents[1] if repo is None else Path(repo)

    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                                  timeout=20).stdout
        except Exception:
            return None

    commit = (git("rev-parse", "HEAD") or "").strip() or None
    diff = git("diff", "HEAD", "--", ".", NOT_CODE) or ""
    dirty = bool((git("status", "--porcelain", "--untracked-files=no", "--", ".", NOT_CODE) or "").strip())
    write_json_atomic(RunDir(run_dir).git, {"commit": commit, "dirty": dirty, "diff": diff},
                      indent=2, newline=False)


# ---- eval.json ----------------------------------------------------------------------------------
def eval_protocols(data: dict) -> dict:
    """protocol -> that protocol's results object as an eval.json stores it (not validated), for
    current and older files."""
    out = {}
    if "results" in data:
        out[data.get("policy", DETERMINISTIC)] = data["results"]
    if "results_deterministic" in data:
        out[DETERMINISTIC] = data["results_deterministic"]
    return out


def eval_file(by_protocol: dict, **head) -> dict:
    """The eval.json object for protocol -> results (the inverse of eval_protocols)."""
    if STOCHASTIC in by_protocol:
        data = {**head, "policy": STOCHASTIC, "results": by_protocol[STOCHASTIC]}
        if DETERMINISTIC in by_protocol:
            data["results_deterministic"] = by_protocol[DETERMINISTIC]
        return data
    return {**head, "policy": DETERMINISTIC, "results": by_protocol.get(DETERMINISTIC, {})}


def pool_cells(*cells: Dict) -> Dict:
    """The summary of the union of the cells' episodes: each rate weighted by its cell's episodes
    (the rates every cell holds)."""
    n = sum(int(c["episodes"]) for c in cells)
    rates = [m for m in EPISODE_RATES if all(m in c for c in cells)]
    out = {m: sum(c[m] * int(c["episodes"]) for c in cells) / max(1, n) for m in rates}
    out["episodes"] = n
    return out


def write_eval_json(path: PathLike, step: int, checkpoint: str, split: str, by_protocol: Dict[str, Dict]) -> dict:
    """Merges one split's results, per protocol (protocol -> {difficulty: cell}), into eval.json.
    Other splits and protocols already there are kept when they belong to the same checkpoint
    step. Where an easy or hard cell is replaced and the split has an All cell, All is pooled
    again from the easy and hard cells."""
    path = Path(path)
    merged: Dict[str, Dict] = {}
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if isinstance(old, dict) and old.get("step") == step:
                merged = {p: r for p, r in eval_protocols(old).items() if isinstance(r, dict)}
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            pass
    for protocol, results in by_protocol.items():
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol {protocol!r} is not one of {', '.join(PROTOCOLS)}")
        cells = merged.setdefault(protocol, {}).setdefault(split, {})
        cells.update(results)
        if "all" not in results and {"all", "easy", "hard"} <= set(cells):
            # an easy or hard re-evaluation: the All cell (the pool of both) is pooled again from them
            cells["all"] = pool_cells(cells["easy"], cells["hard"])
    data = eval_file(merged, step=int(step), checkpoint=str(checkpoint))
    write_json_atomic(path, data, indent=2, newline=False)
    return data


# ---- Hydra callback -----------------------------------------------------------------------------
try:  # the callback needs Hydra; the helpers above do not
    from hydra.core.utils import JobReturn, JobStatus
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object  # type: ignore[misc,assignment]


class StatusCallback(Callback):  # type: ignore[misc]
    """Hydra callback (conf/config.yaml): a job that raised before its run could record it is
    recorded as failed (so the table script skips it with a warning), and a multirun ends with
    one line per failed job."""

    def on_job_end(self, config: Any, job_return: "JobReturn", **kwargs: Any) -> None:
        if job_return.status != JobStatus.FAILED:
            return
        run_dir = Path(config.hydra.runtime.output_dir)
        error = format_error(job_return._return_value)
        try:
            current = read_status(run_dir)
        except StatusError:
            current = {"status": None, "steps": 0}
        if current["status"] != FAILED:
            write_status(run_dir, FAILED, error, current.get("steps", 0))

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        """One line per failed job, then exit status 1 (after every job ran). With Hydra's own
        launchers (not the guarded ones of conf/hydra/launcher/) the failures are read from the
        sweep's status.json files."""
        from auxdistill import multirun

        if multirun.FAILURES is None:
            sweep_dir = Path(config.hydra.sweep.dir).absolute()
            multirun.FAILURES = []
            for path in sorted(sweep_dir.rglob(STATUS_FILE)):
                try:
                    status = read_status(path.parent)
                except StatusError:
                    continue
                if status["status"] == FAILED:
                    multirun.FAILURES.append(multirun.JobFailed(str(path.parent), str(status["error"])))
        code = multirun.report()
        if code:
            sys.exit(code)
