"""Times the kinematic twin's ray-cast head depth (tasks/kinematic/raycast.py) on real world states.

    python scripts/bench_raycast.py [--batch 64] [--size 64] [--env_id FetchOpenFridge-v0] [--seed 1]
                                    [--steps 0,200] [--reps 10] [--device cpu]

Runs the env's oracle in a state-mode env (no rendering) and, at each of --steps, copies sub-scene
0's state (layout, door, drawer, object, head camera and the robot's link poses) into a batch of
--batch identical sub-scenes, then times render_depth on it --reps times, with and without the
robot's proxies: median wall-clock and CPU seconds per batch and per frame, and how many
(sub-scene, primitive, tile) triples the frustum cull keeps. On a shared machine the CPU time is
the comparable number."""
from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from auxdistill.cli import UsageError, parse_command  # noqa: E402


@dataclass
class BenchOptions:
    batch: int = 64
    size: int = 64
    env_id: str = "FetchOpenFridge-v0"
    seed: int = 1
    steps: str = "0,200"  # oracle steps at which the state is taken
    reps: int = 10
    device: str = "cpu"


def _steps(text: str) -> list:
    try:
        steps = sorted({int(s) for s in text.split(",")})
    except ValueError:
        raise UsageError(f"steps: {text!r} is no comma-separated list of step counts") from None
    if steps[0] < 0:
        raise UsageError(f"steps: {text!r} holds a negative step")
    return steps


def _timed(fn, reps: int) -> tuple:
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(reps):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_command(BenchOptions, argv, __doc__, "scripts/bench_raycast.py", check=lambda a: _steps(a.steps))
    if isinstance(args, int):
        return args
    steps = _steps(args.steps)  # checked above
    import gymnasium as gym
    import torch

    import tasks.world_envs  # noqa: F401  (registers the env ids)
    from tasks.kinematic import raycast
    from tasks.kinematic.primitives import SceneGeometry
    from tasks.kinematic.robot_proxies import fetch_link_proxies
    from tasks.scripted import make_oracle
    B, dev = args.batch, torch.device(args.device)
    env = gym.make(args.env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None)
    env.reset(seed=args.seed)
    u, oracle = env.unwrapped, make_oracle(env)
    head = u._sensors["fetch_head"].config  # the head camera's fov, near, far
    kept = []
    cull = raycast._nearest

    def counting(best, cam_pos, cam_rot, tiles, mask, *rest):
        kept.append(int(mask.sum()))
        return cull(best, cam_pos, cam_rot, tiles, mask, *rest)

    raycast._nearest = counting
    try:
        for t in range(max(steps) + 1):
            if t in steps:
                geom = SceneGeometry.of(u.layouts * B, dev)
                prims = geom.primitives(u.fridge.get_qpos()[:, 0].repeat(B), u.cabinet.get_qpos()[:, 0].repeat(B),
                                        u.obj.pose.raw_pose.repeat(B, 1), torch.tensor(u.categories * B))
                cam = u._sensors["fetch_head"].camera.global_pose.raw_pose.repeat(B, 1).to(dev)
                links = {n: u.agent.robot.links_map[n].pose.raw_pose.repeat(B, 1).to(dev) for n in fetch_link_proxies()}
                for label, kw in (("scene", {}), ("scene + robot", {"robot_link_poses": links})):
                    def frame():
                        raycast.render_depth(prims, cam[:, :3], cam[:, 3:], args.size, args.size, head.fov, head.near,
                                             head.far, **kw)
                        if dev.type == "cuda":
                            torch.cuda.synchronize()
                    kept.clear()
                    frame()
                    triples = sum(kept)
                    wall, cpu = _timed(frame, args.reps)
                    print(f"step {t} {label}: {wall * 1e3:.1f} ms wall ({cpu * 1e3:.1f} ms CPU) per batch of {B} "
                          f"{args.size}x{args.size} frames, {wall / B * 1e3:.2f} ms per frame; {triples} triples cast")
            env.step(oracle.act())
    finally:
        raycast._nearest = cull
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
