"""auxdistill-train: the Hydra app over conf/. Composes and validates the config, builds the env
builders and the Runner (the only place things are instantiated), trains, evaluates, and prints a
small success table. Also `python -m auxdistill.train`."""
from __future__ import annotations

import signal
import sys
from dataclasses import replace
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from auxdistill.cli import CONFIG_PATH, run_hydra_app
from auxdistill.config import validate
from auxdistill.config.schema import TrainConfig
from auxdistill.rundir import EPISODE_RATES


def build_runner(cfg: TrainConfig, run_dir: Path, config_dict: dict, with_eval: bool = True,
                 progress_bar: bool = False, resume: str = "auto", on_update=None, dist=None):
    """Runner for a validated, typed config, with env builders over auxdistill.envs.make_env: the
    training envs in sim.train_backend where one is set, the evaluation envs in sim.backend
    (with_eval=False: no evaluation episodes, e.g. for timing); config_dict: the composed config
    its checkpoints keep and a resume compares."""
    from auxdistill.distributed import SINGLE_PROCESS
    from auxdistill.envs.factory import make_env
    from auxdistill.resume import ResumeSettings
    from auxdistill.runner import EnvBuilders, Runner, RunnerConfig, RunOptions

    def env_builder(layout, seed):
        return make_env(layout, cfg.task, cfg.obs, cfg.sim.for_training(), seed, training=True, world=cfg.world)

    def eval_builder(layout, seed, split, difficulty):
        return make_env(layout, cfg.task, cfg.obs, cfg.sim, seed, world=cfg.world, split=split,
                        difficulty=difficulty, training=False)

    return Runner(RunnerConfig.of(cfg), EnvBuilders(env_builder, eval_builder if with_eval else None), run_dir,
                  ResumeSettings(resume, config_dict or {}),
                  RunOptions(record_rerun=cfg.record_rerun, progress_bar=progress_bar, on_update=on_update),
                  dist or SINGLE_PROCESS)


def config_for_rank(cfg: TrainConfig, dist) -> TrainConfig:
    """This data-parallel rank's config: its learner and simulator on its own GPU."""
    from auxdistill.distributed import rank_device

    return replace(cfg, sim=replace(cfg.sim, device=rank_device(cfg.sim.device, dist)))


def format_table(results: dict) -> str:
    lines = [f"{'split':<6} {'difficulty':<10} " + " ".join(f"{r:>10}" for r in EPISODE_RATES)
             + f" {'episodes':>8}"]
    for split, res in results.items():
        for d, m in res.items():
            lines.append(f"{split:<6} {d:<10} " + " ".join(f"{m[r]:>10.2f}" for r in EPISODE_RATES)
                         + f" {m['episodes']:>8d}")
    return "\n".join(lines)


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def _refuse(run_dir: Path, message: str, code: int, runner=None):
    """Stops a job that never ran: one line; in a multirun a JobFailed (the other jobs go on),
    otherwise exit `code`."""
    from auxdistill.multirun import JobFailed
    from auxdistill.rundir import is_multirun

    print(message, file=sys.stderr)
    if is_multirun():
        return JobFailed(str(run_dir), message)
    sys.exit(code)


def _finished(runner, ck: dict, run_dir: Path) -> bool:
    """The checkpoint ends the run's plan and the run was marked completed: nothing to redo."""
    from auxdistill.rundir import COMPLETED, StatusError, read_status

    try:
        done = read_status(run_dir)["status"] == COMPLETED
    except StatusError:
        return False
    return done and ck["update"] >= runner.planned_updates


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def app(cfg: DictConfig):
    from hydra.core.hydra_config import HydraConfig

    from auxdistill.algorithm import NonFiniteLossError
    from auxdistill.checkpoint import CheckpointError
    from auxdistill.config import ConfigError
    from auxdistill.distributed import init_from_environment, same_on_every_rank, shutdown
    from auxdistill.envs.factory import EnvBuildError
    from auxdistill.evaluate import check_episode_lists
    from auxdistill.multirun import JobFailed
    from auxdistill.resume import restore_trained_config
    from auxdistill.rundir import RunDir, format_error, is_multirun, remove_unused_run_dir, report_failure, write_git

    run_dir = Path(HydraConfig.get().runtime.output_dir)

    def keep_trained_config() -> None:
        # Hydra rewrote .hydra/config.yaml before this job started: a job that does not run in a
        # directory holding a run puts back the config that run was trained with.
        restore_trained_config(RunDir(run_dir))

    try:
        validate(cfg)
        typed: TrainConfig = OmegaConf.to_object(cfg)
        check_episode_lists(typed.task, typed.task.difficulty, typed.scale.eval_episodes,
                            toy_env=typed.sim.toy_env)
    except ConfigError as exc:
        # Hydra made the run directory for a config that never ran: leave nothing behind (or, in a
        # directory that holds a run, put back the config its checkpoint was trained with).
        if not remove_unused_run_dir(run_dir):
            keep_trained_config()
        return _refuse(run_dir, f"config error: {exc}", 2)
    # SIGTERM (timeout, scheduler pre-emption) unwinds like Ctrl-C: status.json says failed, env
    # worker processes are closed, and the last checkpoint stays for resume=auto.
    signal.signal(signal.SIGTERM, _terminate)
    # Under torchrun every rank runs this app; give them one shared hydra.run.dir so that they
    # resume from the same checkpoint. Only rank 0 writes the run directory's files.
    dist = init_from_environment()
    if not same_on_every_rank(str(run_dir), dist):
        # e.g. the default hydra.run.dir's ${now:...} resolved in different seconds on two ranks:
        # the ranks would neither share a checkpoint nor find each other's parts on resume.
        print(f"rank {dist.rank}: the data-parallel ranks have different run directories (this "
              f"one: {run_dir}); give torchrun one shared hydra.run.dir=...", file=sys.stderr)
        shutdown(dist)
        sys.exit(2)
    typed = config_for_rank(typed, dist)
    runner = build_runner(typed, run_dir, OmegaConf.to_container(cfg, resolve=True),
                          progress_bar=typed.progress_bar, resume=typed.resume, dist=dist)
    try:
        ck = runner.check_resume()
    except CheckpointError as exc:  # before status.json is touched: the run directory stays as it was
        if dist.is_main and typed.resume == "auto":
            keep_trained_config()
        shutdown(dist)
        return _refuse(run_dir, f"training stopped: {exc}", 1)
    if ck is not None and _finished(runner, ck, run_dir):
        # a re-launched sweep: its completed runs are left as they are (no second final evaluation)
        if dist.is_main:
            if typed.resume == "auto":
                keep_trained_config()
            print(f"run {run_dir} is already completed ({ck['env_steps']} steps); left as it is")
        shutdown(dist)
        return None
    if dist.is_main:
        write_git(run_dir)
    results = None
    try:
        try:
            results = runner.run()  # it records its status in status.json, a failure included
        except Exception as exc:  # noqa: BLE001 - in a multirun the sweep goes on past a failed job
            if not (is_multirun() and dist.is_main):
                raise
            report_failure(run_dir, format_error(exc), exc)
            return JobFailed(str(run_dir), format_error(exc))
    except (NonFiniteLossError, CheckpointError, EnvBuildError, OSError) as exc:
        # explained failures (a diverged policy, a full disk, ...): one line, not a traceback
        print(f"training stopped: {format_error(exc).splitlines()[0]}", file=sys.stderr)
        sys.exit(1)
    finally:
        shutdown(dist)
    if not dist.is_main:
        return None
    print(f"run directory: {run_dir}")
    if results:
        print("sampled actions (the tables' protocol):")
        print(format_table(results))
        if runner.last_eval_deterministic:
            print("action mean (deterministic):")
            print(format_table(runner.last_eval_deterministic))
    return None


def main() -> None:
    """auxdistill-train (also `python -m auxdistill.train`): the Hydra app, with every config
    error, Hydra's own included, as one line and exit status 2."""
    run_hydra_app(app)


if __name__ == "__main__":
    main()
