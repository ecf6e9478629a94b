"""The production env path: auxdistill.envs.make_env -> tasks.multitask.make_multitask_env (CPU
worker pool), exercised with the world's deterministic test envs (tasks/testing.py) because the
trainer must not depend on ManiSkill scenes for its own tests."""
import json

import pytest

from tests.trainer.conftest import make_runner, params, pool_cfg, same_params


@pytest.mark.slow
def test_runner_trains_on_the_cpu_worker_pool(tmp_path):
    cfg = pool_cfg()
    r = make_runner(cfg, tmp_path / "a")
    results = r.run()
    assert r.update == 2 and r.env_steps == 48
    assert results["eval"]["all"]["episodes"] == 2
    rows = [json.loads(l) for l in (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()]
    assert any("train/return/aux_b" in row for row in rows)
    picked = [row[k] for row in rows for k in ("train/picked/main", "train/picked/aux_b") if k in row]
    assert picked and all(0.0 <= v <= 1.0 for v in picked)
    r2 = make_runner(cfg, tmp_path / "b")
    r2.run()
    assert same_params(params(r.model), params(r2.model))  # the pool is deterministic too


@pytest.mark.slow
def test_curriculum_second_stage_uses_a_fresh_onehot_on_the_pool(tmp_path):
    cfg = pool_cfg({"name": "rl_curriculum", "distill_coef": 0.0, "curriculum_aux_fraction": 0.4})
    cfg.scale.total_steps = 96
    r = make_runner(cfg, tmp_path / "c")
    r.run()
    assert r.stage == 1 and r.eval_onehot == 2
