"""Failure handling through real Hydra multiruns (basic and joblib launchers) of a tiny stand-in
task that follows the run-directory contract: one failing job does not stop the others, its
failure is in its status.json, and auxdistill-tables skips it with a warning. Also the status
helpers and the sweeps ConfigSource on their own."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hydra.core.object_type import ObjectType

from auxdistill.rundir import (FAILED, StatusError, read_status, record_status,
                               write_status)
from auxdistill.tables.cli import main as tables_main

APP = '''
import json, sys
from pathlib import Path
import hydra
from hydra.core.hydra_config import HydraConfig
from auxdistill.rundir import record_status

@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg):
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with record_status(run_dir, reraise={reraise}) as status:
        if cfg.method.distill_coef == 0.5:
            raise RuntimeError("boom at lambda 0.5")
        status.steps = 10
        cells = {{d: {{"success": cfg.method.distill_coef, "episodes": 2}} for d in ("all", "easy", "hard")}}
        (run_dir / "eval.json").write_text(json.dumps({{"step": 10, "checkpoint": "", "policy": "stochastic", "results": {{"train": cells, "eval": cells}}}}))
        (run_dir / "metrics.jsonl").write_text(json.dumps({{"step": 10, "train/success/rearrange": 0.1}}) + "\\n")

if __name__ == "__main__":
    main()
'''

CONFIG = '''
sweep: table4_lambda
variant: lambda${method.distill_coef}
seed: 0
task: {name: rearrange}
method: {distill_coef: 0.1}
hydra:
  sweep:
    dir: results/${sweep}
    subdir: ${variant}/seed${seed}
  callbacks:
    run_status:
      _target_: auxdistill.rundir.StatusCallback
'''


# the guarded launchers of conf/hydra/launcher/, as the trainer's config selects them
GUARDED = {
    "guarded_basic": "_target_: hydra_plugins.auxdistill_launchers.launchers.GuardedBasicLauncher\n",
    "guarded_joblib": ("defaults:\n  - joblib\n_target_: "
                       "hydra_plugins.auxdistill_launchers.launchers.GuardedJoblibLauncher\nn_jobs: 2\n"),
}


def _app(tmp_path: Path, reraise: str) -> Path:
    (tmp_path / "conf" / "hydra" / "launcher").mkdir(parents=True)
    (tmp_path / "conf" / "config.yaml").write_text(CONFIG)
    for name, text in GUARDED.items():
        (tmp_path / "conf" / "hydra" / "launcher" / f"{name}.yaml").write_text(text)
    (tmp_path / "app.py").write_text(APP.format(reraise=reraise))
    return tmp_path / "app.py"


def _multirun(tmp_path, app, *extra):
    return subprocess.run([sys.executable, str(app), "-m", "method.distill_coef=0.1,0.5,1.0", *extra],
                          cwd=tmp_path, capture_output=True, text=True, timeout=240)


LAUNCHERS = [[], ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], ["hydra/launcher=guarded_basic"],
             ["hydra/launcher=guarded_joblib"]]


@pytest.mark.slow
@pytest.mark.parametrize("launcher", LAUNCHERS, ids=["basic", "joblib", "guarded_basic", "guarded_joblib"])
def test_a_failing_job_does_not_stop_the_sweep(tmp_path, launcher, capsys):
    app = _app(tmp_path, reraise="None")
    out = _multirun(tmp_path, app, *launcher)
    # every job ran, then the multirun exits 1 (it exited 0, so a chain of sweeps went on unaware)
    assert out.returncode == 1, out.stderr
    sweep = tmp_path / "results" / "table4_lambda"
    assert read_status(sweep / "lambda0.1" / "seed0")["status"] == "completed"
    assert read_status(sweep / "lambda1.0" / "seed0")["status"] == "completed"
    failed = read_status(sweep / "lambda0.5" / "seed0")
    assert failed == {"status": FAILED, "error": "RuntimeError: boom at lambda 0.5", "steps": 0}
    assert "1 job(s) of the multirun failed:" in out.stderr  # the callback's summary at the end
    assert f"{sweep / 'lambda0.5' / 'seed0'}: RuntimeError: boom at lambda 0.5" in out.stderr
    # the table script sees the two good jobs and names the failed one, in the log and in its row
    tables_main([f"results={tmp_path / 'results'}", "sweep=table4_lambda"])
    err = capsys.readouterr().err
    assert f"skipping {sweep / 'lambda0.5' / 'seed0'}: failed (RuntimeError: boom at lambda 0.5)" in err
    md = (tmp_path / "results" / "tables" / "table4.md").read_text()
    assert "| λ=0.1 | 10.0 (n=1)" in md and "| λ=1.0 | **100.0** (n=1)" in md
    assert "| λ=0.5 | – (n=0, 1 failed) |" in md


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["guarded_basic", "guarded_joblib"])
def test_a_job_that_cannot_start_fails_alone(tmp_path, launcher):
    """A job folder Hydra cannot create (here a file in its place) ended the whole multirun with
    a long traceback; later jobs never ran and nothing was recorded."""
    app = _app(tmp_path, reraise="None")
    sweep = tmp_path / "results" / "table4_lambda"
    (sweep / "lambda0.1").mkdir(parents=True)
    (sweep / "lambda0.1" / "seed0").write_text("in the way")
    out = subprocess.run([sys.executable, str(app), "-m", "method.distill_coef=0.1,1.0",
                          f"hydra/launcher={launcher}"], cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert out.returncode == 1, out.stderr
    assert read_status(sweep / "lambda1.0" / "seed0")["status"] == "completed"  # the later job ran
    assert "Traceback" not in out.stderr
    lines = [line for line in out.stderr.splitlines() if str(sweep / "lambda0.1" / "seed0") in line]
    assert lines[0].startswith(f"job {sweep / 'lambda0.1' / 'seed0'} could not start: FileExistsError")
    assert "1 job(s) of the multirun failed:" in out.stderr


@pytest.mark.slow
def test_a_sweep_without_failures_exits_0(tmp_path):
    app = _app(tmp_path, reraise="None")
    out = subprocess.run([sys.executable, str(app), "-m", "method.distill_coef=0.1,1.0",
                          "hydra/launcher=guarded_basic"], cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    assert "failed" not in out.stderr


@pytest.mark.slow
def test_the_callback_records_a_job_that_raised(tmp_path):
    """Without record_status (reraise=True) Hydra re-raises after the batch; the failure is still
    recorded in the run directory by the callback."""
    app = _app(tmp_path, reraise="True")
    out = _multirun(tmp_path, app)
    assert out.returncode != 0
    assert read_status(tmp_path / "results" / "table4_lambda" / "lambda0.5" / "seed0")["status"] == FAILED


def test_record_status(tmp_path):
    with record_status(tmp_path / "ok", reraise=True) as status:
        assert read_status(tmp_path / "ok")["status"] == "running"
        status.steps = 42
    assert read_status(tmp_path / "ok") == {"status": "completed", "error": None, "steps": 42}
    with pytest.raises(ValueError):
        with record_status(tmp_path / "bad", reraise=True):
            raise ValueError("x")
    assert read_status(tmp_path / "bad")["error"] == "ValueError: x"
    with record_status(tmp_path / "quiet", reraise=False) as status:  # a multirun job
        raise KeyError("k")
    assert status.failed and read_status(tmp_path / "quiet")["status"] == FAILED
    with pytest.raises(SystemExit):
        with record_status(tmp_path / "exit", reraise=False):
            sys.exit(3)
    assert read_status(tmp_path / "exit")["status"] == FAILED


def test_an_explained_failure_is_logged_without_its_traceback(tmp_path, caplog, capsys):
    for name, explained in (("unexpected", ()), ("explained", (FileNotFoundError,))):
        caplog.clear()
        with record_status(tmp_path / name, reraise=False, explained=explained) as status:
            raise FileNotFoundError(f"no skills for {name}")
        assert status.failed and read_status(tmp_path / name)["error"] == f"FileNotFoundError: no skills for {name}"
        assert f"failed: FileNotFoundError: no skills for {name}" in capsys.readouterr().err
        assert ("Traceback" in caplog.text) == (not explained)


def test_read_status_rejects_bad_files(tmp_path):
    with pytest.raises(StatusError, match="no status.json"):
        read_status(tmp_path)
    (tmp_path / "status.json").write_text("{")
    with pytest.raises(StatusError, match="corrupt"):
        read_status(tmp_path)
    (tmp_path / "status.json").write_text(json.dumps({"status": "done"}))
    with pytest.raises(StatusError, match="malformed"):
        read_status(tmp_path)
    with pytest.raises(ValueError):
        write_status(tmp_path, "finished")


def test_sweeps_source_exposes_only_the_sweep_group():
    from hydra_plugins.auxdistill_sweeps.sweeps_source import SweepsConfigSource

    src = SweepsConfigSource("test", "auxdistill-sweeps://sweeps")
    assert src.available()
    assert src.list("", ObjectType.GROUP) == ["sweep"]
    configs = src.list("sweep", ObjectType.CONFIG)
    assert {"table1_methods", "table2_aux_sets", "table3_category_pick", "table4_lambda"} <= set(configs)
    assert "table3_category_pick" in src.list("sweep", ObjectType.GROUP)  # its variant files
    assert src.list("sweep/table3_category_pick", ObjectType.CONFIG) == [
        "auxdistill", "monolithic", "no_distill", "rl_curriculum"]
    assert src.is_config("sweep/table4_lambda") and not src.is_config("table4_lambda")
    assert not src.is_group("task") and not src.is_config("sweep/../pyproject")
    assert src.load_config("sweep/table4_lambda").header["package"] == "_global_"


@pytest.mark.parametrize("launcher", [None, "sequential", "parallel", "slurm", "slurm_local"])
def test_the_trainer_uses_the_guarded_launchers(launcher):
    from auxdistill.config.store import compose_config

    cfg = compose_config([f"hydra/launcher={launcher}"] if launcher else [], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.startswith("hydra_plugins.auxdistill_launchers.launchers.Guarded")
