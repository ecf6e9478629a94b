"""auxdistill-train: the Hydra app over conf/. Composes and validates the config, builds the env
builders and the Runner (the only place things are instantiated), trains, evaluates, and prints a
small success table. Also `python -m auxdistill.train`."""
from __future__ import annotations

import contextlib
import signal
import sys
from dataclasses import replace
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from auxdistill.cli import CONFIG_PATH, report_config_errors
from auxdistill.config import validate
from auxdistill.config.schema import TrainConfig
from auxdistill.rundir import EPISODE_RATES


def build_runner(cfg: TrainConfig, run_dir: Path, config_dict: dict, with_eval: bool = True,
                 **kwargs):
    """Runner for a validated, typed config, with env builders over auxdistill.envs.make_env
    (with_eval=False: no evaluation episodes, e.g. for timing)."""
    from auxdistill.envs.factory import make_env
    from auxdistill.runner import Runner

    def env_builder(layout, seed):
        return make_env(layout, cfg.task, cfg.obs, cfg.sim, seed, training=True, world=cfg.world)

    def eval_builder(layout, seed, split, difficulty):
        return make_env(layout, cfg.task, cfg.obs, cfg.sim, seed, world=cfg.world, split=split,
                        difficulty=difficulty, training=False)

    return Runner(task=cfg.task, aux=cfg.aux, method=cfg.method, policy=cfg.policy, ppo=cfg.ppo,
                  scale=cfg.scale, seed=cfg.seed, run_dir=run_dir, env_builder=env_builder,
                  eval_builder=eval_builder if with_eval else None, config_dict=config_dict,
                  record_rerun=cfg.record_rerun, rebuild_every=cfg.sim.rebuild_every, **kwargs)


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


def put_back_run_config(run_dir: Path, runner) -> None:
    """After a refused resume of this run directory's own run: Hydra has already rewritten
    .hydra/config.yaml with the refused settings, so put back the composed config the checkpoint
    holds (the tables read the run's sweep, variant and seed from there)."""
    from auxdistill.checkpoint import CheckpointError, load_checkpoint

    if runner.resume != "auto" or not runner.ckpt_path.exists():
        return
    try:
        saved = load_checkpoint(runner.ckpt_path).get("config")
    except CheckpointError:
        return
    if saved:
        OmegaConf.save(OmegaConf.create(saved), run_dir / ".hydra" / "config.yaml")


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
@report_config_errors
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    from auxdistill.algorithm import NonFiniteLossError
    from auxdistill.checkpoint import CheckpointError
    from auxdistill.distributed import init_from_environment, same_on_every_rank, shutdown
    from auxdistill.envs.factory import EnvBuildError
    from auxdistill.rundir import is_multirun, record_status
    from auxdistill.runlog import write_git

    validate(cfg)
    # SIGTERM (timeout, scheduler pre-emption) unwinds like Ctrl-C: status.json says failed, env
    # worker processes are closed, and the last checkpoint stays for resume=auto.
    signal.signal(signal.SIGTERM, _terminate)
    typed: TrainConfig = OmegaConf.to_object(cfg)
    from auxdistill.evaluate import check_episode_lists

    check_episode_lists(typed.task, typed.task.difficulty, typed.scale.eval_episodes, toy_env=typed.sim.toy_env)
    run_dir = Path(HydraConfig.get().runtime.output_dir)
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
        runner.check_resume()
    except CheckpointError as exc:  # before status.json is touched: the run directory stays as it was
        if dist.is_main:
            put_back_run_config(run_dir, runner)
        print(f"training stopped: {exc}", file=sys.stderr)
        shutdown(dist)
        if not is_multirun():  # in a multirun the sweep goes on (as record_status does)
            sys.exit(1)
        return
    if dist.is_main:
        write_git(run_dir)
    results = None
    try:
        # In a multirun a failed job is recorded in its status.json and the sweep goes on.
        with record_status(run_dir) if dist.is_main else contextlib.nullcontext() as status:
            runner.status = status
            results = runner.run()
            if status is not None:
                status.steps = runner.env_steps
    except (NonFiniteLossError, CheckpointError, EnvBuildError) as exc:
        print(f"training stopped: {exc}", file=sys.stderr)
        sys.exit(1)
    finally:
        shutdown(dist)
    if not dist.is_main:
        return
    print(f"run directory: {run_dir}")
    if results:
        print(format_table(results))


if __name__ == "__main__":
    main()
