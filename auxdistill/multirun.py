"""How a multirun reports its failed jobs: every job runs, then the command exits non-zero when
any failed (so a script chaining sweeps can notice).

A job fails when its task function raised, when it returned a JobFailed (what the trainer
returns in a multirun instead of raising, so that Hydra goes on with the other jobs; a refused
resume leaves its run directory untouched and says so only this way), when its status.json says
failed, or when Hydra could not even start it (an unwritable job folder: the guarded launchers in
hydra_plugins/auxdistill_launchers turn that into a failed job instead of ending the sweep).
The launchers settle every job's return in the main process (`settle`), which records the
failures here; rundir.StatusCallback prints them at the end of the multirun and exits 1.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence

EXIT_JOBS_FAILED = 1


@dataclass(frozen=True)
class JobFailed:
    """A multirun job's failure, returned by its task function (or made by a guarded launcher)."""

    run_dir: str
    error: str


# Failures settled in this process since the multirun began (None: no guarded launcher ran).
FAILURES: Optional[List[JobFailed]] = None


def _output_dir(config) -> str:
    from omegaconf import OmegaConf

    return str(OmegaConf.select(config, "hydra.runtime.output_dir", default=None)
               or OmegaConf.select(config, "hydra.sweep.dir", default="?"))


def guarded(run_job: Callable) -> Callable:
    """run_job that turns an exception raised before the task function ran (Hydra creating the
    job folder, its log file, its .hydra/ files) into a JobFailed return, with one line."""

    def run(*args, **kwargs):
        from hydra.core.utils import JobReturn, JobStatus

        from auxdistill.rundir import format_error

        try:
            return run_job(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - the job failed; the sweep goes on
            where = _output_dir(kwargs.get("config"))
            line = format_error(exc).splitlines()[0]
            print(f"job {where} could not start: {line}", file=sys.stderr)
            ret = JobReturn(overrides=list(kwargs["config"].hydra.overrides.task), status=JobStatus.COMPLETED,
                            _return_value=JobFailed(where, f"could not start: {line}"))
            return ret

    return run


def settle(returns: Sequence) -> List:
    """The launcher's JobReturns with every failure recorded in FAILURES; a job that raised
    is returned as completed with a JobFailed value, so that the sweeper starts the next batch."""
    global FAILURES
    from hydra.core.utils import JobStatus

    from auxdistill.rundir import FAILED, StatusError, format_error, read_status

    FAILURES = [] if FAILURES is None else FAILURES
    for ret in returns:
        value = ret._return_value
        where = _output_dir(ret.hydra_cfg) if ret.hydra_cfg is not None else "?"
        failure = None
        if ret.status == JobStatus.FAILED:
            failure = JobFailed(where, format_error(value).splitlines()[0] if value is not None else "failed")
            ret.status, ret._return_value = JobStatus.COMPLETED, failure
        elif isinstance(value, JobFailed):
            failure = value
        elif where != "?":
            try:
                status = read_status(where)
                if status["status"] == FAILED:
                    failure = JobFailed(where, str(status["error"]).splitlines()[0])
            except StatusError:
                pass
        if failure is not None:
            FAILURES.append(failure)
    return list(returns)


def report(stream=None) -> int:
    """Prints the settled failures (one line each); returns the exit status they call for."""
    stream = stream or sys.stderr
    failures = FAILURES or []
    if failures:
        print(f"{len(failures)} job(s) of the multirun failed:", file=stream)
        for f in failures:
            print(f"  {f.run_dir}: {f.error}", file=stream)
    return EXIT_JOBS_FAILED if failures else 0
