"""The status file of a run directory (docs/run_directory.md), shared by the trainer (writer) and
the table/figure scripts (readers).

    status.json = {"status": "running" | "completed" | "failed", "error": str | null, "steps": int}

A job of a multirun must not stop its sweep: Hydra re-raises a failed job's exception when the
sweeper collects a batch (the command exits non-zero and later batches never start), and an
exception that is not an Exception (SystemExit) ends the basic launcher's loop at once.
`record_status` therefore records a
failure in status.json and, in a multirun, returns normally; in a single run it re-raises so the
command exits non-zero. `StatusCallback` (registered in conf/config.yaml's hydra.callbacks) records
failures that escaped the trainer and prints a summary of failed jobs at the end of a multirun.
"""
from __future__ import annotations

import json
import logging
import os
import sys
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Tuple, Type, Union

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


def write_json_atomic(path: PathLike, obj: Any) -> None:
    """Writes obj as JSON next to path, then renames it into place (readers never see half)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(json.dumps(obj, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk or a lost permission leaves no temp file behind
        raise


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


def write_status(run_dir: PathLike, status: str, error: Optional[str] = None, steps: int = 0) -> None:
    if status not in STATUSES:
        raise ValueError(f"status={status!r} is not one of {', '.join(STATUSES)}")
    path = Path(run_dir) / STATUS_FILE
    data = {"status": status, "error": error, "steps": int(steps)}
    try:
        write_json_atomic(path, data)
    except OSError:
        if status == RUNNING or not path.is_file():
            raise
        # A full disk has no room for a second file: overwrite status.json in place (truncating it
        # frees its blocks), so that a failure is still recorded.
        path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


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


class StatusError(ValueError):
    """status.json is missing, unreadable or malformed; the message says which."""


def read_status(run_dir: PathLike) -> dict:
    """Returns the validated status dict; raises StatusError with a one-line reason otherwise."""
    path = Path(run_dir) / STATUS_FILE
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


def is_multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except Exception:  # outside Hydra
        return False


@dataclass
class RunStatus:
    """Handle yielded by record_status; the trainer sets `steps` as it goes."""

    run_dir: Path
    steps: int = 0
    failed: bool = False
    error: Optional[str] = None
    progress: Optional[Callable[[], int]] = None  # the steps made so far (e.g. the runner's, resumed ones included)

    def current_steps(self) -> int:
        return int(self.progress()) if self.progress is not None else self.steps

    def update(self, steps: int) -> None:
        """Rewrites status.json as running with the current step count."""
        self.steps = int(steps)
        write_status(self.run_dir, RUNNING, steps=self.steps)


ERROR_CHARS = 300


def format_error(exc: BaseException) -> str:
    """An exception as one short line (status.json, the tables' warnings): its first line, cut at
    ERROR_CHARS (torch's distribution errors carry whole tensor dumps)."""
    text = str(exc).strip()
    line = f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}".strip().rstrip(":")
    return line if len(line) <= ERROR_CHARS else line[: ERROR_CHARS - 3] + "..."


@contextmanager
def record_status(run_dir: PathLike, reraise: Optional[bool] = None,
                  explained: Tuple[Type[BaseException], ...] = ()) -> Iterator[RunStatus]:
    """Marks the run running, then completed, or failed with the error on an exception.

    reraise=None re-raises only outside a Hydra multirun, so one failing job never stops a sweep
    while a single run still exits non-zero. The traceback goes to the log (the job's .log file),
    except for the `explained` exception types, whose message says it all (a missing checkpoint).
    SystemExit / KeyboardInterrupt are recorded as failed and always propagate.
    """
    handle = RunStatus(Path(run_dir))
    write_status(handle.run_dir, RUNNING)
    try:
        yield handle
    except Exception as exc:  # noqa: BLE001 - recorded, then re-raised or reported
        handle.failed, handle.error = True, format_error(exc)
        write_status(handle.run_dir, FAILED, handle.error, handle.current_steps())
        if reraise if reraise is not None else not is_multirun():
            raise
        if not isinstance(exc, explained):
            log.error("run failed, recorded in %s:\n%s", handle.run_dir / STATUS_FILE,
                      "".join(traceback.format_exception(exc)))
        print(f"run {handle.run_dir} failed: {handle.error}", file=sys.stderr)
    except BaseException as exc:
        write_status(handle.run_dir, FAILED, format_error(exc) or type(exc).__name__, handle.current_steps())
        raise
    else:
        write_status(handle.run_dir, COMPLETED, None, handle.current_steps())


try:  # the callback needs Hydra; the status helpers above do not
    from hydra.core.utils import JobReturn, JobStatus
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object  # type: ignore[misc,assignment]


class StatusCallback(Callback):  # type: ignore[misc]
    """Hydra callback: a job that raised is recorded as failed in its run directory (so the table
    script skips it with a warning), and a multirun ends with one line per failed job."""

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
