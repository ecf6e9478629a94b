"""Hydra's basic, joblib and submitit launchers, guarded: an exception Hydra raises while
setting a job up (an unwritable job folder) is that job's failure, not the end of the sweep, and
each batch's returns are settled (auxdistill.multirun.settle) so that the command exits non-zero
after all jobs ran when any failed. conf/hydra/launcher/{basic,parallel,slurm,slurm_local}.yaml
select them; Hydra only instantiates launchers defined under hydra_plugins."""
from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Sequence

from hydra._internal.core_plugins import basic_launcher
from hydra.core.utils import JobReturn

from auxdistill import multirun


@contextmanager
def _guarding(module) -> Any:
    """The launcher module's run_job, guarded while one launch runs in this process."""
    original = module.run_job
    module.run_job = multirun.guarded(original)
    try:
        yield
    finally:
        module.run_job = original


class GuardedBasicLauncher(basic_launcher.BasicLauncher):
    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        with _guarding(basic_launcher):
            return multirun.settle(super().launch(job_overrides, initial_job_idx))


try:
    from hydra_plugins.hydra_joblib_launcher import _core as joblib_core
    from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher
except ImportError:  # pragma: no cover - the joblib plugin is not installed
    JoblibLauncher = None

if JoblibLauncher is not None:
    def guarded_execute_job(*args, **kwargs):
        """joblib's per-job function, run in a worker process: its run_job guarded there."""
        with _guarding(joblib_core):
            return _EXECUTE_JOB(*args, **kwargs)

    _EXECUTE_JOB = joblib_core.execute_job

    class GuardedJoblibLauncher(JoblibLauncher):
        def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
            joblib_core.execute_job = guarded_execute_job
            try:
                return multirun.settle(super().launch(job_overrides, initial_job_idx))
            finally:
                joblib_core.execute_job = _EXECUTE_JOB

try:
    from hydra_plugins.hydra_submitit_launcher import submitit_launcher
except ImportError:  # pragma: no cover
    submitit_launcher = None

if submitit_launcher is not None:
    class _GuardedSubmitit:
        """Mixin: the job's set-up runs guarded in the Slurm (or local) job process."""

        def __call__(self, *args, **kwargs):
            with _guarding(submitit_launcher):
                return super().__call__(*args, **kwargs)

        def launch(self, job_overrides, initial_job_idx):
            return multirun.settle(super().launch(job_overrides, initial_job_idx))

    class GuardedSlurmLauncher(_GuardedSubmitit, submitit_launcher.SlurmLauncher):
        pass

    class GuardedLocalLauncher(_GuardedSubmitit, submitit_launcher.LocalLauncher):
        pass
