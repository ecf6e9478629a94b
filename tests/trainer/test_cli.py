"""The console entry points as a user runs them: auxdistill-train (Hydra app) and auxdistill-eval,
including a real SIGKILL mid-training followed by a resume that reaches the same parameters."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from auxdistill.checkpoint import load_checkpoint

REPO = Path(__file__).resolve().parents[2]
TRAIN = [sys.executable, "-m", "auxdistill.train"]
EVAL = [sys.executable, "-m", "auxdistill.evaluate"]
TOY = ["sim.toy_env=true", "scale=smoke", "scale.envs_per_task=2", "ppo.rollout_steps=8",
       "policy.hidden_size=16", "policy.critic_hidden=16", "progress_bar=false",
       "scale.eval_episodes=2", "scale.checkpoint_every=1", "scale.eval_every=0"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}

pytestmark = pytest.mark.slow  # every test launches the console entry points


def _train(run_dir, extra=(), **kw):
    return subprocess.run(TRAIN + TOY + [f"hydra.run.dir={run_dir}", *extra], cwd=REPO, env=ENV,
                          capture_output=True, text=True, timeout=240, **kw)


def test_train_then_eval_cli(tmp_path):
    run = tmp_path / "run"
    p = _train(run, ["scale.total_steps=288"])
    assert p.returncode == 0, p.stderr[-2000:]
    assert "success" in p.stdout  # the small success table
    for f in ("status.json", "git.json", "metrics.jsonl", "eval.json", "recording.rrd",
              ".hydra/config.yaml", "checkpoints/last.pt"):
        assert (run / f).exists(), f
    assert json.loads((run / "status.json").read_text())["status"] == "completed"
    git = json.loads((run / "git.json").read_text())
    assert set(git) == {"commit", "dirty", "diff"}
    rows = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    keys = set().union(*rows)
    for prefix in ("train/success/", "train/return/", "train/picked/", "train/failed/", "train/wrong_pick/",
                   "losses/", "time/", "eval/"):
        assert any(k.startswith(prefix) for k in keys), prefix
    assert (run / "recording.rrd").stat().st_size > 1000

    out = tmp_path / "new_dir" / "eval.json"  # a folder that does not exist yet is created
    e = subprocess.run(EVAL + [f"checkpoint={run}", "split=train", "difficulty=easy", "episodes=3",
                               f"out={out}"], cwd=REPO, env=ENV, capture_output=True, text=True,
                       timeout=120)
    assert e.returncode == 0, e.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["results"]["train"]["easy"]["episodes"] == 3
    assert set(data["results"]["train"]["easy"]) == {"success", "picked", "opened", "placed", "failed",
                                                            "wrong_pick", "episodes"}
    # both protocols in one file: sampled actions (the tables' protocol) and the action mean
    assert data["policy"] == "stochastic" and data["results_deterministic"]["train"]["easy"]["episodes"] == 3
    final = json.loads((run / "eval.json").read_text())  # the run's final evaluation holds both too
    assert final["policy"] == "stochastic" and set(final["results_deterministic"]) == {"train", "eval"}
    before = (run / "eval.json").read_text()
    e = subprocess.run(EVAL + [f"checkpoint={run}", "split=train", "difficulty=easy", "episodes=3",
                               "protocol=deterministic"], cwd=REPO, env=ENV, capture_output=True, text=True,
                       timeout=120)
    assert e.returncode == 0, e.stderr[-2000:]
    after = json.loads((run / "eval.json").read_text())
    assert after["results"] == json.loads(before)["results"]  # the sampled-action cells are kept
    assert after["results_deterministic"]["train"]["easy"]["episodes"] == 3
    assert not (run / "eval_stochastic.json").exists()
    assert "note:" not in e.stderr
    # a policy trained on an older state layout is still evaluated, with one line saying so
    import torch

    from auxdistill.checkpoint import save_checkpoint

    ck_path = run / "checkpoints" / "last.pt"
    ck = torch.load(ck_path, weights_only=False)
    ck.pop("state_version")
    save_checkpoint(ck_path, ck)
    e = subprocess.run(EVAL + [f"checkpoint={run}", "split=train", "difficulty=easy", "episodes=1",
                               f"out={tmp_path / 'old.json'}"], cwd=REPO, env=ENV, capture_output=True,
                       text=True, timeout=120)
    assert e.returncode == 0, e.stderr[-2000:]
    assert "state observations v1 (holding = the object only); this code's are v3" in e.stderr


def test_a_refused_resume_leaves_the_run_as_it_was(tmp_path):
    """Re-launching a finished run with changed settings, or with resume=never, is refused with
    one line and touches neither its status (the tables would drop a failed run) nor its config
    (Hydra rewrites .hydra/config.yaml at launch: the checkpoint's is put back) nor its log."""
    import yaml

    run = tmp_path / "run"
    assert _train(run, ["scale.total_steps=288"]).returncode == 0
    log = (run / "metrics.jsonl").read_text()
    git_written = (run / "git.json").stat().st_mtime_ns
    for extra, message in ((["ppo.lr=0.001"], "trained with other settings (ppo.lr: 0.0003 -> 0.001)"),
                           (["resume=never"], "resume=never, but")):
        p = _train(run, ["scale.total_steps=288", *extra])
        assert p.returncode == 1 and p.stderr.startswith("training stopped: ") and message in p.stderr, p.stderr
        assert p.stderr.strip().count("\n") == 0
        assert json.loads((run / "status.json").read_text())["status"] == "completed"
        assert yaml.safe_load((run / ".hydra" / "config.yaml").read_text())["ppo"]["lr"] == 0.0003
        assert (run / "metrics.jsonl").read_text() == log
        assert (run / "git.json").stat().st_mtime_ns == git_written  # the run's provenance stays


def test_bad_config_is_one_line_exit_2(tmp_path):
    p = _train(tmp_path / "x", ["method.distill_coef=-1"])
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "distill_coef" in p.stderr
    e = subprocess.run(EVAL + ["checkpoint=/nonexistent"], cwd=REPO, env=ENV, capture_output=True,
                       text=True, timeout=60)
    assert e.returncode == 2 and "does not exist" in e.stderr


def test_eval_corrupt_checkpoint_exit_2(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"\x00garbage")
    e = subprocess.run(EVAL + [f"checkpoint={bad}"], cwd=REPO, env=ENV, capture_output=True,
                       text=True, timeout=60)
    assert e.returncode == 2 and "corrupt" in e.stderr


def test_sigkill_then_resume_reaches_identical_parameters(tmp_path):
    steps = ["scale.total_steps=1920"]  # 20 updates of 12 envs x 8 steps
    ref = tmp_path / "ref"
    p = _train(ref, steps)
    assert p.returncode == 0, p.stderr[-2000:]

    run = tmp_path / "killed"
    # the child kills itself with SIGKILL right after its 3rd checkpoint, far from the 20 updates
    killed = subprocess.run([sys.executable, "-m", "tests.trainer.kill_after_checkpoint", "3", *TOY, *steps,
                             f"hydra.run.dir={run}"], cwd=REPO, env=ENV, capture_output=True, text=True,
                            timeout=240)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert load_checkpoint(run / "checkpoints" / "last.pt")["update"] == 3
    assert json.loads((run / "status.json").read_text())["status"] == "running"  # no clean exit
    p2 = _train(run, steps)  # same command and run dir: resume=auto
    assert p2.returncode == 0, p2.stderr[-2000:]
    assert "resumed from" in p2.stdout
    a, b = load_checkpoint(ref), load_checkpoint(run)
    assert a["update"] == b["update"] == 20
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
