"""End to end: a tiny real multirun of sweeps/table4_lambda (two lambda values, one seed,
scale=smoke) through the joblib launcher (hydra/launcher=parallel) with the real trainer, then
auxdistill-tables: a Table 4 with exactly those rows and the learning-curve figures.

The toy-env variant needs only the trainer (sim.toy_env=true replaces the ManiSkill envs by their
toy twins); the ManiSkill variant also needs the world's envs registered. Both are in-tree, so
neither is ever a reason to skip."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def _require_world_envs():
    import gymnasium as gym

    import tasks.world_envs  # noqa: F401  (registers the envs; an ImportError here is a failure)

    missing = [e for e in ("FetchRearrange-v0", "FetchPick-v0", "FetchPlace-v0", "FetchOpenFridge-v0",
                           "FetchPickFromFridge-v0") if e not in gym.registry]
    assert not missing, f"the world's ManiSkill envs are not registered: {missing}"


def _sweep_then_tables(tmp_path: Path, *extra: str):
    cmd = [str(BIN / "auxdistill-train"), "-m", "+sweep=table4_lambda", "scale=smoke", "seed=0",
           "method.distill_coef=0.05,0.1", "hydra/launcher=parallel", "progress_bar=false",
           "record_rerun=false", *extra]
    train = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert train.returncode == 0, train.stdout[-3000:] + train.stderr[-3000:]
    sweep_dir = tmp_path / "results" / "table4_lambda"
    for variant in ("lambda0.05", "lambda0.1"):
        run_dir = sweep_dir / variant / "seed0"
        for name in ("status.json", "eval.json", "metrics.jsonl", ".hydra/config.yaml"):
            assert (run_dir / name).is_file(), f"{run_dir / name} missing"
    tables = subprocess.run([str(BIN / "auxdistill-tables"), "sweep=table4_lambda"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert tables.returncode == 0, tables.stderr
    assert "warning" not in tables.stderr, tables.stderr
    md = (tmp_path / "results" / "tables" / "table4.md").read_text()
    rows = {line.split(" | ")[0][2:]: line for line in md.splitlines() if line.startswith("| λ=")}
    # every lambda of the sweep file has a row; the two not run are marked missing
    assert list(rows) == ["λ=0.01", "λ=0.05", "λ=0.1", "λ=0.5", "λ=1.0"]
    assert all(rows[k].count("(n=1)") == 6 for k in ("λ=0.05", "λ=0.1")), rows
    assert all(rows[k].count("– (n=0, 1 missing)") == 6 for k in ("λ=0.01", "λ=0.5", "λ=1.0")), rows
    assert (tmp_path / "results" / "tables" / "table4.tex").is_file()
    figure = tmp_path / "results" / "figures" / "table4_lambda_main_success.png"
    assert figure.is_file() and figure.read_bytes().startswith(b"\x89PNG"), tables.stdout


@pytest.mark.slow
def test_sweep_to_table_with_toy_envs(tmp_path):
    _sweep_then_tables(tmp_path, "sim.toy_env=true")


@pytest.mark.slow
def test_sweep_to_table_with_maniskill_envs(tmp_path):
    _require_world_envs()
    _sweep_then_tables(tmp_path)
