"""Measurements for the benchmark command: env steps/s (one process, or the multi-task env),
training steps/s, update-phase time, and peak memory. Each function measures one thing and
returns plain numbers; auxdistill/bench/app.py puts them side by side."""
from __future__ import annotations

import functools
import resource
import statistics
import time
from typing import Callable, Dict, List, Optional, Tuple

import torch


def _done(term, trunc) -> bool:
    return bool(torch.as_tensor(term).any()) or bool(torch.as_tensor(trunc).any())


def single_env_rates(envs: Dict[str, Tuple[str, dict]], steps: int, rounds: int = 6, warmup: int = 20,
                     sim_backend: str = "physx_cpu") -> Dict[str, float]:
    """Steps/s of one ManiSkill env instance (num_envs=1) per entry {label: (env_id, kwargs)},
    under random actions, resetting when an episode ends (resets count in the time, as they do
    in training). All envs are built first and stepped in turn, steps/rounds at a time, the
    order reversed every other round (A B, B A, ...), so that load drift on a shared machine
    hits them alike. Each rate is steps over the summed time of its rounds (a reset, rare in a
    long-horizon task, is not dropped as an outlier)."""
    return rates_in_turn({label: ("single", env_id, kwargs) for label, (env_id, kwargs) in envs.items()},
                         {label: steps for label in envs}, rounds, warmup, sim_backend)


def rates_in_turn(envs: Dict[str, tuple], steps: Dict[str, int], rounds: int = 6, warmup: int = 20,
                  sim_backend: str = "physx_cpu") -> Dict[str, float]:
    """Sub-env steps/s of each entry of `envs`, all built first and stepped in turn under random
    actions (see single_env_rates): ("single", env_id, kwargs) is one ManiSkill env instance
    (num_envs=1, on sim_backend, reset when its episode ends), ("batched", build) a BatchedTaskEnv
    that build() returns (tasks/api.py; it auto-resets; a step of B slots counts B). Each entry
    takes steps[label] steps (batched: steps of the whole batch) in `rounds` rounds after `warmup`
    untimed steps; its rate is its sub-env steps over the summed time of its rounds."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the stock tasks)

    import tasks.world_envs  # noqa: F401  (registers ours)

    built, runs = {}, {}
    try:
        for label, spec in envs.items():
            gen = torch.Generator().manual_seed(0)
            if spec[0] == "single":
                env = gym.make(spec[1], num_envs=1, sim_backend=sim_backend, **spec[2])
                built[label] = env
                env.reset(seed=0)
                runs[label] = (functools.partial(_step_single, env, gen), 1)
            elif spec[0] == "batched":
                env = spec[1]()
                built[label] = env
                env.reset(seed=0)
                runs[label] = (functools.partial(_step_batched, env, gen), env.num_envs)
            else:
                raise ValueError(f"{label}: unknown env kind {spec[0]!r} (single or batched)")
        for run, _ in runs.values():
            run(warmup)
        chunks = {label: max(1, steps[label] // rounds) for label in runs}
        seconds = seconds_in_turn({label: functools.partial(run, chunks[label]) for label, (run, _) in runs.items()},
                                  rounds)
        return {label: chunks[label] * rounds * runs[label][1] / sum(ts) for label, ts in seconds.items()}
    finally:
        for env in built.values():
            env.close()


def _step_single(env, gen, n: int) -> None:
    space = env.action_space
    for _ in range(n):
        _, _, term, trunc, _ = env.step(torch.rand(space.shape, generator=gen) * 2 - 1)
        if _done(term, trunc):
            env.reset()


def _step_batched(env, gen, n: int) -> None:
    for _ in range(n):
        env.step((torch.rand(env.num_envs, 10, generator=gen) * 2 - 1).to(env.device))
    if env.device.type == "cuda":
        torch.cuda.synchronize(env.device)


def batched_env_steps_per_s(env, steps: int, warmup: int = 30) -> float:
    """Sub-environment steps/s of a BatchedTaskEnv (tasks/api.py) under random actions; a batched
    step of B slots counts B. The bench measures its GPU batches one after another, each closed
    before the next is built (one batch's buffers on the GPU at a time), not in turn: the untimed
    warm-up lets the GPU's clocks ramp up from idle before the first (the reference) is timed."""
    env.reset(seed=0)
    gen = torch.Generator().manual_seed(0)

    def run(n: int) -> None:
        for _ in range(n):
            env.step((torch.rand(env.num_envs, 10, generator=gen) * 2 - 1).to(env.device))
        if env.device.type == "cuda":
            torch.cuda.synchronize()

    run(warmup)
    t0 = time.perf_counter()
    run(steps)
    return steps * env.num_envs / (time.perf_counter() - t0)


def interleaved_training_rates(env, runner, rounds: int, warmup: int = 1,
                               before_close: Callable[[], None] = lambda: None,
                               others: Optional[Dict[str, object]] = None) -> Tuple[float, float, Dict[str, float]]:
    """(raw env steps/s, training steps/s, {name: training steps/s of others[name]}) on the same
    task layout: `env` under random actions and the Runner's rollout + update (its own env), and
    each other Runner's (e.g. the same training on another backend), in turn, the order reversed
    every other round. A round steps each by one rollout (num_envs x rollout_steps sub-env steps);
    the first `warmup` rounds (allocation, worker start-up) are not timed. before_close runs while
    the runners' envs are still open."""
    T = runner.ppo.rollout_steps
    env.reset(seed=0)
    gen = torch.Generator().manual_seed(0)
    others = dict(others or {})
    if "raw" in others or "train" in others:
        raise ValueError("others may not be named 'raw' or 'train'")

    def raw_round() -> None:
        for _ in range(T):
            env.step((torch.rand(env.num_envs, 10, generator=gen) * 2 - 1).to(env.device))

    def train_round(r) -> None:
        r.collect_rollout()
        r.update_policy()

    sync = (lambda: torch.cuda.synchronize(env.device)) if env.device.type == "cuda" else None
    calls = {"raw": raw_round, "train": functools.partial(train_round, runner),
             **{name: functools.partial(train_round, r) for name, r in others.items()}}
    try:
        seconds = seconds_in_turn(calls, rounds, warmup, sync)
        other_steps = {name: rounds * r.ppo.rollout_steps * r.env.num_envs for name, r in others.items()}
    finally:
        before_close()
        for r in [runner, *others.values()]:
            r.close_envs()
    steps = rounds * T * env.num_envs
    rest = {name: other_steps[name] / sum(seconds[name]) for name in others}
    return steps / sum(seconds["raw"]), steps / sum(seconds["train"]), rest


def interleaved_update_seconds(runners: Dict[str, object], repeats: int, warmup: int = 1) -> Dict[str, float]:
    """Median update-phase seconds of each Runner on one rollout of its own, the runners timed
    in turn (see seconds_in_turn). The update is repeated on the same rollout (same tensor
    shapes each time); the first `warmup` rounds are not timed."""
    try:
        for r in runners.values():
            r.collect_rollout()  # builds each runner's model on its env's device
        device = next(next(iter(runners.values())).model.parameters()).device
        sync = (lambda: torch.cuda.synchronize(device)) if device.type == "cuda" else None
        seconds = seconds_in_turn({name: r.update_policy for name, r in runners.items()}, repeats, warmup, sync)
    finally:
        for r in runners.values():
            r.close_envs()
    return {name: statistics.median(ts) for name, ts in seconds.items()}


def seconds_in_turn(calls: Dict[str, Callable[[], object]], rounds: int, warmup: int = 0,
                    sync: Optional[Callable[[], None]] = None) -> Dict[str, List[float]]:
    """Each call's seconds in each of `rounds` timed rounds. The calls run in turn, the order
    reversed every other round (A B, B A, ...), so that load drift on a shared machine hits them
    alike and no side always goes first; the first `warmup` rounds are not timed. sync (e.g. a
    CUDA synchronize) runs before and after each call, so a call's time holds all its work."""
    seconds: Dict[str, List[float]] = {name: [] for name in calls}
    names = list(calls)
    for i in range(warmup + rounds):
        for name in (names if i % 2 == 0 else names[::-1]):
            if sync is not None:
                sync()
            t0 = time.perf_counter()
            calls[name]()
            if sync is not None:
                sync()
            if i >= warmup:
                seconds[name].append(time.perf_counter() - t0)
    return seconds


def peak_memory_mb(previous: Optional[dict] = None) -> dict:
    """Peak resident memory of this process and of its finished children (env workers); with
    CUDA, the peak of torch's own allocations and the GPU memory in use on the device, which
    also holds PhysX's and the renderer's buffers that torch does not see. The device figure is
    sampled at each call: pass the previous result to keep the largest sample."""
    kib_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kib_children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    out = {"host_process_mb": kib_self / 1024, "host_largest_child_mb": kib_children / 1024}
    if torch.cuda.is_initialized():  # a bench that never used CUDA does not start a context here
        free, total = torch.cuda.mem_get_info()
        out["gpu_torch_peak_mb"] = torch.cuda.max_memory_allocated() / 2**20
        out["gpu_device_used_max_mb"] = max((total - free) / 2**20,
                                            (previous or {}).get("gpu_device_used_max_mb", 0.0))
    return out


def rebuild_seconds(env, repeats: int) -> float:
    """Mean seconds of a reset with options={"rebuild": True} (every sub-scene built anew, what
    sim.rebuild_every costs each time) of a BatchedTaskEnv, over `repeats` seeds."""
    def sync() -> None:
        if env.device.type == "cuda":
            torch.cuda.synchronize(env.device)

    sync()
    t0 = time.perf_counter()
    for k in range(repeats):
        env.reset(seed=1 + k, options={"rebuild": True})
        sync()
    return (time.perf_counter() - t0) / repeats


def ratio(a: float, b: Optional[float]) -> Optional[float]:
    return None if not b else a / b
