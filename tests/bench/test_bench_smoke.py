"""The benchmark command runs end to end at a tiny size and writes its JSON (numbers not asserted:
speed is measured by benchmarks, never by tests)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]


@pytest.mark.slow
def test_bench_runs_and_writes_every_measurement(tmp_path):
    from tests.tasks.conftest import render_ok

    name = "pytest_smoke"
    out = ROOT / "results" / "bench" / f"{name}.json"
    out.unlink(missing_ok=True)
    depth = render_ok()  # the depth rows need a renderer (lavapipe on CPU)
    proc = subprocess.run(
        [sys.executable, "-m", "auxdistill.bench.app", f"name={name}", "env_steps=6",
         f"depth_steps={6 if depth else 0}", "tasks=[FetchRearrange-v0]", "train_rounds=2",
         "twin_steps=6", "twin_batch=4", "twin_depth_steps=6", "twin_depth_batch=2", "camera_size=16",
         "update_repeats=1", "rebuild_repeats=1", "~update_cases.cpu_state", "~update_cases.depth_64",
         "train_overrides=['scale=smoke','ppo.rollout_steps=8','scale.envs_per_task=1',"
         "'ppo.num_minibatches=1']"],
        capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["complete"] is True  # rewritten after each row, marked complete at the end
    whats = [r["what"] for r in result["rows"]]
    assert whats[0].startswith("PickCube-v1 state")
    assert any(w.startswith("FetchRearrange-v0 state") for w in whats)
    assert any(w.startswith("multi-task env, 6 tasks x 1") for w in whats)
    assert "training end to end (rollout + update)" in whats
    assert "rebuild of all 6 sub-scenes (reset, rebuild)" in whats
    assert "update phase, AuxDistill (5 aux tasks), smoke" in whats
    # the kinematic twin beside physx_cpu: state at twin_batch and at the training run's 6 envs, training
    twin = {r["what"]: r for r in result["rows"] if "kinematic twin" in r["what"]}
    assert set(twin) >= {"kinematic twin FetchRearrange-v0 state (4 sub-envs)",
                         "kinematic twin FetchRearrange-v0 state (6 sub-envs, as in training)",
                         "training end to end on the kinematic twin (state)"}
    assert twin["kinematic twin FetchRearrange-v0 state (4 sub-envs)"]["reference"] == "FetchRearrange-v0 physx_cpu"
    assert twin["kinematic twin FetchRearrange-v0 state (4 sub-envs)"]["target"] == ">= 20"
    assert twin["training end to end on the kinematic twin (state)"]["reference"] == "training on physx_cpu"
    assert twin["training end to end on the kinematic twin (state)"]["target"] == ">= 5"
    if depth:
        assert twin["kinematic twin FetchRearrange-v0 depth 16x16 (2 sub-envs)"]["reference"] == \
            "FetchRearrange-v0 physx_cpu depth"
    for r in result["rows"]:
        assert r["value"] > 0
        if r["reference"]:
            assert r["ratio"] == r["value"] / r["reference_value"]
    assert result["memory"]["host_process_mb"] > 0
    assert "ratio" in proc.stdout and str(out.relative_to(ROOT)) in proc.stdout
    out.unlink()


def test_gpu_rows_put_each_task_beside_the_reference_batch():
    """The sim=gpu rows (one physx_cuda batch per env id), run here on the single-batch wrapper
    around the CPU test envs: every task row has the reference of its own mode."""
    from omegaconf import OmegaConf

    import tasks.testing as T
    from auxdistill.bench.app import _batched_task_rows

    cfg = OmegaConf.create(dict(baseline_env=T.TEST_ENV_ID, tasks=[T.TEST_ENV_B_ID, T.TEST_ENV_ID],
                                gpu_batch=3, camera_size=8, env_steps=4, depth_steps=2))
    rows = []
    refs = _batched_task_rows(cfg, lambda what, value, unit, reference="", ref_value=None, target=None:
                              rows.append((what, value, reference, ref_value)))
    assert [r[0] for r in rows] == [f"{T.TEST_ENV_ID} state (3 sub-scenes)", f"{T.TEST_ENV_B_ID} state (3 sub-scenes)",
                                    f"{T.TEST_ENV_ID} state (3 sub-scenes)", f"{T.TEST_ENV_ID} depth 8x8 (3 sub-scenes)",
                                    f"{T.TEST_ENV_B_ID} depth 8x8 (3 sub-scenes)"]
    assert set(refs) == {"state", "depth"} and all(v > 0 for v in refs.values())
    assert rows[1][3] == refs["state"] and rows[4][3] == refs["depth"]
    assert all(r[2] == T.TEST_ENV_ID for r in rows[1:3] + rows[4:])



@pytest.mark.slow
@pytest.mark.parametrize("override,message", [
    ("train_rounds=0", "config error: train_rounds=0 must be >= 1"),
    ("tasks=[FetchRearange-v0]", "config error: unknown env ids ['FetchRearange-v0']"),
    ("+update_cases.bad=['ppo.lrr=1']", "config error: training overrides: Could not override 'ppo.lrr'"),
    pytest.param("sim=gpu", "config error: sim.backend=physx_cuda needs a CUDA GPU",
                 marks=pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="has CUDA")),
])
def test_bad_settings_stop_before_the_first_measurement(override, message):
    proc = subprocess.run([sys.executable, "-m", "auxdistill.bench.app", "name=pytest_bad", override],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2 and message in proc.stderr
    assert "steps/s" not in proc.stdout  # nothing was measured
    assert not (ROOT / "results" / "bench" / "pytest_bad.json").exists()
