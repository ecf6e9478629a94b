"""The benchmark command runs end to end at a tiny size and writes its JSON (numbers not asserted:
speed is measured by benchmarks, never by tests)."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]


def test_bench_runs_and_writes_every_measurement(tmp_path):
    name = "pytest_smoke"
    out = ROOT / "results" / "bench" / f"{name}.json"
    out.unlink(missing_ok=True)
    proc = subprocess.run(
        [sys.executable, "-m", "auxdistill.bench.app", f"name={name}", "env_steps=5",
         "depth_steps=0", "tasks=[FetchRearrange-v0]", "multitask_steps=3", "train_updates=2",
         "update_repeats=1", "~update_cases.cpu_state", "~update_cases.depth_64",
         "train_overrides=['scale=smoke','ppo.rollout_steps=8','scale.envs_per_task=1',"
         "'ppo.num_minibatches=1']"],
        capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    result = json.loads(out.read_text())
    whats = [r["what"] for r in result["rows"]]
    assert whats[0].startswith("PickCube-v1 state")
    assert any(w.startswith("FetchRearrange-v0 state") for w in whats)
    assert any(w.startswith("multi-task env, 6 tasks x 1") for w in whats)
    assert "training end to end (rollout + update)" in whats
    assert "update phase, AuxDistill (5 aux tasks), smoke" in whats
    for r in result["rows"]:
        assert r["value"] > 0
        if r["reference"]:
            assert r["ratio"] == r["value"] / r["reference_value"]
    assert result["memory"]["host_process_mb"] > 0
    assert "ratio" in proc.stdout and str(out.relative_to(ROOT)) in proc.stdout
    out.unlink()
