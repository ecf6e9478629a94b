"""The hierarchical baselines of Table 1: M3 and M3 (Oracle) sequence separately trained skills
(sweep table1_m3_skills) on the Rearrange episodes of Table 1.

  m3         a fixed plan, never re-planned: pick -> place (the plan of easy episodes);
  m3_oracle  the plan chosen from the oracle plan state at the episode start: object in the
             closed fridge: open_fridge -> pick_from_fridge -> place; in the closed cabinet:
             open_cabinet -> pick -> place; in the open fridge: pick_from_fridge -> place;
             otherwise pick -> place.

A skill hands over to the next one when it succeeds as it was trained to (an open skill: the
receptacle open now, not once, and the arm back at rest; a pick skill: the object held and the
arm back at rest, where the place skill's episodes start) or when its stage budget (the aux task's
horizon in the paper) runs out; the last skill runs until the episode ends. Each skill sees the
task one-hot it was trained with. The episodes, the per-split/difficulty summary and eval.json are
those of auxdistill.evaluate (the same fixed easy and hard episode lists, in the same numbers), so
the rows are comparable with the RL methods' rows. Output: <out>/<planner>/seed<k>/ run
directories (docs/run_directory.md) that auxdistill-tables shows as Table 1 rows.

  python -m auxdistill.m3 [skills=results/table1_m3_skills] [out=results/table1_methods]
      [seeds=[0,1,2]] [planners=[m3,m3_oracle]] [episodes=N] [envs=N] [toy_env=true|false]

episodes defaults to the evaluation episodes of Table 1's RL rows at the skills' scale (300 at
scale=paper), not the skills' own; envs to the skills' scale.eval_envs. Only completed skill runs
are used.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import torch
from omegaconf import OmegaConf

from auxdistill.checkpoint import POLICY_KEYS, CheckpointError
from auxdistill.rundir import record_status
from tasks.api import EGO, RECEPTACLE_IDS, restart_state
from tasks.catalog import MAX_EPISODE_STEPS

# The skills by their task names (the sweep's run folders), with the env each is trained on.
SKILL_ENV_IDS = {"pick": "FetchPick-v0", "place": "FetchPlace-v0", "open_fridge": "FetchOpenFridge-v0",
                 "open_cabinet": "FetchOpenCabinet-v0", "pick_from_fridge": "FetchPickFromFridge-v0"}
SKILLS = tuple(SKILL_ENV_IDS)
# steps a skill may run before the plan moves on: its task's horizon (as in the paper's appendix)
STAGE_BUDGET = {name: MAX_EPISODE_STEPS[env_id] for name, env_id in SKILL_ENV_IDS.items()}
PICK_SKILLS = ("pick", "pick_from_fridge")
OPEN_SKILLS = ("open_fridge", "open_cabinet")
FRIDGE, CABINET = RECEPTACLE_IDS["fridge"], RECEPTACLE_IDS["cabinet"]


def fixed_plan(receptacle: int, opened: bool) -> Tuple[str, ...]:
    """M3: the same plan for every episode."""
    return ("pick", "place")


def oracle_plan(receptacle: int, opened: bool) -> Tuple[str, ...]:
    """M3 (Oracle): the plan from where the object starts and whether that receptacle is open."""
    if receptacle == FRIDGE:
        return ("pick_from_fridge", "place") if opened else ("open_fridge", "pick_from_fridge", "place")
    if receptacle == CABINET:
        return ("pick", "place") if opened else ("open_cabinet", "pick", "place")
    return ("pick", "place")


PLANNERS: Dict[str, Callable[[int, bool], Tuple[str, ...]]] = {"m3": fixed_plan, "m3_oracle": oracle_plan}


class SequencedPolicy:
    """The plan's current skill acting on each slot (an auxdistill.evaluate.EvalPolicy, evaluated
    with the action mean): act() reads the plan state from the env's info."""

    def __init__(self, skills: Dict[str, Tuple[torch.nn.Module, int]], plan_of,
                 budgets: Optional[Dict[str, int]] = None, restart_frame: Optional[str] = None):
        """restart_frame: the skills' obs.target_frame, for a world env's state: a skill then sees
        the state re-based to where it took over (tasks.observations.restart_state: egomotion
        from there, "start" target vectors in that frame), as its own training episodes began.
        None passes the state as is (the toy env, whose state has no such parts)."""
        self.skills = skills
        self.restart_frame = restart_frame
        self.restart_ego: Optional[torch.Tensor] = None  # [B, 3]: each slot's egomotion at its hand-over
        self.plan_of = plan_of
        self.budgets = dict(STAGE_BUDGET, **(budgets or {}))
        self.plans: List[Tuple[str, ...]] = []
        self.stage: List[int] = []
        self.t_stage: List[int] = []
        self.history: List[List[str]] = []  # skills used per slot in its current episode (tests)

    def initial_hidden(self, batch: int, device=None):
        self.plans = [()] * batch
        self.stage = [0] * batch
        self.t_stage = [0] * batch
        self.history = [[] for _ in range(batch)]
        self.restart_ego = None
        return {name: model.initial_hidden(batch, device) for name, (model, _) in self.skills.items()}

    def current(self) -> List[str]:
        return [plan[i] for plan, i in zip(self.plans, self.stage)]

    def _advance(self, starts: torch.Tensor, info: dict) -> List[bool]:
        rec, opened = info["plan_receptacle"].tolist(), info["plan_opened"].tolist()
        holding, is_open = info["plan_holding"].tolist(), info["receptacle_open"].tolist()
        at_rest = info["ee_at_rest"].tolist()
        switched = []
        for b in range(len(self.plans)):
            if bool(starts[b]) or not self.plans[b]:
                self.plans[b] = self.plan_of(int(rec[b]), bool(opened[b]))
                self.stage[b], self.t_stage[b] = 0, 0
                self.history[b] = [self.plans[b][0]]
                switched.append(True)
                continue
            skill = self.plans[b][self.stage[b]]
            done = bool(at_rest[b]) and ((skill in OPEN_SKILLS and bool(is_open[b]))
                                         or (skill in PICK_SKILLS and bool(holding[b])))
            out_of_budget = self.t_stage[b] >= self.budgets[skill]
            if (done or out_of_budget) and self.stage[b] < len(self.plans[b]) - 1:
                self.stage[b] += 1
                self.t_stage[b] = 0
                self.history[b].append(self.plans[b][self.stage[b]])
                switched.append(True)
            else:
                switched.append(False)
        return switched

    @torch.no_grad()
    def act(self, obs: Dict[str, torch.Tensor], hidden, starts: torch.Tensor, info: dict):
        """Each skill runs on the slots it acts for only (one policy's cost per step, not five).
        A skill's LSTM state of the other slots is left as it was: it is reset when the skill
        takes over a slot, and a plan never returns to a skill it left."""
        switched = self._advance(starts, info)
        fresh_all = starts | torch.tensor(switched, device=starts.device)
        if self.restart_frame is not None:
            ego = obs["state"][:, EGO]
            kept = self.restart_ego if self.restart_ego is not None else ego  # first step: every slot is fresh
            self.restart_ego = torch.where(fresh_all[:, None], ego, kept)
        current = self.current()
        actions = None
        new_hidden = {}
        for name, (model, onehot_id) in self.skills.items():
            rows = [b for b, c in enumerate(current) if c == name]
            if not rows:
                new_hidden[name] = hidden[name]
                continue
            idx = torch.tensor(rows, device=starts.device)
            skill_obs = {k: v[None, idx] for k, v in obs.items()}
            if self.restart_frame is not None:
                skill_obs["state"] = restart_state(skill_obs["state"][0], self.restart_ego[idx],
                                                   self.restart_frame)[None]
            if "task_onehot" in obs:  # the one-hot this skill was trained with
                onehot = torch.zeros_like(skill_obs["task_onehot"])
                onehot[..., onehot_id] = 1.0
                skill_obs["task_onehot"] = onehot
            feat, sub_hidden = model.forward_seq(skill_obs, tuple(h[:, idx] for h in hidden[name]),
                                                 fresh_all[idx][None])
            new_hidden[name] = tuple(h.index_copy(1, idx, s) for h, s in zip(hidden[name], sub_hidden))
            mean = model.action_mean(feat[0])
            if actions is None:
                actions = mean.new_zeros(len(current), mean.shape[-1])
            actions[idx] = mean
        for b in range(len(self.t_stage)):
            self.t_stage[b] += 1
        return actions, new_hidden

    def action_std(self) -> torch.Tensor:
        raise NotImplementedError("M3 is evaluated with the skills' action means only")

    def eval(self):
        for model, _ in self.skills.values():
            model.eval()
        return self


@dataclass
class M3Config:
    skills: str = "results/table1_m3_skills"  # sweep directory of the skill runs
    out: str = "results/table1_methods"  # sweep directory of Table 1
    seeds: List[int] = field(default_factory=lambda: [0, 1, 2])
    planners: List[str] = field(default_factory=lambda: ["m3", "m3_oracle"])
    episodes: Optional[int] = None  # per split; default: Table 1's at the skills' scale (table1_eval_episodes)
    envs: Optional[int] = None  # default: the skills' scale.eval_envs
    toy_env: Optional[bool] = None  # default: as the skills were trained


def load_skills(skills_dir: Path, seed: int, device="cpu"):
    """{skill: (checkpoint dict, TrainConfig, checkpoint path)} of the completed skill runs of one
    seed (CheckpointError where one is missing, unfinished, failed or not that skill's)."""
    from auxdistill.checkpoint import load_checkpoint, resolve_checkpoint, state_version_change
    from auxdistill.evaluate import train_config_of
    from auxdistill.rundir import COMPLETED, StatusError, read_status

    out = {}
    for name in SKILLS:
        run_dir = skills_dir / name / f"seed{seed}"
        path = resolve_checkpoint(run_dir)
        try:
            status = read_status(run_dir)["status"]
        except StatusError as exc:
            raise CheckpointError(f"the {name} skill run {run_dir}: {exc}") from None
        if status != COMPLETED:  # a failed or unfinished run leaves an intermediate checkpoint
            raise CheckpointError(f"the {name} skill run {run_dir} is {status}, not completed")
        ckpt = load_checkpoint(path, map_location=device, required=POLICY_KEYS)
        moved = state_version_change(ckpt, path)
        if moved:
            print(f"note: the {name} skill: {moved}; its results may not show what it learnt", file=sys.stderr)
        out[name] = (ckpt, train_config_of(ckpt), path)
    check_skills_agree({name: (cfg, path) for name, (_, cfg, path) in out.items()})
    return out


def check_skills_agree(skills: Dict[str, Tuple[object, Path]]) -> None:
    """CheckpointError unless each skill folder holds that skill's run and all skills see the world
    alike (the evaluation env is built from the pick skill's observation and simulator settings,
    and a skill would otherwise act on inputs it was not trained on without any error)."""
    for name, (cfg, path) in skills.items():
        if cfg.task.name != name:
            raise CheckpointError(f"{path} is a run of task {cfg.task.name!r}, not of the {name!r} skill")

    def seen(cfg):
        return {"obs": OmegaConf.to_container(OmegaConf.structured(cfg.obs)), "sim.toy_env": cfg.sim.toy_env,
                "world": OmegaConf.to_container(OmegaConf.structured(cfg.world)),
                "task.max_tasks": cfg.task.max_tasks}

    ref_name = SKILLS[0]
    ref = seen(skills[ref_name][0])
    for name, (cfg, path) in skills.items():
        for key, value in seen(cfg).items():
            if value != ref[key]:
                raise CheckpointError(f"the {name} skill ({path}) was trained with {key}={value}, the "
                                      f"{ref_name} skill with {ref[key]}: the skills must see the world alike")


def table1_eval_episodes(scale_name: str) -> int:
    """The evaluation episodes of Table 1's RL rows at the skills' scale (the scale preset's
    scale.eval_episodes), which the M3 rows match. Not the skills' own: their episode lists can be
    smaller than Rearrange's (scale=paper's skills evaluate 100 on their own tasks, 300 here)."""
    from auxdistill.config.store import compose_config

    try:
        return int(compose_config(["+sweep=table1_methods", f"scale={scale_name}"]).scale.eval_episodes)
    except Exception as exc:  # not a preset of conf/scale/
        raise CheckpointError(f"the skills were trained with scale.name={scale_name!r}, which is not a scale "
                              f"preset: give episodes=N ({type(exc).__name__})") from None


def evaluate_planner(planner: str, skills_dir: Path, run_dir: Path, seed: int, episodes=None,
                     envs=None, toy_env=None, loaded: Optional[Dict] = None) -> Dict:
    from auxdistill.config.schema import TaskConfig
    from auxdistill.envs.factory import TaskLayout, make_env
    from auxdistill.evaluate import (check_episode_lists, policy_from_checkpoint, run_episodes, summarize_quotas,
                                     task_quotas, write_eval_json)

    loaded = load_skills(skills_dir, seed) if loaded is None else loaded
    _, ref, _ = loaded["pick"]
    sim, obs_cfg, scale = ref.sim, ref.obs, ref.scale
    if toy_env is not None:
        sim.toy_env = toy_env
    task = TaskConfig(max_tasks=ref.task.max_tasks)  # Rearrange, easy + hard, as in Table 1
    episodes = table1_eval_episodes(scale.name) if episodes is None else episodes
    envs = scale.eval_envs if envs is None else envs
    layout = TaskLayout((task.name,), (task.env_id,), (0,), (0,), envs, task.max_tasks)
    config = {"sweep": "table1_methods", "variant": planner, "seed": seed,
              "task": {"name": task.name, "env_id": task.env_id}, "aux": {"name": "none", "tasks": []},
              "method": {"name": planner}, "m3": {"skills": str(skills_dir), "planner": planner,
                                                  "stage_budget": STAGE_BUDGET}}
    (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
    OmegaConf.save(OmegaConf.create(config), run_dir / ".hydra" / "config.yaml")
    steps = sum(int(c["env_steps"]) for c, _, _ in loaded.values())
    checkpoints = ", ".join(str(p) for _, _, p in loaded.values())
    results = {}
    quotas = task_quotas(task, task.difficulty, episodes)  # the RL rows' easy and hard episodes
    check_episode_lists(task, task.difficulty, episodes, toy_env=sim.toy_env)
    for split in ("train", "eval"):
        eps = []
        for difficulty, n in quotas.items():
            env = make_env(layout, task, obs_cfg, sim, 10_000 + seed, world=ref.world, split=split,
                           difficulty=difficulty, training=False)
            try:
                models = {}
                for name, (ckpt, cfg, _) in loaded.items():
                    models[name] = (policy_from_checkpoint(ckpt, cfg, env.obs_shapes, env.device),
                                    int(ckpt["eval_onehot"]))
                policy = SequencedPolicy(models, PLANNERS[planner],
                                         restart_frame=None if sim.toy_env else obs_cfg.target_frame)
                eps += run_episodes(policy, env, n, seed=10_000 + seed)
            finally:
                env.close()
        results[split] = summarize_quotas(eps, quotas)
        write_eval_json(run_dir / "eval.json", steps, checkpoints, split, {"deterministic": results[split]})
    return results


def run(cfg: M3Config) -> int:
    """Evaluates every (planner, seed); a failure is recorded in that run's status.json and the
    others go on. A seed whose skills are missing or unusable is skipped with one line and its
    run directories are not touched (a completed row from an earlier evaluation stays). Returns
    the number of (planner, seed) pairs not evaluated."""
    check_config(cfg)
    failures = 0
    for seed in cfg.seeds:
        try:
            loaded = load_skills(Path(cfg.skills), seed)
        except CheckpointError as exc:  # an expected gap in a sweep: its one line is enough
            print(f"seed {seed} skipped, nothing written: {exc}", file=sys.stderr)
            failures += len(cfg.planners)
            continue
        for planner in cfg.planners:
            run_dir = Path(cfg.out) / planner / f"seed{seed}"
            with record_status(run_dir, reraise=False, explained=(CheckpointError,)) as status:
                results = evaluate_planner(planner, Path(cfg.skills), run_dir, seed, cfg.episodes,
                                           cfg.envs, cfg.toy_env, loaded)
                print(f"{planner} seed {seed}: " + ", ".join(
                    f"{s}/{d} {m['success']:.2f}" for s, r in results.items() for d, m in r.items()))
            failures += status.failed
    return failures


def main(argv: Optional[Sequence[str]] = None) -> int:
    from auxdistill.cli import parse_command, usage_error

    cfg = parse_command(M3Config, argv, __doc__, "config error")
    if isinstance(cfg, int):
        return cfg
    try:
        failures = run(cfg)
    except ValueError as exc:  # check_config: nothing was written
        return usage_error("config error", exc)
    return 1 if failures else 0


def check_config(cfg: M3Config) -> None:
    """Values checked before anything is written (ValueError)."""
    for name in ("episodes", "envs"):
        value = getattr(cfg, name)
        if value is not None and value < 1:
            raise ValueError(f"{name}={value} must be >= 1")
    for name in ("seeds", "planners"):
        if not getattr(cfg, name):
            raise ValueError(f"{name} is empty: nothing would be evaluated")
    unknown = [p for p in cfg.planners if p not in PLANNERS]
    if unknown:
        raise ValueError(f"planners {unknown} are not among {', '.join(PLANNERS)}")
    if not Path(cfg.skills).is_dir():
        raise ValueError(f"skills={cfg.skills} is not a directory (the table1_m3_skills sweep: "
                         f"<skills>/<skill>/seed<k>/ run directories)")


if __name__ == "__main__":
    sys.exit(main())
