"""Results you can trust (issue 20): stray files hide no run, every variant of a sweep keeps its
row with its failed / running / missing seeds named, damaged cells are named, stale tables go,
unwritable outputs give one line and nothing half-written, the tables show the paper's
evaluation protocol (the action mean as a labelled second number), and the scan is linear."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from auxdistill.tables.cli import TablesConfig, main, run
from auxdistill.tables.layouts import TABLES
from auxdistill.tables.collect import scan
from auxdistill.tables.plan import sweep_plan, table_plan

from .rundirs import eval_results, make_run

T1, T4 = "table1_methods", "table4_lambda"


def _t4(root: Path, variant: str, value: float, **kw) -> Path:
    return make_run(root, T4, variant, 0, eval_results({d: value for d in ("all", "easy", "hard")}), **kw)


def test_stray_files_hide_no_runs(tmp_path):
    """A stray eval.json in a sweep folder (what auxdistill-eval of a loose .pt wrote) and a stray
    metrics.jsonl at the root made the scanner take those folders for runs and stop below them."""
    for seed in range(3):
        make_run(tmp_path, T1, "auxdistill", seed, eval_results({"all": 0.5, "easy": 0.5, "hard": 0.5}))
    (tmp_path / T1 / "eval.json").write_text(json.dumps({"step": 1, "results": {}}))
    (tmp_path / "metrics.jsonl").write_text('{"step": 1}\n')
    found = scan(tmp_path)
    assert [(r.variant, r.seed) for r in found.runs] == [("auxdistill", 0), ("auxdistill", 1), ("auxdistill", 2)]
    assert found.warnings == []


def test_a_run_inside_a_run_directory_is_found(tmp_path):
    outer = make_run(tmp_path, T4, "lambda0.1", 0, eval_results({"all": 0.1}))
    make_run(outer, T4, "lambda0.5", 0, eval_results({"all": 0.5}))
    assert {r.variant for r in scan(tmp_path).runs} == {"lambda0.1", "lambda0.5"}


def test_every_variant_of_the_sweep_keeps_its_row(tmp_path):
    """Table 4 runs one seed per lambda: a failed job used to remove its row."""
    _t4(tmp_path, "lambda0.1", 0.2)
    make_run(tmp_path, T4, "lambda0.5", 0, None, status="failed", error="RuntimeError: boom")
    make_run(tmp_path, T4, "lambda1.0", 0, None, status="running")
    assert main([f"results={tmp_path}", "figures=false"]) == 0
    md = (tmp_path / "tables" / "table4.md").read_text()
    rows = {line.split(" | ")[0][2:]: line for line in md.splitlines() if line.startswith("| λ=")}
    assert list(rows) == ["λ=0.01", "λ=0.05", "λ=0.1", "λ=0.5", "λ=1.0"]
    assert rows["λ=0.5"].startswith("| λ=0.5 | – (n=0, 1 failed) |")
    assert rows["λ=1.0"].startswith("| λ=1.0 | – (n=0, 1 running) |")
    assert rows["λ=0.01"].startswith("| λ=0.01 | – (n=0, 1 missing) |")
    assert rows["λ=0.1"].startswith("| λ=0.1 | **20.0** (n=1) |")
    tex = (tmp_path / "tables" / "table4.tex").read_text()
    assert r"- {\tiny (0; 1 failed)}" in tex


def test_a_failed_seed_with_numbers_elsewhere_is_not_marked(tmp_path):
    _t4(tmp_path, "lambda0.1", 0.2)
    make_run(tmp_path / "runs", T4, "lambda0.1", 0, None, status="failed", error="x")
    (row,) = [line for line in _table4(tmp_path).splitlines() if line.startswith("| λ=0.1 ")]
    assert "failed" not in row


def _table4(root: Path, *args: str) -> str:
    assert main([f"results={root}", "figures=false", *args]) == 0
    return (root / "tables" / "table4.md").read_text()


@pytest.mark.parametrize("value,shown", [
    (float("nan"), "nan"), (None, "None"), ("0.5", "'0.5'"), (float("inf"), "inf"),
])
def test_unreadable_values_are_named_not_dropped(tmp_path, capsys, value, shown):
    """NaN, null and strings were dropped without a word (the cell read – (n=0) and the bold moved)."""
    results = eval_results({"all": 0.5, "easy": 0.5, "hard": 0.5})
    results["eval"]["hard"]["success"] = value
    path = make_run(tmp_path, T4, "lambda0.1", 0, results)
    _t4(tmp_path, "lambda0.5", 0.1)
    md = _table4(tmp_path)
    err = capsys.readouterr().err
    assert f"warning: skipping {path}: malformed eval.json (eval/hard success={shown} is not a rate in [0, 1])" in err
    assert "| λ=0.1 | – (n=0, 1 unusable) |" in md


def test_a_missing_split_is_named(tmp_path, capsys):
    results = eval_results({"all": 0.5, "easy": 0.5, "hard": 0.5})
    del results["eval"]
    path = make_run(tmp_path, T4, "lambda0.1", 0, results)
    md = _table4(tmp_path)
    err = capsys.readouterr().err.splitlines()
    named = [line for line in err if str(path / "eval.json") in line]
    assert [line.split(": no ")[1].split(" cell")[0] for line in named] == ["eval/all", "eval/easy", "eval/hard"]
    assert "| λ=0.1 | **50.0** (n=1) | **50.0** (n=1) | **50.0** (n=1) | – (n=0) |" in md


def test_stale_tables_are_removed_and_named(tmp_path, capsys):
    _t4(tmp_path, "lambda0.1", 0.2)
    run(TablesConfig(results=str(tmp_path)))
    made = sorted(p.name for p in (tmp_path / "tables").iterdir()) + sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert "table4.md" in made and f"{T4}_main_success.png" not in made  # no curves: no figure
    (tmp_path / "figures" / f"{T4}_main_success.png").write_bytes(b"old")
    import shutil

    shutil.rmtree(tmp_path / T4)
    capsys.readouterr()
    run(TablesConfig(results=str(tmp_path)))
    out = capsys.readouterr().out
    assert not (tmp_path / "tables" / "table4.md").exists() and not (tmp_path / "tables" / "table4.tex").exists()
    assert not (tmp_path / "figures" / f"{T4}_main_success.png").exists()
    (line,) = [line for line in out.splitlines() if line.startswith("table 4 ")]
    assert "nothing written; removed stale" in line and "table4.md" in line and "main_success.png" in line


def test_an_unwritable_output_folder_is_one_line_and_writes_nothing(tmp_path, capsys):
    """Was a 13-16 line traceback with Table 1 written and Table 4 not."""
    make_run(tmp_path, T1, "auxdistill", 0, eval_results({"all": 0.5, "easy": 0.5, "hard": 0.5}))
    _t4(tmp_path, "lambda0.1", 0.2)
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    assert main([f"results={tmp_path}", f"figures_dir={blocker / 'figures'}"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"auxdistill-tables: cannot write {blocker / 'figures'}")
    assert not [line for line in err if "Traceback" in line]
    assert not (tmp_path / "tables").exists()  # no half-written set of tables
    assert not list(tmp_path.rglob("*.tmp*"))


def test_the_tables_show_sampled_actions_and_label_the_action_mean(tmp_path, capsys):
    sampled = eval_results({d: 0.6 for d in ("all", "easy", "hard")})
    mean = eval_results({d: 0.2 for d in ("all", "easy", "hard")})
    both = make_run(tmp_path, T4, "lambda0.1", 0, sampled)
    data = json.loads((both / "eval.json").read_text())
    (both / "eval.json").write_text(json.dumps({**data, "results_deterministic": mean}))
    old = make_run(tmp_path, T4, "lambda0.5", 0, mean, policy=None)  # before both protocols were kept
    md = _table4(tmp_path)
    err = capsys.readouterr().err
    assert "| λ=0.1 | **60.0** (n=1) |" in md
    assert "| λ=0.5 | 20.0 (n=1, 1 action mean) |" in md
    assert f"warning: {old / 'eval.json'} holds no stochastic evaluation" in err
    assert "sampled actions, the noise seeded from the episode" in md
    det = _table4(tmp_path, "protocol=deterministic")
    assert "| λ=0.1 | **20.0** (n=1) |" in det and "| λ=0.5 | **20.0** (n=1) |" in det
    two = _table4(tmp_path, "protocol=both")
    lines = two.splitlines()
    i = lines.index(next(line for line in lines if line.startswith("| λ=0.1 |")))
    assert lines[i + 1].startswith("| λ=0.1 (action mean) | 20.0 (n=1) |")  # labelled, never bold


def test_an_old_eval_stochastic_json_gives_the_sampled_numbers(tmp_path, capsys):
    old = make_run(tmp_path, T4, "lambda0.1", 0, eval_results({d: 0.2 for d in ("all", "easy", "hard")}), policy=None)
    (old / "eval_stochastic.json").write_text(json.dumps(
        {"step": 100, "policy": "stochastic", "results": eval_results({d: 0.7 for d in ("all", "easy", "hard")})}))
    md = _table4(tmp_path)
    assert "| λ=0.1 | **70.0** (n=1) |" in md and "holds no stochastic" not in capsys.readouterr().err


def test_the_galactic_sweep_fills_its_row_of_table_1(tmp_path, capsys):
    """Its runs (sweep table1_galactic: trained on the twin, evaluated in physx) carry Table 1's
    sweep name; trained on easy episodes only, they fill the Easy columns without a warning about
    the others, and the seeds its sweep file plans but no run has are named."""
    make_run(tmp_path, T1, "auxdistill", 0, eval_results({d: 0.4 for d in ("all", "easy", "hard")}))
    make_run(tmp_path, T1, "galactic", 0, eval_results({"easy": 0.3}, {"easy": 0.2}), difficulty="easy")
    assert main([f"results={tmp_path}", "figures=false", f"sweep={T1}"]) == 0
    md = (tmp_path / "tables" / "table1.md").read_text()
    (row,) = [line for line in md.splitlines() if line.startswith("| Galactic |")]
    cells = [c.strip() for c in row.strip("|").split("|")][1:]
    assert cells == ["– (n=0, 2 missing)", "30.0 (n=1, 2 missing)", "– (n=0, 2 missing)",
                     "– (n=0, 2 missing)", "20.0 (n=1, 2 missing)", "– (n=0, 2 missing)"]
    assert "galactic" not in capsys.readouterr().err


def test_the_galactic_jobs_train_on_the_twin_and_evaluate_in_physx():
    from auxdistill.config.store import compose_config

    for scale, backend in (("cpu", "physx_cpu"), ("paper", "physx_cuda")):
        cfg = compose_config(["+sweep=table1_galactic", f"scale={scale}", "seed=1"], return_hydra_config=True)
        assert (cfg.sweep, cfg.variant, cfg.method.name, cfg.task.difficulty) == (T1, "galactic", "monolithic", "easy")
        assert (cfg.sim.train_backend, cfg.sim.backend) == ("kinematic", backend)
        assert (cfg.hydra.sweep.dir, cfg.hydra.sweep.subdir) == (f"results/{T1}", "galactic/seed1")


def test_the_sweep_plans_match_the_sweep_files():
    """The rows a table must show are read from its sweep file; Hydra's composition of each
    job agrees with that reading."""
    from auxdistill.config.store import compose_config

    expected = {
        T1: ("auxdistill", "no_distill", "monolithic", "rl_curriculum"),
        "table2_aux_sets": ("fridge_all", "fridge_no_pick_from_fridge", "fridge_no_open_fridge", "fridge_no_pick"),
        "table3_category_pick": ("auxdistill", "monolithic", "no_distill", "rl_curriculum"),
        T4: ("lambda0.01", "lambda0.05", "lambda0.1", "lambda0.5", "lambda1.0"),
    }
    import yaml

    from auxdistill.config.store import SWEEPS_DIR
    from auxdistill.tables.layouts import canonical_variant

    for sweep, variants in expected.items():
        assert table_plan(TABLES[sweep]).variants == variants + (("galactic",) if sweep == T1 else ())
        plan = sweep_plan(sweep)
        assert plan.variants == variants
        assert plan.seeds == ((0, 1, 2) if sweep in (T1, "table3_category_pick") else (0,))
        params = yaml.safe_load((SWEEPS_DIR / f"{sweep}.yaml").read_text())["hydra"]["sweeper"]["params"]
        key = next(k for k in params if k != "seed")
        for option, variant in zip(str(params[key]).split(","), variants):
            cfg = compose_config([f"+sweep={sweep}", f"{key}={option}"])
            assert canonical_variant(sweep, str(cfg.variant)) == variant


def test_the_scan_reads_a_fixed_number_of_files_per_run(tmp_path):
    """The work is linear in the run directories (timed by scripts/bench_tables.py)."""
    def reads(n):
        root = tmp_path / str(n)
        for i in range(n):
            make_run(root, T4, f"lambda{i}", 0, eval_results({"all": 0.5}), metrics=[{"step": 1}])
        return scan(root).files_read

    assert reads(10) == 30 and reads(40) == 120  # config, status, eval; metrics only for figures


def test_a_fresh_clone_tabulates_without_warnings(capsys):
    """The committed learning-benchmark folder (a metrics.jsonl of a run, no run directory) was
    warned about as an incomplete run on every call."""
    repo_results = Path(__file__).resolve().parents[2] / "results"
    result = scan(repo_results, known_sweeps=set(TABLES))  # as auxdistill-tables scans
    assert result.warnings == []
    # the learning benchmark's finished runs belong to no sweep: ignored, not warned about
    assert result.ignored_sweeps.get("default", 0) >= 2
