"""M3 / M3 (Oracle) sequencing: which skill acts when (plans, hand-over on a skill's success or
the stage budget, a fresh LSTM state for a skill taking over, each skill's own task one-hot), and a
toy-env evaluation that writes Table 1 rows."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from auxdistill.m3 import SequencedPolicy, fixed_plan, oracle_plan
from tasks.api import RECEPTACLE_IDS
from tasks.observations import EGO, STATE_DIM, restart_state

OPEN, FRIDGE, CABINET = (RECEPTACLE_IDS[k] for k in ("open", "fridge", "cabinet"))


class FakeSkill(torch.nn.Module):
    """Acts with a constant action `code`; records the starts and one-hots of the slots it was
    run on. Its hidden state ([1, B, 1], as an LSTM's) counts the steps it ran each slot."""

    def __init__(self, code: float):
        super().__init__()
        self.code = code
        self.starts, self.onehots, self.states = [], [], []

    def initial_hidden(self, batch, device=None):
        return (torch.zeros(1, batch, 1),)

    def forward_seq(self, obs, hidden, starts):
        self.starts.append(starts[0].clone())
        self.onehots.append(obs["task_onehot"][0].argmax(-1).clone())
        self.states.append(obs["state"][0].clone())
        B = starts.shape[1]
        return torch.full((1, B, 2), self.code), (hidden[0] + 1,)

    def action_mean(self, feat):
        return feat


class FakeEnv:
    def __init__(self, B):
        self.last_info = None
        self.B = B

    def set(self, rec, holding, opened, at_rest=None, is_open=None):
        """The plan state a skill hands over on; the arm is at rest unless at_rest says otherwise,
        the receptacle open now where it was opened unless is_open says otherwise."""
        self.last_info = {"plan_receptacle": torch.tensor(rec), "plan_holding": torch.tensor(holding),
                          "plan_opened": torch.tensor(opened),
                          "receptacle_open": torch.tensor(opened if is_open is None else is_open),
                          "ee_at_rest": torch.tensor([True] * len(rec) if at_rest is None else at_rest)}


NAMES = ("pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge")


def _policy(plan, B, budgets=None, restart_frame=None):
    skills = {n: (FakeSkill(float(i)), i + 1) for i, n in enumerate(NAMES)}
    env = FakeEnv(B)
    return SequencedPolicy(skills, plan, budgets, restart_frame=restart_frame), env, skills


def _step(policy, env, hidden, rec, holding, opened, starts, at_rest=None, is_open=None, state=None):
    env.set(rec, holding, opened, at_rest, is_open)
    state = torch.zeros(len(rec), 3) if state is None else state
    obs = {"task_onehot": torch.zeros(len(rec), 8), "state": state}
    act, hidden = policy.act(obs, hidden, torch.tensor(starts), env.last_info)
    return [NAMES[int(a)] for a in act[:, 0]], hidden


def test_plans():
    assert oracle_plan(FRIDGE, False) == ("open_fridge", "pick_from_fridge", "place")
    assert oracle_plan(FRIDGE, True) == ("pick_from_fridge", "place")
    assert oracle_plan(CABINET, False) == ("open_cabinet", "pick", "place")
    assert oracle_plan(OPEN, False) == ("pick", "place")
    assert {fixed_plan(r, o) for r in (OPEN, FRIDGE, CABINET) for o in (False, True)} == {("pick", "place")}


def test_oracle_sequence_follows_the_plan_state():
    policy, env, skills = _policy(oracle_plan, 3)
    h = policy.initial_hidden(3)
    rec = [FRIDGE, CABINET, OPEN]
    acting, h = _step(policy, env, h, rec, [False] * 3, [False] * 3, [True] * 3)
    assert acting == ["open_fridge", "open_cabinet", "pick"]
    acting, h = _step(policy, env, h, rec, [False, False, False], [True, False, False], [False] * 3)
    assert acting == ["pick_from_fridge", "open_cabinet", "pick"]  # slot 0: the fridge is open
    acting, h = _step(policy, env, h, rec, [True, False, True], [True, True, False], [False] * 3)
    assert acting == ["place", "pick", "place"]
    # each skill runs on the slots it acts for only; one taking over starts from a fresh state
    assert skills["pick"][0].starts[-1].tolist() == [True]  # slot 1
    assert skills["place"][0].starts[-1].tolist() == [True, True]  # slots 0 and 2
    # every skill sees the one-hot it was trained with
    assert all(int(x) == NAMES.index("place") + 1 for x in skills["place"][0].onehots[-1])
    calls = {n: len(skills[n][0].starts) for n in NAMES}
    acting, h = _step(policy, env, h, rec, [True, False, True], [True, True, False], [False] * 3)
    assert acting == ["place", "pick", "place"]
    # continuing skills keep their state; idle skills are not run
    assert skills["pick"][0].starts[-1].tolist() == [False]
    assert skills["place"][0].starts[-1].tolist() == [False, False]
    assert {n: len(skills[n][0].starts) - calls[n] for n in NAMES} == {
        "pick": 1, "place": 1, "open_fridge": 0, "open_cabinet": 0, "pick_from_fridge": 0}
    # the hidden state counts the steps each skill ran each slot: pick ran slots 1 and 2 for 2
    # steps each; open_cabinet ran slot 1 for its first 2
    assert h["pick"][0].flatten().tolist() == [0.0, 2.0, 2.0]
    assert h["open_cabinet"][0].flatten().tolist() == [0.0, 2.0, 0.0]
    # a new episode re-plans from its own start state
    acting, h = _step(policy, env, h, [OPEN, CABINET, FRIDGE], [False] * 3, [False] * 3, [False, False, True])
    assert acting == ["place", "pick", "open_fridge"]


def test_a_skill_hands_over_when_it_succeeds_with_the_arm_back_at_rest():
    """As the skills were trained: pick succeeds holding with the arm at rest (where place starts),
    open with the receptacle open and the arm at rest; a grasp or an open alone is not enough."""
    policy, env, _ = _policy(oracle_plan, 2)
    h = policy.initial_hidden(2)
    rec = [CABINET, OPEN]
    acting, h = _step(policy, env, h, rec, [False, False], [False, True], [True, True])
    assert acting == ["open_cabinet", "pick"]
    acting, h = _step(policy, env, h, rec, [False, True], [True, True], [False] * 2, at_rest=[False, False])
    assert acting == ["open_cabinet", "pick"]  # opened / grasped, the arm still out
    acting, h = _step(policy, env, h, rec, [False, True], [True, True], [False] * 2, is_open=[False, True])
    assert acting == ["open_cabinet", "place"]  # the drawer was opened once but slid shut again
    acting, h = _step(policy, env, h, rec, [False, True], [True, True], [False] * 2, at_rest=[True, True])
    assert acting == ["pick", "place"]
    acting, h = _step(policy, env, h, rec, [False, True], [True, True], [False] * 2, at_rest=[True, False])
    assert acting == ["pick", "place"]  # the cabinet's pick has not grasped yet: it stays


@pytest.mark.parametrize("target_frame", ["start", "base"])
def test_a_skill_taking_over_sees_the_state_re_based_to_its_hand_over(target_frame):
    """With a world env's state, each skill sees egomotion (and "start" target vectors) from where
    it took over, as its own training episodes began (restart_state); the first skill of an
    episode sees the state as is."""
    policy, env, skills = _policy(fixed_plan, 2, restart_frame=target_frame)
    h = policy.initial_hidden(2)
    g = torch.Generator().manual_seed(0)
    states = [torch.randn(2, STATE_DIM, generator=g) for _ in range(4)]
    states[0][:, EGO] = 0.0  # an episode starts at its own start
    holding = [[False, False], [False, False], [True, False], [True, False]]
    for t in range(4):  # slot 0: pick for steps 0-1, place from step 2; slot 1: pick throughout
        acting, h = _step(policy, env, h, [OPEN, OPEN], holding[t], [True, True], [t == 0] * 2, state=states[t])
    assert acting == ["place", "pick"]
    pick, place = skills["pick"][0].states, skills["place"][0].states
    assert torch.equal(pick[0], states[0]) and torch.equal(pick[1], states[1])  # from the episode start
    assert torch.equal(pick[3], states[3][1:])
    hand_over = states[2][0:1, EGO]
    assert torch.allclose(place[0], restart_state(states[2][0:1], hand_over, target_frame))
    assert torch.allclose(place[0][:, EGO], torch.zeros(1, 3), atol=1e-6)
    assert torch.allclose(place[1], restart_state(states[3][0:1], hand_over, target_frame))
    assert not torch.allclose(place[1], states[3][0:1])


def test_batched_sequencing_equals_each_slot_alone():
    """Real LSTM skills: a batch of slots that switch skills at different steps acts exactly as
    each slot run on its own (the per-skill row selection and hidden-state scatter are right)."""
    from auxdistill.config.schema import PolicyConfig
    from auxdistill.model import ActorCritic

    torch.manual_seed(0)
    K = 8
    skills = {n: (ActorCritic({"state": (3,), "task_onehot": (K,)}, 2, K,
                              PolicyConfig(hidden_size=8, critic_hidden=8), 3e-4).eval(), i + 1)
              for i, n in enumerate(NAMES)}
    rec = [FRIDGE, CABINET, OPEN]
    T = 6
    opened = [[t >= 2, t >= 3, False] for t in range(T)]
    picked = [[t >= 4, t >= 5, t >= 1] for t in range(T)]
    states = torch.randn(T, 3, 3)

    def run(slots):
        env = FakeEnv(len(slots))
        policy = SequencedPolicy(skills, oracle_plan)
        h = policy.initial_hidden(len(slots))
        out = []
        for t in range(T):
            env.set([rec[b] for b in slots], [picked[t][b] for b in slots], [opened[t][b] for b in slots])
            obs = {"task_onehot": torch.zeros(len(slots), K), "state": states[t, slots]}
            act, h = policy.act(obs, h, torch.tensor([t == 0] * len(slots)), env.last_info)
            out.append(act)
        return torch.stack(out), policy.history

    batched, history = run([0, 1, 2])
    assert history == [["open_fridge", "pick_from_fridge", "place"], ["open_cabinet", "pick", "place"],
                       ["pick", "place"]]
    for b in range(3):
        alone, _ = run([b])
        torch.testing.assert_close(batched[:, b], alone[:, 0], rtol=1e-5, atol=1e-6)


def test_fixed_plan_never_opens_and_moves_on_after_the_budget():
    policy, env, _ = _policy(fixed_plan, 1, budgets={"pick": 2})
    h = policy.initial_hidden(1)
    seen = []
    for t in range(5):
        acting, h = _step(policy, env, h, [FRIDGE], [False], [False], [t == 0])
        seen += acting
    assert seen == ["pick", "pick", "place", "place", "place"]  # budget 2, then the last skill stays


def _rename_skill(ckpt_path: Path, name: str) -> None:
    """The copied pick run presented as the `name` skill (its checkpoint's task name)."""
    from auxdistill.checkpoint import load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(ckpt_path)
    ckpt["config"]["task"]["name"] = name
    save_checkpoint(ckpt_path, {k: v for k, v in ckpt.items() if k != "format"})


def _skill_configs(**changed):
    from auxdistill.config.schema import TaskConfig, TrainConfig

    out = {}
    for name in NAMES:
        cfg = TrainConfig(task=TaskConfig(name=name))
        for key, value in changed.get(name, {}).items():
            group, attr = key.split(".")
            setattr(getattr(cfg, group), attr, value)
        out[name] = (cfg, Path(f"skills/{name}/seed0/checkpoints/last.pt"))
    return out


@pytest.mark.parametrize("changed,message", [
    ({}, None),
    ({"place": {"task.name": "pick"}}, r"skills/place/seed0/checkpoints/last.pt is a run of task 'pick', not of the 'place' skill"),
    ({"open_fridge": {"obs.target_frame": "ee"}}, r"open_fridge skill .* was trained with obs=.*'target_frame': 'ee'"),
    ({"place": {"obs.camera_size": 128}}, r"place skill .* obs=.*'camera_size': 128"),
    ({"pick_from_fridge": {"task.max_tasks": 4}}, r"pick_from_fridge skill .* task.max_tasks=4, the pick skill with 8"),
])
def test_the_skills_must_be_their_tasks_and_see_the_world_alike(changed, message):
    from auxdistill.checkpoint import CheckpointError
    from auxdistill.m3 import check_skills_agree

    if message is None:
        check_skills_agree(_skill_configs())
    else:
        with pytest.raises(CheckpointError, match=message):
            check_skills_agree(_skill_configs(**changed))


@pytest.mark.parametrize("status", ["running", "failed", None])
def test_only_completed_skill_runs_are_sequenced(tmp_path, status):
    """A failed or unfinished skill run leaves an intermediate checkpoint: refused, naming it."""
    import json

    from auxdistill.checkpoint import CheckpointError
    from auxdistill.m3 import load_skills

    run = tmp_path / "pick" / "seed0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"")
    if status is not None:
        (run / "status.json").write_text(json.dumps({"status": status, "error": None, "steps": 0}))
    message = f"is {status}, not completed" if status else "no status.json"
    with pytest.raises(CheckpointError, match=f"the pick skill run .*seed0.*{message}"):
        load_skills(tmp_path, 0)


def test_m3_evaluates_as_many_episodes_as_table_1_at_the_skills_scale():
    from auxdistill.checkpoint import CheckpointError
    from auxdistill.m3 import table1_eval_episodes

    assert table1_eval_episodes("paper") == 300 and table1_eval_episodes("cpu") == 10
    with pytest.raises(CheckpointError, match="scale.name='custom', which is not a scale preset: give episodes=N"):
        table1_eval_episodes("custom")


@pytest.mark.slow
def test_m3_evaluation_writes_table1_rows(tmp_path):
    bin_dir = Path(sys.executable).parent
    # one tiny toy-env skill run stands in for all five skills (the sequencing is what is tested)
    train = subprocess.run([str(bin_dir / "auxdistill-train"), "+sweep=table1_m3_skills",
                            "+sweep/table1_m3_skills@_global_=pick", "scale=smoke", "sim.toy_env=true",
                            "progress_bar=false", "record_rerun=false", "scale.total_steps=256",
                            "hydra.run.dir=skills/pick/seed0"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stderr[-3000:]
    for name in NAMES[1:]:
        shutil.copytree(tmp_path / "skills" / "pick", tmp_path / "skills" / name)
        _rename_skill(tmp_path / "skills" / name / "seed0" / "checkpoints" / "last.pt", name)
    from auxdistill.m3 import M3Config, run

    earlier = tmp_path / "results" / "table1_methods" / "m3" / "seed1"  # a row from an earlier evaluation
    earlier.mkdir(parents=True)
    (earlier / "status.json").write_text('{"status": "completed", "error": null, "steps": 1}')
    failures = run(M3Config(skills=str(tmp_path / "skills"), out=str(tmp_path / "results" / "table1_methods"),
                            seeds=[0, 1], episodes=2, envs=1))
    assert failures == 2  # seed 1 has no skills: skipped, the others went on
    assert json.loads((earlier / "status.json").read_text())["status"] == "completed"  # untouched
    assert not (tmp_path / "results" / "table1_methods" / "m3_oracle" / "seed1").exists()
    from auxdistill.tables.cli import main as tables_main

    assert tables_main([f"results={tmp_path / 'results'}", "sweep=table1_methods"]) == 0
    md = (tmp_path / "results" / "tables" / "table1.md").read_text()
    assert "| M3 (Oracle) |" in md and "| M3 |" in md


@pytest.mark.parametrize("args,message", [
    (["seeds=0"], "seeds: Invalid value assigned"),
    (["planners=[m4]"], "planners ['m4'] are not among m3, m3_oracle"),
    (["skills=/nonexistent/skills"], "skills=/nonexistent/skills is not a directory"),
    (["episodes=0"], "episodes=0 must be >= 1"),
    (["envs=-1"], "envs=-1 must be >= 1"),
    (["seeds=[]"], "seeds is empty: nothing would be evaluated"),
    (["planners=[]"], "planners is empty: nothing would be evaluated"),
])
def test_bad_arguments_are_one_line_before_anything_is_written(tmp_path, capsys, args, message):
    from auxdistill.m3 import main

    out = tmp_path / "out"
    assert main(args + [f"out={out}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("config error:") and message in err and err.count("\n") == 1
    assert not out.exists()
