"""auxdistill-bench: how fast each part is, each number beside its reference measured in the same
run (so ratios hold on any machine), written to results/bench/<name>.json and printed as a table.

    auxdistill-bench                      # CPU: physx_cpu worker processes, state and depth
    auxdistill-bench sim=gpu name=h100    # GPU: physx_cuda batches (see conf/bench.yaml)

Targets (issue 7): FetchRearrange state >= 0.8x PickCube-v1; training >= 0.6x raw env steps/s;
AuxDistill update <= 1.3x No-Distill; on one H100 >= 10k env steps/s with 128x128 depth and
>= 5k steps/s end to end. The kinematic twin (sim=cpu runs): its FetchRearrange-v0 state at
twin_batch sub-envs >= 20x one physx_cpu instance, training on it >= 5x training on physx_cpu.
Speed is never asserted by tests."""
from __future__ import annotations

import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import List, Optional

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from auxdistill.bench import measure
from auxdistill.cli import CONFIG_PATH, report_config_errors, run_hydra_app
from auxdistill.config import ConfigError
from auxdistill.config.schema import PPOConfig, SimConfig

BENCH_DIR = Path("results/bench")
TWIN_ENV = "FetchRearrange-v0"  # the task the kinematic twin's rows step (beside physx_cpu's)
TRAIN_ROLLOUT_STEPS = PPOConfig().rollout_steps  # a training run's rollout length (the paper's 128)


def compose_train(overrides: List[str]):
    """A validated, typed training config (the bench runs the real training code path). A bad
    override is a ConfigError naming it."""
    from hydra import compose

    from auxdistill.config import validate

    try:
        cfg = compose(config_name="config", overrides=list(overrides))
    except Exception as exc:  # Hydra's override / composition errors
        raise ConfigError(f"training overrides: {str(exc).splitlines()[0]}") from None
    validate(cfg)
    return OmegaConf.to_object(cfg)


def training_overrides(cfg: DictConfig) -> List[str]:
    """cfg.train_overrides plus the bench's sim group choice and any sim.* values set on it."""
    overrides = list(cfg.train_overrides) + [f"sim={HydraConfig.get().runtime.choices['sim']}"]
    for key, val in OmegaConf.to_container(cfg.sim).items():
        overrides.append(f"sim.{key}={'null' if val is None else val}")
    return overrides


def compose_bench_configs(cfg: DictConfig):
    """Everything the bench will use, checked before the first measurement: counts, env ids,
    and every training config, composed here once (a typo in an update case would otherwise
    surface only after the env measurements). Returns (the training config,
    {update case: {method: its config}})."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the stock tasks)

    import tasks.world_envs  # noqa: F401  (registers ours)

    for key, low in (("env_steps", 1), ("depth_steps", 0), ("train_rounds", 1), ("update_repeats", 1),
                     ("gpu_batch", 1), ("camera_size", 16), ("twin_steps", 0), ("twin_batch", 1),
                     ("twin_depth_steps", 0), ("twin_depth_batch", 1)):
        if cfg[key] < low:
            raise ConfigError(f"{key}={cfg[key]} must be >= {low}")
    if not cfg.tasks:
        raise ConfigError("tasks is empty: name at least one env id")
    import torch

    if cfg.sim.backend == "physx_cuda" and not torch.cuda.is_available():
        raise ConfigError(f"sim.backend=physx_cuda needs a CUDA GPU, and this torch build sees none "
                          f"(torch {torch.__version__}); use sim=cpu")
    unknown = [e for e in [cfg.baseline_env, *cfg.tasks] if e not in gym.registry]
    if unknown:
        raise ConfigError(f"unknown env ids {unknown} (baseline_env / tasks)")
    overrides = training_overrides(cfg)
    cases = {case: {method: compose_train([*overrides, *case_overrides, f"method={method}", "sim.toy_env=true"])
                    for method in ("auxdistill", "no_distill")}
             for case, case_overrides in cfg.update_cases.items()}
    # the same training on the kinematic twin, beside physx_cpu's (twin_rows)
    twin = compose_train([*cfg.train_overrides, "sim=kinematic"]) if twin_measured(cfg) else None
    return compose_train(overrides), cases, twin


def twin_measured(cfg: DictConfig) -> bool:
    """The twin's rows run beside physx_cpu (sim=cpu), unless twin_steps is 0."""
    return cfg.sim.backend == "physx_cpu" and cfg.twin_steps > 0


def _twin_rows(cfg: DictConfig, add, train_envs: int) -> None:
    """The kinematic twin's FetchRearrange-v0 (make_multitask_env(..., sim_backend="kinematic"),
    auto-reset included) at twin_batch and at the training run's env count, state, beside one
    physx_cpu FetchRearrange-v0 instance, all stepped in turn; then (depth_steps > 0: it needs a
    renderer) the twin's depth at twin_depth_batch beside physx_cpu's depth, in turn."""
    from tasks.multitask import make_multitask_env

    env_id, cs = TWIN_ENV, cfg.camera_size

    def twin(n: int, obs_mode: str):
        return "batched", lambda: make_multitask_env([env_id], n, sim_backend="kinematic", obs_mode=obs_mode,
                                                     camera_size=cs, seed=0)

    batches = list(dict.fromkeys([cfg.twin_batch, train_envs]))
    envs = {"physx": ("single", env_id, dict(obs_mode="state")), **{n: twin(n, "state") for n in batches}}
    steps = {"physx": cfg.env_steps, **{n: cfg.twin_steps for n in batches}}
    rates = measure.rates_in_turn(envs, steps)
    ref = f"{env_id} physx_cpu"
    add(f"{env_id} physx_cpu state (1 process)", rates["physx"], "steps/s")
    for n in batches:
        which = ", as in training" if n == train_envs else ""
        add(f"kinematic twin {env_id} state ({n} sub-envs{which})", rates[n], "steps/s", ref, rates["physx"],
            ">= 20" if n == cfg.twin_batch else None)
    if cfg.depth_steps > 0 and cfg.twin_depth_steps > 0:
        n = cfg.twin_depth_batch
        rates = measure.rates_in_turn(
            {"physx": ("single", env_id, dict(obs_mode="depth", camera_size=cs)), "twin": twin(n, "depth")},
            {"physx": cfg.depth_steps, "twin": cfg.twin_depth_steps}, warmup=3)
        add(f"{env_id} physx_cpu depth {cs}x{cs} (1 process)", rates["physx"], "steps/s")
        add(f"kinematic twin {env_id} depth {cs}x{cs} ({n} sub-envs)", rates["twin"], "steps/s",
            f"{ref} depth", rates["physx"])


def _runner(cfg, run_dir: Path):
    from auxdistill.train import build_runner

    shutil.rmtree(run_dir, ignore_errors=True)
    return build_runner(cfg, run_dir, {}, with_eval=False, progress_bar=False, resume="never")


def _batched_task_rows(cfg: DictConfig, add, sample_memory=lambda: None) -> dict:
    """GPU: the stock reference and each task as one physx_cuda batch of cfg.gpu_batch sub-scenes,
    state (cfg.env_steps) and, for the first task, depth (cfg.depth_steps); 0 steps skips a mode.
    sample_memory runs while each batch is still open. Returns the reference's steps/s by
    observation mode (the modes measured)."""
    from tasks.multitask import make_multitask_env

    n, cs = cfg.gpu_batch, cfg.camera_size

    def rate(env_id: str, obs_mode: str, steps: int) -> float:
        env = make_multitask_env([env_id], n, sim_backend="physx_cuda", obs_mode=obs_mode, camera_size=cs,
                                 seed=0)
        try:
            return measure.batched_env_steps_per_s(env, steps)
        finally:
            sample_memory()
            env.close()

    refs = {}
    for mode, steps, env_ids in (("state", cfg.env_steps, list(cfg.tasks)),
                                 ("depth", cfg.depth_steps, list(cfg.tasks)[:1])):
        if steps <= 0:
            continue
        label = "state" if mode == "state" else f"depth {cs}x{cs}"
        ref = rate(cfg.baseline_env, mode, steps)
        add(f"{cfg.baseline_env} {label} ({n} sub-scenes)", ref, "steps/s")
        refs[mode] = ref
        for env_id in env_ids:
            target = ">= 0.8" if (env_id, mode) == ("FetchRearrange-v0", "state") else None
            add(f"{env_id} {label} ({n} sub-scenes)", rate(env_id, mode, steps), "steps/s",
                cfg.baseline_env, ref, target)
    return refs


def write_result(result: dict, path: Path) -> None:
    from auxdistill.rundir import write_json_atomic

    write_json_atomic(path, result, indent=2, newline=False)


def run_bench(cfg: DictConfig, path: Optional[Path] = None) -> dict:
    """All measurements; with `path`, the JSON is rewritten after each row ("complete": false
    until the end), so a run that is stopped or fails keeps what it measured."""
    from auxdistill.envs.factory import layouts_for, make_env

    train_cfg, case_cfgs, twin_cfg = compose_bench_configs(cfg)
    out: dict = {"name": cfg.name, "sim": OmegaConf.to_container(cfg.sim), "complete": False, "rows": []}
    rows = out["rows"]

    def add(what: str, value: float, unit: str, reference: str = "", ref_value=None, target=None):
        r = measure.ratio(value, ref_value)
        rows.append({"what": what, "value": value, "unit": unit, "reference": reference,
                     "reference_value": ref_value, "ratio": r, "target": target})
        ratio_txt = "" if r is None else f"  ratio {r:.2f}" + (f" (target {target})" if target else "")
        print(f"{what}: {value:.4g} {unit}{ratio_txt}", flush=True)
        sample_memory()
        if path is not None:
            write_result(out, path)

    def sample_memory() -> None:  # also called while envs are open: their GPU buffers count
        out["memory"] = measure.peak_memory_mb(out.get("memory"))

    backend = cfg.sim.backend
    if backend == "physx_cpu":
        state = measure.single_env_rates(
            {e: (e, dict(obs_mode="state")) for e in [cfg.baseline_env, *cfg.tasks]}, cfg.env_steps)
        base = state[cfg.baseline_env]
        refs = {"state": base}
        add(f"{cfg.baseline_env} state (1 process)", base, "steps/s")
        for env_id in cfg.tasks:
            target = ">= 0.8" if env_id == "FetchRearrange-v0" else None
            add(f"{env_id} state (1 process)", state[env_id], "steps/s", cfg.baseline_env, base, target)
        cs = cfg.camera_size
        if cfg.depth_steps > 0:  # needs a Vulkan renderer (lavapipe on CPU)
            depth = measure.single_env_rates(
                {"ref": (cfg.baseline_env, dict(obs_mode="depth", sensor_configs=dict(width=cs, height=cs))),
                 "task": (cfg.tasks[0], dict(obs_mode="depth", camera_size=cs))}, cfg.depth_steps)
            refs["depth"] = depth["ref"]
            add(f"{cfg.baseline_env} depth {cs}x{cs} (1 process)", depth["ref"], "steps/s")
            add(f"{cfg.tasks[0]} depth {cs}x{cs} (1 process)", depth["task"], "steps/s", cfg.baseline_env,
                depth["ref"])
    else:
        refs = _batched_task_rows(cfg, add, sample_memory)

    names = [train_cfg.task.name] + [t.name for t in train_cfg.aux.tasks]
    ids = [train_cfg.task.env_id] + [t.env_id for t in train_cfg.aux.tasks]
    layout = layouts_for(names, ids, train_cfg.scale.envs_per_task, train_cfg.task.max_tasks,
                         True, False)[0]
    steps_per_update = layout.num_envs * train_cfg.ppo.rollout_steps
    budget = dict(total_steps=steps_per_update * (cfg.train_rounds + 1), checkpoint_every=10**9,
                  eval_every=0)
    train_cfg = replace(train_cfg, scale=replace(train_cfg.scale, **budget), record_rerun=False)
    if twin_cfg is not None:
        _twin_rows(cfg, add, layout.num_envs)
    # The raw multi-task env and end-to-end training (rollout + update, its own env of the same
    # layout), and with the twin measured the same training on the twin, all in turn.
    env = make_env(layout, train_cfg.task, train_cfg.obs, train_cfg.sim, seed=0, world=train_cfg.world)
    others = {}
    if twin_cfg is not None:
        twin_cfg = replace(twin_cfg, scale=replace(twin_cfg.scale, **budget), record_rerun=False)
        others["twin"] = _runner(twin_cfg, BENCH_DIR / ".runs" / "train_twin")
    try:
        raw, trained, other_rates = measure.interleaved_training_rates(
            env, _runner(train_cfg, BENCH_DIR / ".runs" / "train"), cfg.train_rounds,
            before_close=sample_memory, others=others)
        ref = refs.get(train_cfg.obs.mode)  # the reference in the same observation mode, if measured
        where = f"{train_cfg.sim.num_workers} workers" if backend == "physx_cpu" else "one physx_cuda batch"
        add(f"multi-task env, {len(ids)} tasks x {train_cfg.scale.envs_per_task} "
            f"({train_cfg.obs.mode}, {where})", raw, "steps/s", cfg.baseline_env if ref else "", ref)
        add("training end to end (rollout + update)", trained, "steps/s",
            "multi-task env raw", raw, ">= 0.6")
        if "twin" in other_rates:
            add(f"training end to end on the kinematic twin ({train_cfg.obs.mode})", other_rates["twin"], "steps/s",
                "training on physx_cpu", trained, ">= 5")
        if cfg.rebuild_repeats > 0:  # last: a slow or failing rebuild keeps the rows above
            # Against a training update of the default rollout length at the measured training
            # rate: that ratio over sim.rebuild_every is the share of training time rebuilds cost.
            update_s = TRAIN_ROLLOUT_STEPS * layout.num_envs / trained
            add(f"rebuild of all {layout.num_envs} sub-scenes (reset, rebuild)",
                measure.rebuild_seconds(env, cfg.rebuild_repeats), "s",
                f"{TRAIN_ROLLOUT_STEPS}-step training update", update_s)
    finally:
        sample_memory()
        env.close()

    # Update-phase cost on the toy env on the same device (same tensor shapes for both
    # methods, no simulation time), at each configured model / batch size: both methods'
    # updates on one rollout each, timed in turn.
    for case, by_method in case_cfgs.items():
        runners = {method: _runner(replace(c, record_rerun=False, scale=replace(c.scale, **budget)),
                                   BENCH_DIR / ".runs" / method) for method, c in by_method.items()}
        upd = measure.interleaved_update_seconds(runners, cfg.update_repeats)
        add(f"update phase, AuxDistill (5 aux tasks), {case}", upd["auxdistill"], "s/update",
            "No-Distill", upd["no_distill"], "<= 1.3")
        add(f"update phase, No-Distill, {case}", upd["no_distill"], "s/update")

    out["memory"] = measure.peak_memory_mb(out.get("memory"))
    for k, v in out["memory"].items():
        print(f"peak memory {k}: {v:.0f} MB")
    out["complete"] = True
    if path is not None:
        write_result(out, path)
    return out


def format_table(result: dict) -> str:
    w = max([58] + [len(r["what"]) for r in result["rows"]])
    wv = max([20] + [len(r["reference"]) for r in result["rows"]])
    head = f"{'measurement':<{w}} {'value':>10} {'unit':<9} {'vs':<{wv}} {'ratio':>6} {'target':>7}"
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.2f}"
        lines.append(f"{r['what']:<{w}} {r['value']:>10.4g} {r['unit']:<9} {r['reference']:<{wv}} "
                     f"{ratio:>6} {r['target'] or '':>7}")
    for k, v in result.get("memory", {}).items():
        lines.append(f"{'peak memory ' + k:<{w}} {v:>10.0f} MB")
    return "\n".join(lines)


@dataclass
class _BenchKeys:
    """The bench's typed keys, for naming them in an error (the others are conf/bench.yaml's)."""
    sim: SimConfig = field(default_factory=SimConfig)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="bench")
@report_config_errors
def app(cfg: DictConfig) -> None:
    path = BENCH_DIR / f"{cfg.name}.json"
    result = run_bench(cfg, path)
    print()
    print(format_table(result))
    print(f"written {path}")


def main() -> None:
    """auxdistill-bench (also `python -m auxdistill.bench.app`): the Hydra app, with its config
    errors, Hydra's own included, as one line and exit status 2."""
    run_hydra_app(app, root=_BenchKeys)


if __name__ == "__main__":
    main()
