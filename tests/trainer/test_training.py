"""Tiny training runs on the toy env (real configs from conf/, toy twins of the tasks)."""
import json

import pytest
import torch

from auxdistill.algorithm import NonFiniteLossError
from auxdistill.checkpoint import CheckpointError, load_checkpoint
from auxdistill.rundir import read_status
from tests.trainer.conftest import make_runner, params, same_params, tiny_cfg

STEPS3 = "scale.total_steps=288"  # 3 updates of 12 envs x 8 steps


def _run(tmp_path, name, extra=()):
    """Trains a tiny run; returns the runner and the parameters it started from."""
    cfg = tiny_cfg([STEPS3, *extra])
    r = make_runner(cfg, tmp_path / name)
    init = {}
    original = r._open_stage

    def open_and_grab(i, state=None):
        original(i, state)
        if not init:
            init.update(params(r.model))

    r._open_stage = open_and_grab
    r.run()
    return r, init


def test_parameters_change_and_seeds(tmp_path):
    a, init = _run(tmp_path, "a")
    b, _ = _run(tmp_path, "b")
    c, _ = _run(tmp_path, "c", ["seed=1"])
    pa, pb, pc = params(a.model), params(b.model), params(c.model)
    assert not same_params(init, pa), "training did not change the parameters"
    assert same_params(pa, pb), "same seed gave different parameters"
    assert not same_params(pa, pc), "different seeds gave identical parameters"
    # PopArt statistics moved for every trained task id.
    assert (a.model.value_head.count[:6] == 3).all()


@pytest.mark.parametrize("method", ["auxdistill", "no_distill", "monolithic", "rl_curriculum"])
def test_every_method_config_trains(tmp_path, method):
    cfg = tiny_cfg([f"method={method}", "scale.total_steps=480"])
    r = make_runner(cfg, tmp_path / method)
    results = r.run()
    run = tmp_path / method
    assert read_status(run)["status"] == "completed"
    rows = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    upd = [row for row in rows if "losses/total" in row]
    assert len(upd) >= 2 and all(row["losses/total"] == row["losses/total"] for row in upd)
    ev = json.loads((run / "eval.json").read_text())
    assert set(ev["results"]) == {"train", "eval"} and "all" in ev["results"]["eval"]
    assert results["eval"]["all"]["episodes"] == cfg.scale.eval_episodes
    stages = {row["train/stage"] for row in upd}
    if method == "rl_curriculum":
        assert stages == {0, 1}
        # Stage 1: aux tasks only; stage 2: the main task under the fresh id N + 1 = 6.
        assert not any(f"losses/value_mean/{cfg.task.name}" in row for row in upd if row["train/stage"] == 0)
        assert r.eval_onehot == 6 and r.model.value_head.count[6] > 0 and r.model.value_head.count[0] == 0
        # The lr schedule restarts at the stage boundary.
        lrs = [row["train/lr"] for row in upd]
        first2 = [row["train/lr"] for row in upd if row["train/stage"] == 1][0]
        assert first2 == cfg.ppo.lr and lrs[0] == cfg.ppo.lr
    else:
        assert stages == {0}
    if method == "monolithic":
        assert all(k.split("/")[-1] == cfg.task.name for k in upd[0] if k.startswith("losses/value_mean/"))
    if method == "auxdistill":
        assert any(row["losses/distill"] > 0 for row in upd)
    else:
        assert all(row["losses/distill"] == 0 for row in upd)


def test_lr_decays_linearly_to_zero(tmp_path):
    cfg = tiny_cfg(["scale.total_steps=384"])  # 4 updates
    make_runner(cfg, tmp_path / "lr").run()
    rows = [json.loads(l) for l in (tmp_path / "lr" / "metrics.jsonl").read_text().splitlines()]
    lrs = [row["train/lr"] for row in rows if "train/lr" in row]
    assert lrs == pytest.approx([cfg.ppo.lr * f for f in (1.0, 0.75, 0.5, 0.25)])



def test_curriculum_stages_each_restart_the_rate_and_decay_over_the_longer_stage(tmp_path):
    # stage 1: 10 envs (M per aux task), 2 updates; stage 2: 12 envs (all on the main task), 3
    # updates. The decay spans stage 2's 36 env steps per rollout step, as the paper decays both
    # of its stages over the 300M steps of the longer one.
    from types import SimpleNamespace

    from auxdistill.runner import Stage, lr_fraction

    stages = [Stage(SimpleNamespace(num_envs=10), 2), Stage(SimpleNamespace(num_envs=12), 3)]
    assert [lr_fraction(stages, 0, k) for k in range(2)] == pytest.approx([1.0, 1 - 10 / 36])
    assert [lr_fraction(stages, 1, k) for k in range(3)] == pytest.approx([1.0, 2 / 3, 1 / 3])
    # the paper's budget: 200M steps on 5 aux tasks then 300M on the main task (same env count)
    paper = [Stage(SimpleNamespace(num_envs=1), 200), Stage(SimpleNamespace(num_envs=1), 300)]
    assert lr_fraction(paper, 0, 200) == pytest.approx(1 / 3)  # stage 1 ends at 1e-4 of 3e-4
    # Category Pick: 140M steps of a decay over 200M end at 0.3 of the rate
    one = [Stage(SimpleNamespace(num_envs=1), 140)]
    assert lr_fraction(one, 0, 140, decay_horizon=200 / 140) == pytest.approx(0.3)

    cfg = tiny_cfg(["method=rl_curriculum", "scale.total_steps=960"])
    r = make_runner(cfg, tmp_path / "curr")
    r.run()
    rows = [json.loads(l) for l in (tmp_path / "curr" / "metrics.jsonl").read_text().splitlines()]
    lrs = [row["train/lr"] for row in rows if "train/lr" in row]
    expected = [cfg.ppo.lr * lr_fraction(r.stages, i, k) for i, st in enumerate(r.stages) for k in range(st.updates)]
    assert len(r.stages) == 2 and lrs == pytest.approx(expected)
    assert lrs[r.stages[0].updates] == pytest.approx(cfg.ppo.lr)  # stage 2 restarts at the full rate
    assert lrs[r.stages[0].updates - 1] > lrs[-1]
    # Aux-task episode outcomes are logged while aux envs step (stage 1), not frozen into stage 2.
    aux_keys = [{k for k in row if k.startswith("train/") and k.split("/")[-1] in r.task_names[1:]}
                for row in rows if "train/stage" in row]
    stage_of_row = [row["train/stage"] for row in rows if "train/stage" in row]
    assert any(keys for keys, st in zip(aux_keys, stage_of_row) if st == 0)
    assert not any(keys for keys, st in zip(aux_keys, stage_of_row) if st == 1)


def test_checkpoint_round_trip(tmp_path):
    cfg = tiny_cfg([STEPS3])
    r = make_runner(cfg, tmp_path / "ck")
    r.run()
    ck = load_checkpoint(tmp_path / "ck")
    r2 = make_runner(cfg, tmp_path / "ck2", resume=str(tmp_path / "ck"))
    r2._restore(r2.check_resume(), tmp_path / "ck" / "checkpoints" / "last.pt")
    assert same_params(params(r.model), params(r2.model))
    for k in ("mu", "nu", "count"):
        assert torch.equal(getattr(r2.model.value_head, k), ck["popart"][k])
        assert torch.equal(getattr(r2.model.value_head, k), getattr(r.model.value_head, k))
    assert not torch.equal(ck["popart"]["mu"], torch.zeros_like(ck["popart"]["mu"]))
    s1, s2 = r.algo.optimizer.state_dict(), r2.algo.optimizer.state_dict()
    assert s1["param_groups"] == s2["param_groups"]
    for i, st in s1["state"].items():
        for k, v in st.items():
            assert torch.equal(v, s2["state"][i][k])
    assert r2.update == r.update == 3 and r2.env_steps == r.env_steps


class _Crash(Exception):
    pass


@pytest.mark.parametrize("extra", [["method=auxdistill"], ["method=rl_curriculum"],
                                   ["method=auxdistill", "sim.rebuild_every=2"],  # rebuilt at the resumed update
                                   ["method=auxdistill", "obs.prev_action=true"]])  # the wrapper's state resumes
def test_resume_after_crash_gives_identical_parameters(tmp_path, extra):
    extra = [*extra, "scale.total_steps=480"]
    ref = make_runner(tiny_cfg(extra), tmp_path / "ref")
    ref.run()

    def crash(u):
        if u == 2:
            raise _Crash()

    run = tmp_path / "crashed"
    with pytest.raises(_Crash):
        make_runner(tiny_cfg(extra), run, on_update=crash).run()
    assert read_status(run)["status"] == "failed"
    resumed = make_runner(tiny_cfg(extra), run)  # resume=auto picks up checkpoints/last.pt
    resumed.run()
    assert resumed.update == ref.update
    assert same_params(params(ref.model), params(resumed.model))
    # metrics.jsonl has each update once.
    rows = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    ups = [row["update"] for row in rows if "losses/total" in row]
    assert ups == sorted(set(ups))


def test_nan_loss_stops_with_clear_message_and_keeps_checkpoint(tmp_path):
    cfg = tiny_cfg([STEPS3])
    run = tmp_path / "nan"
    r = make_runner(cfg, run)

    def poison(u):
        if u == 1:  # after the first good update and its checkpoint, corrupt the env's rewards
            orig = r.env.step

            def step(a):
                obs, rew, te, tr, info = orig(a)
                return obs, rew * float("nan"), te, tr, info

            r.env.step = step

    r.on_update = poison
    with pytest.raises(NonFiniteLossError, match="NaN|nan"):
        r.run()
    st = read_status(run)
    assert st["status"] == "failed" and "last good checkpoint" in st["error"]
    assert load_checkpoint(run)["update"] == 1


def test_corrupt_checkpoint_is_a_clear_error(tmp_path):
    cfg = tiny_cfg([STEPS3])
    run = tmp_path / "bad"
    make_runner(cfg, run).run()
    ck = run / "checkpoints" / "last.pt"
    ck.write_bytes(ck.read_bytes()[:1000])  # truncated write
    with pytest.raises(CheckpointError, match="corrupt"):
        make_runner(cfg, run).run()
    ck.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=str(ck)):
        load_checkpoint(ck)


def test_a_budget_below_one_update_says_what_it_runs(tmp_path, capsys):
    r = make_runner(tiny_cfg(["scale.total_steps=1"]), tmp_path / "one")
    assert [st.updates for st in r.stages] == [1]
    assert "note: scale.total_steps=1 is less than whole updates allow; running 96 env steps" \
        in capsys.readouterr().out  # 12 envs x 8 steps


def test_resume_refuses_changed_settings_but_takes_a_longer_budget(tmp_path):
    run = tmp_path / "run"
    make_runner(tiny_cfg([STEPS3]), run).run()
    for extra, change in ((["ppo.lr=0.01"], "ppo.lr: 0.0003 -> 0.01"),
                          (["method=no_distill"], "method.name: 'auxdistill' -> 'no_distill'"),
                          (["scale.envs_per_task=1"], "scale.envs_per_task: 2 -> 1"),
                          (["world.open_grasp_rule=any_grasp"], "world.open_grasp_rule: 'first_grasp' -> 'any_grasp'")):
        with pytest.raises(CheckpointError, match="trained with other settings") as err:
            make_runner(tiny_cfg([STEPS3, *extra]), run).run()
        assert change in str(err.value) and "give a new hydra.run.dir" in str(err.value)
        assert read_status(run)["status"] == "completed"  # refused before anything is written
    # 3 -> 5 updates (a budget change) in passes of 2 envs (the same update in less memory)
    longer = make_runner(tiny_cfg(["scale.total_steps=480", "ppo.micro_batch_envs=2"]), run)
    longer.run()
    assert longer.update == 5


def test_resume_refuses_another_process_count_or_state_layout(tmp_path):
    """The update plan, lr schedule and budget are per process count: a checkpoint saved by 2
    ranks does not resume on 1 (one that does not say, from older versions, still resumes). Nor
    does a policy trained on another state layout (tasks.api.STATE_VERSION)."""
    from auxdistill.checkpoint import save_checkpoint

    run = tmp_path / "run"
    make_runner(tiny_cfg([STEPS3]), run).run()
    ck_path = run / "checkpoints" / "last.pt"
    ck = load_checkpoint(ck_path)
    assert ck["world_size"] == 1
    save_checkpoint(ck_path, {**ck, "world_size": 2})
    with pytest.raises(CheckpointError, match=r"written by 2 data-parallel process\(es\), this run has 1"):
        make_runner(tiny_cfg(["scale.total_steps=480"]), run).run()
    save_checkpoint(ck_path, {**ck, "world_size": 1, "state_version": 1})  # holding: the object only
    with pytest.raises(CheckpointError, match="trained on state observations v1.*use a new run directory"):
        make_runner(tiny_cfg(["scale.total_steps=480"]), run).run()
    ck.pop("world_size")
    save_checkpoint(ck_path, ck)
    longer = make_runner(tiny_cfg(["scale.total_steps=480"]), run)
    longer.run()
    assert longer.update == 5


def test_scenes_are_rebuilt_every_k_updates_with_fresh_episodes(tmp_path, monkeypatch):
    """sim.rebuild_every=2 over 5 updates: a rebuild before updates 2 and 4 (not at the start,
    whose episodes are fresh), each starting every slot's episode and LSTM state anew."""
    from auxdistill.envs.toy import ToyTaskEnv

    resets = []
    reset = ToyTaskEnv.reset

    def logged_reset(self, seed=None, options=None):
        resets.append((runner.update, dict(options or {})))
        return reset(self, seed=seed, options=options)

    monkeypatch.setattr(ToyTaskEnv, "reset", logged_reset)
    runner = make_runner(tiny_cfg(["scale.total_steps=480", "sim.rebuild_every=2"]), tmp_path / "run")
    storage_starts, initial_state = [], []
    original = runner._rollout

    def rollout():
        original()
        storage_starts.append(runner.storage.starts[0].clone())
        initial_state.append(float(runner.storage.h0.abs().sum() + runner.storage.c0.abs().sum()))

    runner._rollout = rollout
    runner.run()
    train = [(u, o) for u, o in resets if u < 5]  # the final evaluation resets its own envs
    assert train == [(0, {}), (2, {"rebuild": True}), (4, {"rebuild": True})]
    assert [bool(s.all()) for s in storage_starts] == [True, False, True, False, True]
    assert [h == 0 for h in initial_state] == [True, False, True, False, True]  # LSTM state anew


def test_metrics_log_truncation_keeps_the_checkpointed_updates(tmp_path):
    from auxdistill.rundir import MetricsLog

    log = MetricsLog(tmp_path)
    for u in (1, 2, 3):
        log.write({"update": u, "x": float(u)})
    with open(log.path, "a") as f:
        f.write('{"update": 4, "x"')  # a line cut by a kill
    log.truncate_after(2)
    assert [json.loads(line)["update"] for line in log.path.read_text().splitlines()] == [1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.jsonl"]  # no temp file left


def test_a_checkpoint_from_before_a_new_config_key_resumes_under_its_default():
    """A key added to the schema later (task.kinds, say) is missing from older checkpoints: it
    compares as its default, which keeps the old behaviour, while a real change is still seen."""
    from auxdistill.resume import config_changes, with_schema_defaults

    new = with_schema_defaults({"task": {"name": "rearrange"}})
    old = {k: v for k, v in new.items()}
    old["task"] = {k: v for k, v in new["task"].items() if k not in ("kinds", "eval_easy_hard")}
    assert config_changes(old, new) != []  # as stored, the missing keys look like changes
    assert config_changes(with_schema_defaults(old), new) == []
    old["task"]["receptacles"] = ["open", "fridge"]
    assert config_changes(with_schema_defaults(old), new) == [
        "task.receptacles: ['open', 'fridge'] -> ['open', 'fridge', 'cabinet']"]


def test_a_checkpoint_from_before_the_kl_reduction_key_ran_the_full_kl():
    """method.distill_kl_reduction came with the default "sum" (the full KL, what ran before it);
    the default is now "mean", so a checkpoint without the key must compare as "sum", not resume
    silently under the other normalisation."""
    from omegaconf import OmegaConf

    from auxdistill.config.schema import TrainConfig
    from auxdistill.resume import config_changes, with_schema_defaults

    new = OmegaConf.to_container(OmegaConf.structured(TrainConfig))  # a run of today's defaults
    assert new["method"]["distill_kl_reduction"] == "mean"
    old = {**new, "method": {k: v for k, v in new["method"].items() if k != "distill_kl_reduction"}}
    assert config_changes(with_schema_defaults(old), new) == ["method.distill_kl_reduction: 'sum' -> 'mean'"]
    assert "distill_kl_reduction" not in old["method"]  # the stored config is not modified


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_tiny_run_on_cuda(tmp_path):
    cfg = tiny_cfg([STEPS3, "sim.device=cuda", "obs=depth", "obs.camera_size=16"])
    r = make_runner(cfg, tmp_path / "cuda")
    r.run()
    assert next(r.model.parameters()).is_cuda and r.update == 3


def test_runner_takes_an_env_object(tmp_path):
    """Dependency injection: any object following tasks/api.py can be trained on directly."""
    from auxdistill.envs.toy import ToyTaskEnv
    from auxdistill.runner import EnvBuilders, Runner, RunnerConfig, RunOptions

    cfg = tiny_cfg([STEPS3, "method=monolithic", "aux=none", "task=pick"])
    env = ToyTaskEnv(["FetchPick-v0"], [0] * 2, [0] * 2, cfg.task.max_tasks)
    r = Runner(RunnerConfig(task=cfg.task, aux=cfg.aux, method=cfg.method, policy=cfg.policy, ppo=cfg.ppo,
                            scale=cfg.scale, seed=0), EnvBuilders(env), tmp_path / "obj",
               options=RunOptions(record_rerun=False))
    r.run()
    assert r.update == 288 // (2 * 8)
