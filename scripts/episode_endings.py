"""Why do a policy's episodes end? A diagnostic for a skill that learns part of its task: it tells a
force-limit ending by contact with the world from one by the robot pressing on itself, and shows
what an Open task's policy does with its grip once the receptacle is open.

    .venv/bin/python scripts/episode_endings.py CHECKPOINT_OR_RUN_DIR [--episodes 10] [--split train]
        [--deterministic] [--force_limit N]

Runs the checkpoint's main task in the physx world it was trained in (its world rules), one env, on
the split's first episodes, with sampled actions as the evaluation protocol draws them (each
episode's noise seeded by its index) unless --deterministic. The force limit is the one its task trained
with (sim.force_threshold for a main task, sim.skill_force_threshold for a skill, compared under its
world.force_rule) on the train split and none on eval, as in training and evaluation, unless
--force_limit gives one in newtons.
Prints per episode how it ended (success, released, force, wrong_pick, failed: another failure of
its task, such as a stage's step cap, or horizon) and its length; for a force ending, the contact
pairs on a robot link that pressed hardest on its last step (body, body, kN) and whether both bodies
are robot links. For an Open task, over the steps before the receptacle first opened: the ee's
closest approach to the handle, how many steps left the handle held, how the handle was lost each
time (let go: the grip action <= 0; pulled off: the grip stayed on but the ee moved too far off the
handle, tasks.world.grasp.HANDLE_BREAK_DIST), and the joint's largest fraction of the open threshold (1.22 rad for the fridge door, 0.45 m for the drawer; closed is 0); over the steps
that left it open: how many left the handle held, how many had the grip on, and the ee's closest
approach to rest (success needs 0.15 m). Then the count of each ending.
"""
from __future__ import annotations

import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
from omegaconf import MISSING

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
PROG = "scripts/episode_endings.py"
# "failed": the task's own failure with no named cause (the main task's stage step caps)
ENDINGS = ("success", "released", "force", "wrong_pick", "failed", "horizon")
TOP_PAIRS = 3


class StepSpy:
    """Wraps a physx world's per-step progress update, which runs after the physics step and
    before any reset, to read the state each action led to: whether the receptacle is open, a
    handle held, the ee's distance from rest and from the handle, the joint's fraction of its
    open threshold (0 closed, 1 open); and, on a step whose force measure (the world's
    force_rule) passes its force limit, that step's contact pairs that touch a robot link (what the
    limit reads), hardest first, as (kN, body, body)."""

    def __init__(self, world):
        self.world, self.update = world, world._update_progress
        self.robot_links = {link.name for link in world.agent.robot.links}
        self.pairs: List[Tuple[float, str, str]] = []
        self.open = self.holding_handle = False
        self.rest_distance = self.handle_distance = float("inf")
        self.open_fraction = 0.0
        self.peak_force = self.force_sum = 0.0  # N, this episode's; read only where a force limit is set
        world._update_progress = self

    def __call__(self):
        from tasks.world.progress import DISTANCE_FNS
        from tasks.world.state import DRAWER_OPEN_THRESHOLD, FRIDGE, FRIDGE_OPEN_THRESHOLD

        out = self.update()
        w = self.world
        self.open = bool(w.receptacle_open()[0])
        self.holding_handle = bool((w.holding_drawer | w.holding_fridge)[0])
        self.rest_distance = float(DISTANCE_FNS["ee_rest"](w)[0])
        self.handle_distance = float(DISTANCE_FNS["ee_handle"](w)[0])
        threshold = FRIDGE_OPEN_THRESHOLD if int(w.receptacle[0]) == FRIDGE else DRAWER_OPEN_THRESHOLD
        self.open_fraction = 1.0 - float(DISTANCE_FNS["joint_open"](w)[0]) / threshold
        self.peak_force = max(self.peak_force, float(w.max_force[0]))
        self.force_sum = float(w.force_accum[0])
        if w.force_limited and float(w.force_measure()[0]) > float(w.force_limit_per_env()[0]):
            pairs = []
            for c in w.scene.get_contacts():
                a, b = c.bodies[0].entity.name, c.bodies[1].entity.name
                if a in self.robot_links or b in self.robot_links:
                    impulse = sum(float(np.linalg.norm(p.impulse)) for p in c.points)
                    pairs.append((impulse * w.sim_freq / 1e3, a, b))
            self.pairs = sorted(pairs, reverse=True)
        return out


@dataclass
class Ending:
    how: str  # one of ENDINGS
    steps: int
    pairs: List[Tuple[float, str, str]]  # a force ending's hardest contact pairs on its last step
    open_steps: int = 0  # steps that left the receptacle open (Open tasks)
    held_handle: int = 0  # of those, steps that left the handle held
    grip_on: int = 0  # of those, steps whose grip action was > 0
    closest_rest: float = float("inf")  # of those, the ee's smallest distance from rest (m)
    closed_steps: int = 0  # steps before the receptacle first opened (Open tasks)
    closed_held_handle: int = 0  # of those, steps that left the handle held
    closest_handle: float = float("inf")  # of those, the ee's smallest distance from the handle (m)
    let_go: int = 0  # of those, steps that lost the handle with the grip off
    pulled_off: int = 0  # of those, steps that lost the handle with the grip on (the ee too far off it)
    opening_progress: float = 0.0  # of those, the joint's largest fraction of the open threshold
    peak_force: float = 0.0  # kN: the episode's largest robot-link contact force (force_rule "instant")
    force_sum: float = 0.0  # kN: its accumulated rises of that force (force_rule "accumulated")


def ending_of(info: dict) -> str:
    for how, key in (("success", "episode_success"), ("released", "episode_released"),
                     ("force", "episode_force"), ("wrong_pick", "episode_wrong_pick"), ("failed", "episode_failed")):
        if bool(info[key][0]):
            return how
    return "horizon"


class ClosedPhase:
    """An Open task's steps before the receptacle first opened: their count, how many left the
    handle held, how many lost it (let go with the grip off, or pulled off with it on), the ee's
    closest approach to the handle, and the joint's largest fraction of the open threshold."""

    def __init__(self):
        self.steps = self.held_handle = self.let_go = self.pulled_off = 0
        self.closest_handle = float("inf")
        self.progress = 0.0
        self._was_holding = False

    def add(self, spy: StepSpy, grip_on: bool):
        """One step: the state it left (spy) and whether its grip action was > 0."""
        self.steps += 1
        self.held_handle += spy.holding_handle
        if self._was_holding and not spy.holding_handle:
            self.pulled_off += grip_on
            self.let_go += not grip_on
        self._was_holding = spy.holding_handle
        self.closest_handle = min(self.closest_handle, spy.handle_distance)
        self.progress = max(self.progress, spy.open_fraction)


def run_episode(model, env, world, spy: StepSpy, index: int, deterministic: bool, opens: bool) -> Ending:
    """One episode of the env's list; opens: count the grip after opening (an Open task)."""
    from auxdistill.evaluate import EVAL_NOISE_SEED, EpisodeNoise

    obs, info = env.reset(seed=index, options={"episode_index": [index]})
    hidden = model.initial_hidden(1, "cpu")
    starts = torch.ones(1, dtype=torch.bool)
    noise = None
    spy.pairs = []
    spy.peak_force = spy.force_sum = 0.0
    open_steps = held = grip_on = 0
    closest_rest = float("inf")
    closed = ClosedPhase()
    for t in range(1, 100_000):
        with torch.no_grad():
            action, hidden = model.act(obs, hidden, starts, info)
            if not deterministic:
                noise = noise or EpisodeNoise(EVAL_NOISE_SEED, [index], action.shape[-1])
                action = action + model.action_std() * noise.sample()
        obs, _, term, trunc, info = env.step(action.clamp(-1.0, 1.0))
        starts = term | trunc
        if opens and not open_steps and not spy.open:
            closed.add(spy, bool(action[0, -1] > 0))
        if opens and spy.open:
            open_steps += 1
            held += spy.holding_handle
            grip_on += bool(action[0, -1] > 0)
            closest_rest = min(closest_rest, spy.rest_distance)
        if bool(info["episode_done"][0]):
            how = ending_of(info)
            return Ending(how, t, spy.pairs[:TOP_PAIRS] if how == "force" else [], open_steps, held, grip_on,
                          closest_rest, closed.steps, closed.held_handle, closed.closest_handle, closed.let_go,
                          closed.pulled_off, closed.progress,
                          spy.peak_force / 1e3, spy.force_sum / 1e3)
    raise RuntimeError(f"episode {index} did not end")


def describe(index: int, e: Ending, robot_links: set, forces: bool = False) -> str:
    """forces: add the episode's largest contact force and accumulated sum (a force limit was set)."""
    line = f"episode {index}: {e.how} after {e.steps} steps"
    if forces:
        line += f"; largest contact force {e.peak_force:.1f} kN, accumulated {e.force_sum:.1f} kN"
    if e.pairs:
        line += "; hardest contacts " + ", ".join(
            f"{a}-{b} {kn:.1f} kN{' (self)' if a in robot_links and b in robot_links else ''}" for kn, a, b in e.pairs)
    if e.closed_steps:
        line += (f"; before opening: closest to the handle {e.closest_handle:.2f} m, handle held "
                 f"{e.closed_held_handle} of {e.closed_steps} steps, lost {e.let_go + e.pulled_off} times "
                 f"({e.let_go} let go, {e.pulled_off} pulled off), joint at most {e.opening_progress:.0%} of the open threshold")
    if e.open_steps:
        line += (f"; after opening: handle held {e.held_handle} of {e.open_steps} steps, grip on {e.grip_on}, "
                 f"closest to rest {e.closest_rest:.2f} m")
    return line


@dataclass
class EndingsOptions:
    checkpoint: str = MISSING  # a checkpoint file or a run directory, positional
    episodes: int = 10
    split: str = "train"  # train or eval
    deterministic: bool = False  # act with the action mean instead of sampling
    force_limit: Optional[float] = None  # newtons; None: the trained limit on train, none on eval


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Bad options exit with status 2 through SystemExit; a missing checkpoint returns 2."""
    from auxdistill.cli import parse_command_or_exit
    from auxdistill.envs.factory import world_kwargs
    from auxdistill.envs.prev_action import PrevActionObs
    from auxdistill.evaluate import policy_from_checkpoint
    from scripts.policy_diagnostics import check_run_options, load_state_checkpoint, usage_exit
    from tasks.multitask.envspec import env_make_kwargs, import_registrations
    from tasks.multitask.vector import VectorTaskEnv

    args = parse_command_or_exit(EndingsOptions, argv, __doc__, PROG, positional=("checkpoint",))
    if args is None:  # --help
        return 0
    check_run_options(PROG, args.split, args.episodes)
    if args.force_limit is not None and args.force_limit <= 0:
        usage_exit(PROG, f"--force_limit must be > 0 newtons, got {args.force_limit}")
    loaded = load_state_checkpoint(PROG, args.checkpoint)
    if loaded is None:
        return 2
    ck, cfg = loaded
    import_registrations()
    env_id = cfg.task.env_id
    train = args.split == "train"  # the trained limits on train, none on eval, as in training / evaluation
    main_limit, skill_limit = (cfg.sim.force_threshold, cfg.sim.skill_force_threshold) if train else (None, None)
    if args.force_limit is not None:
        main_limit = skill_limit = float(args.force_limit)
    kwargs = env_make_kwargs(env_id, 1, "physx_cpu", "state", cfg.obs.camera_size, args.split, cfg.task.difficulty,
                             list(cfg.task.receptacles), main_limit, cfg.obs.target_frame, {}, list(cfg.task.kinds),
                             world_kwargs(cfg.world), skill_force_threshold=skill_limit)
    env = VectorTaskEnv([env_id], 1, [ck["eval_onehot"]], cfg.task.max_tasks, {env_id: kwargs}, seed=0)
    try:
        world = env.env.unwrapped
        if cfg.obs.prev_action:
            env = PrevActionObs(env)
        model = policy_from_checkpoint(ck, cfg, env.obs_shapes, "cpu")
        spy = StepSpy(world)
        limited = world.force_limited
        limit = f"{float(world.force_limit_per_env()[0]) / 1e3:g} kN" if limited else "none"
        print(f"{env_id}, checkpoint at {ck['env_steps']:,} env steps, {args.split} split, "
              f"{'deterministic' if args.deterministic else 'sampled'} actions, force limit {limit}")
        tally = Counter()
        for index in range(args.episodes):
            e = run_episode(model, env, world, spy, index, args.deterministic, cfg.task.name.startswith("open"))
            tally[e.how] += 1
            print(describe(index, e, spy.robot_links, forces=limited))
    finally:
        env.close()
    print("endings: " + ", ".join(f"{how} {tally[how]}" for how in ENDINGS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
