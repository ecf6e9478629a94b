"""git.json, a run's code version: other runs' outputs under results/ in the same checkout are not
code, and change neither `dirty` nor the recorded diff; a change to code does."""
import json
import subprocess

from auxdistill.rundir import write_git


def _git(repo, *args):
    subprocess.run(["git", *args], cwd=repo, check=True, capture_output=True)


def test_only_code_changes_make_a_run_dirty(tmp_path):
    repo = tmp_path / "repo"
    (repo / "results" / "old_run").mkdir(parents=True)
    (repo / "code.py").write_text("x = 1\n")
    (repo / "results" / "old_run" / "metrics.jsonl").write_text("{}\n")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    run = tmp_path / "run"
    run.mkdir()

    (repo / "results" / "old_run" / "metrics.jsonl").write_text('{"step": 1}\n')  # a resumed run's output
    write_git(run, repo)
    record = json.loads((run / "git.json").read_text())
    assert record["commit"] and not record["dirty"] and record["diff"] == ""

    (repo / "code.py").write_text("x = 2\n")
    write_git(run, repo)
    record = json.loads((run / "git.json").read_text())
    assert record["dirty"] and "code.py" in record["diff"] and "metrics.jsonl" not in record["diff"]
