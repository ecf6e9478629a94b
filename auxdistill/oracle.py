"""`auxdistill-oracle`: run the scripted privileged oracle on a world env and report its success rate.

    auxdistill-oracle env_id=FetchRearrange-v0 split=eval difficulty=hard episodes=20 [record=true]
        [policy=oracle|random] [seed=0] [out=results/oracle] [data_dir=...]

Arguments are key=value pairs. Episodes are drawn deterministically (seeded) from the split's
episode set filtered by difficulty. The last line printed is `success_rate=<float> episodes=<int>`.
record=true writes, per episode, a rerun recording (<out>/<env_id>_<split>_<difficulty>_ep<id>.rrd:
reward, stage, holding, joint positions, base path, and rendered frames when rendering works) and
an mp4 of the top-down view (needs a working Vulkan renderer).
"""
from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from auxdistill.cli import UsageError, parse_command


@dataclass
class OracleOptions:
    env_id: str = "FetchRearrange-v0"
    split: str = "eval"
    difficulty: str = "all"
    episodes: int = 10
    record: bool = False
    policy: str = "oracle"  # oracle or random
    seed: int = 0
    out: str = "results/oracle"
    data_dir: str = ""  # empty: the world's default episode cache


def check_options(opts: OracleOptions) -> None:
    args = asdict(opts)
    if args["policy"] not in ("oracle", "random"):
        raise UsageError(f"policy must be oracle or random, got {args['policy']!r}")
    if args["episodes"] < 1:
        raise UsageError(f"episodes must be >= 1, got {args['episodes']}")
    from auxdistill.config.schema import DIFFICULTIES, SPLITS
    from tasks.catalog import TASK_IDS

    for key, choices in (("split", SPLITS), ("difficulty", DIFFICULTIES), ("env_id", TASK_IDS)):
        if args[key] not in choices:
            raise UsageError(f"{key}={args[key]!r} is not one of {', '.join(choices)}")
    from auxdistill.config import ConfigError
    from auxdistill.config.validate import check_task_difficulty

    try:  # as training and evaluation refuse it
        check_task_difficulty("difficulty", args["env_id"], args["difficulty"])
    except ConfigError as exc:
        raise UsageError(str(exc)) from None


class _Recorder:
    def __init__(self, path: Path, fps=20):
        import rerun as rr

        self.rr = rr
        self.path = path
        rr.init("auxdistill_oracle", spawn=False)
        rr.save(str(path))
        self.frames = []
        self.t = 0

    def __call__(self, env, obs, info, action):
        rr = self.rr
        u = env.unwrapped
        rr.set_time("step", sequence=self.t)
        self.t += 1
        rr.log("reward/stage", rr.Scalars(float(info["plan_stage"].reshape(-1)[0])))
        rr.log("reward/holding", rr.Scalars(float(info["plan_holding"].reshape(-1)[0])))
        rr.log("state/fridge_qpos", rr.Scalars(float(u.fridge_qpos[0])))
        rr.log("state/drawer_qpos", rr.Scalars(float(u.drawer_qpos[0])))
        rr.log("action", rr.Scalars(np.asarray(action, dtype=np.float64)))
        b = u.base_pose[0].cpu().numpy()
        rr.log("world/base", rr.Points3D([[b[0], b[1], 0.05]]))
        rr.log("world/object", rr.Points3D([u.obj.pose.p[0].cpu().numpy()]))
        rr.log("world/goal", rr.Points3D([u.goal_pos[0].cpu().numpy()]))
        if self.t % 4 == 1:
            try:
                img = env.render()
                img = img[0].cpu().numpy() if hasattr(img, "cpu") else np.asarray(img)[0]
                self.frames.append(img)
                rr.log("camera/top", rr.Image(img))
            except Exception as exc:  # rendering unavailable: keep scalars only
                if not self.frames:
                    print(f"record: no frames ({str(exc).splitlines()[0]})")
                self.frames = None if not self.frames else self.frames

    def close(self, reward_sum):
        if self.frames:
            import imageio

            imageio.mimsave(str(self.path.with_suffix(".mp4")), self.frames, fps=5)


def main(argv=None) -> int:
    opts = parse_command(OracleOptions, argv, __doc__, "auxdistill-oracle", check=check_options)
    if isinstance(opts, int):
        return opts
    args = asdict(opts)
    import gymnasium as gym

    import tasks.world_envs  # noqa: F401  (registers the envs)
    from tasks.scripted import run_episode

    kw = dict(split=args["split"], difficulty=args["difficulty"], obs_mode="state", force_threshold=None)
    if args["data_dir"]:
        kw["data_dir"] = args["data_dir"]
    if args["record"]:
        kw["render_mode"] = "rgb_array"
    env = gym.make(args["env_id"], num_envs=1, **kw)
    u = env.unwrapped
    eps = u.episodes[u.unique_specs[0].name]
    rng = np.random.default_rng(args["seed"])
    pick = rng.choice(len(eps), size=min(args["episodes"], len(eps)), replace=False)
    out = Path(args["out"])
    n_ok, rets = 0, []
    for k, i in enumerate(pick):
        ep = eps[int(i)]
        rec = None
        if args["record"]:
            out.mkdir(parents=True, exist_ok=True)
            rec = _Recorder(out / f"{args['env_id']}_{args['split']}_{args['difficulty']}_ep{ep['id']}.rrd")
        if args["policy"] == "oracle":
            res = run_episode(env, ep, seed=args["seed"] + k, on_step=rec)
        else:
            res = _random_episode(env, ep, args["seed"] + k, rng, rec)
        if rec is not None:
            rec.close(res["ret"])
        n_ok += int(res["success"])
        rets.append(res["ret"])
        print(f"episode={ep['id']} kind={ep['kind']} success={res['success']} steps={res['steps']} "
              f"return={res['ret']:.2f}", flush=True)
    env.close()
    print(f"mean_return={np.mean(rets):.3f}")
    print(f"success_rate={n_ok / max(len(pick), 1):.3f} episodes={len(pick)}")
    return 0


def _random_episode(env, ep, seed, rng, rec):
    env.reset(seed=seed, options={"episodes": [ep]})
    ret, steps, ok = 0.0, 0, False
    for steps in range(1, 1501):
        a = rng.uniform(-1, 1, size=10).astype(np.float32)
        _, r, term, trunc, info = env.step(a)
        ret += float(np.asarray(r).reshape(-1)[0])
        if rec is not None:
            rec(env, None, info, a)
        if bool(info["success"].reshape(-1)[0]):
            ok = True
            break
        if bool(np.asarray(term).reshape(-1)[0]) or bool(np.asarray(trunc).reshape(-1)[0]):
            break
    return dict(success=ok, steps=steps, ret=ret)


if __name__ == "__main__":
    sys.exit(main())
