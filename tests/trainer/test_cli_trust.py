"""The trainer and evaluator as a user runs them, damaged the way real clusters and people damage
runs (issue 20): a stray evaluation, a diverging run, a resume, a re-launch of a finished run, a
full disk, Hydra's own config errors, refused configs, schema nodes as options."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from .test_cli import ENV, EVAL, REPO, TOY, TRAIN, _train

pytestmark = pytest.mark.slow  # every test launches the console entry points


@pytest.fixture(scope="module")
def done_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("done") / "run"
    p = _train(run, ["scale.total_steps=288"])
    assert p.returncode == 0, p.stderr[-2000:]
    return run


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def test_eval_of_a_loose_checkpoint_needs_out(done_run, tmp_path):
    """It wrote eval.json two folders up (e.g. into a sweep folder, hiding its runs)."""
    loose = tmp_path / "sweep" / "copies" / "policy.pt"
    loose.parent.mkdir(parents=True)
    shutil.copy(done_run / "checkpoints" / "last.pt", loose)
    e = subprocess.run(EVAL + [f"checkpoint={loose}", "episodes=1"], cwd=REPO, env=ENV, capture_output=True,
                       text=True, timeout=120)
    assert e.returncode == 2
    assert "give out=" in _one_line(e.stderr)
    assert not list(tmp_path.rglob("eval*.json"))
    out = tmp_path / "elsewhere.json"
    e = subprocess.run(EVAL + [f"checkpoint={loose}", "episodes=1", f"out={out}", "protocol=stochastic"],
                       cwd=REPO, env=ENV, capture_output=True, text=True, timeout=120)
    assert e.returncode == 0, e.stderr
    assert json.loads(out.read_text())["policy"] == "stochastic"


def test_eval_help_exits_0():
    e = subprocess.run(EVAL + ["--help"], cwd=REPO, env=ENV, capture_output=True, text=True, timeout=60)
    assert e.returncode == 0 and "protocol=" in e.stdout


def test_a_completed_run_is_left_as_it_is(done_run):
    """A re-launch re-ran the final evaluation and appended a duplicate row to metrics.jsonl."""
    files = {f: (done_run / f).read_bytes() for f in ("metrics.jsonl", "eval.json", "status.json", "git.json")}
    p = _train(done_run, ["scale.total_steps=288"])
    assert p.returncode == 0, p.stderr
    assert "already completed" in p.stdout
    assert {f: (done_run / f).read_bytes() for f in files} == files


def test_a_resume_records_a_new_segment(done_run, tmp_path):
    """The resume overwrote recording.rrd, losing the curves recorded before it."""
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    before = (run / "recording.rrd").read_bytes()
    p = _train(run, ["scale.total_steps=480"])  # a longer budget: the run resumes and goes on
    assert p.returncode == 0, p.stderr[-2000:]
    assert (run / "recording.rrd").read_bytes() == before
    assert (run / "recording.1.rrd").stat().st_size > 1000


def test_a_diverging_run_is_the_nan_stop(tmp_path):
    """ppo.lr=1e9 died after 77 lines in torch's Normal, with a 2 KB tensor dump in status.json."""
    run = tmp_path / "run"
    p = _train(run, ["scale.total_steps=2000", "ppo.lr=1e9"])
    assert p.returncode == 1
    line = _one_line(p.stderr)
    assert line.startswith("training stopped: NonFiniteLossError")
    status = json.loads((run / "status.json").read_text())
    assert status["status"] == "failed" and "\n" not in status["error"] and "tensor" not in status["error"]
    assert len(status["error"]) < 300
    ck = run / "checkpoints" / "last.pt"
    if ck.exists():  # the last checkpoint holds finite parameters
        model = torch.load(ck, weights_only=False)["model"]
        assert all(torch.isfinite(v).all() for v in model.values() if v.is_floating_point())


PATCHED = """
import errno, sys, torch
{patch}
sys.argv = ["auxdistill-train", *{argv!r}]
from auxdistill.train import main
main()
"""


def _patched_train(run, patch, extra=()):
    code = PATCHED.format(patch=patch, argv=[*TOY, f"hydra.run.dir={run}", *extra])
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, env=ENV, capture_output=True, text=True,
                          timeout=240)


def test_a_full_disk_is_one_line_recorded_and_leaves_no_temp_files(tmp_path):
    """Was 90 lines, status.json left at running, .tmp<pid> files behind."""
    run = tmp_path / "run"
    patch = """
_save = torch.save
def save(obj, f, *a, **k):
    if "config" in obj and obj.get("update", 0) >= 2:  # the second checkpoint finds the disk full
        with open(f, "wb") as out:
            out.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device", str(f))
    return _save(obj, f, *a, **k)
torch.save = save
"""
    p = _patched_train(run, patch, ["scale.total_steps=480"])
    assert p.returncode == 1
    line = _one_line(p.stderr)
    assert line.startswith("training stopped: OSError: [Errno 28] No space left on device")
    status = json.loads((run / "status.json").read_text())
    assert status["status"] == "failed" and "No space left" in status["error"] and status["steps"] > 0
    assert not [p.name for p in run.rglob("*") if ".tmp" in p.name]
    assert torch.load(run / "checkpoints" / "last.pt", weights_only=False)["update"] == 1  # the last good one stays


def test_a_failure_after_a_resume_records_the_steps_made(done_run, tmp_path):
    """A failed job recorded "steps": 0 after real progress."""
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    steps = json.loads((run / "status.json").read_text())["steps"]
    patch = """
from auxdistill.runner import Runner
def rollout(self):
    raise RuntimeError("the simulator crashed")
Runner._rollout = rollout
"""
    p = _patched_train(run, patch, ["scale.total_steps=480"])
    assert p.returncode != 0
    status = json.loads((run / "status.json").read_text())
    assert status["status"] == "failed" and status["steps"] == steps > 0


@pytest.mark.parametrize("override,expected", [
    ("ppo.lrr=1", "config error: ppo.lrr=1: 'lrr' is not a key of ppo (keys: clip, "),
    ("method=fancy", "config error: method=fancy is not an option of method (options: auxdistill, monolithic, "
                     "no_distill, rl_curriculum)"),
    ("scale.total_steps=abc", "config error: scale.total_steps=abc: Value 'abc' of type 'str' could not be "
                              "converted to Integer"),
    ("method=method_schema", "config error: method=method_schema is not an option of method"),
    ("method.distill_coef=-1", "config error: method.distill_coef=-1.0 must be >= 0"),
])
def test_every_config_error_is_one_line_exit_2_and_leaves_nothing(tmp_path, override, expected):
    """Hydra's own errors took 7-15 lines with exit 1, and each refused config left a run folder
    (.hydra/ and an empty train.log) that the tables then warned about."""
    p = subprocess.run(TRAIN + TOY + [override], cwd=tmp_path, env={**ENV, "PYTHONPATH": str(REPO)},
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert _one_line(p.stderr).startswith(expected)
    assert list(tmp_path.iterdir()) == []


def test_a_refused_config_on_a_run_keeps_its_config(done_run):
    import yaml

    before = (done_run / ".hydra" / "config.yaml").read_text()
    p = _train(done_run, ["scale.total_steps=288", "method.distill_coef=-1"])
    assert p.returncode == 2
    assert (done_run / ".hydra" / "config.yaml").read_text() == before
    assert yaml.safe_load(before)["method"]["distill_coef"] == 0.1


def test_checkpoint_errors_are_short_and_say_what_to_do(done_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    p = _train(run, ["scale.total_steps=288", "ppo.lr=0.001", "ppo.epochs=3", "ppo.clip=0.3"])
    line = _one_line(p.stderr)
    assert len(line) - len(str(run)) < 200 and "new hydra.run.dir" in line
    (run / "checkpoints" / "last.pt").write_bytes(b"\x00garbage" * 100)
    p = _train(run, ["scale.total_steps=288"])
    line = _one_line(p.stderr)
    assert len(line) - len(str(run)) < 200 and "remove it" in line


def test_an_unwritable_results_folder_is_one_line(tmp_path):
    blocker = tmp_path / "results"
    blocker.write_text("a file where the results folder should be")
    p = _train(blocker / "run")
    assert p.returncode == 1
    assert _one_line(p.stderr).startswith(f"error: cannot write {blocker / 'run'}")
