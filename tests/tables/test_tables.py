"""auxdistill-tables on hand-made run directories: cells (mean, sample std, n), bold, the paper's
numbers, skipping of bad run directories, restriction to one sweep, idempotency, figures."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auxdistill.tables.cli import TablesConfig, main, run
from auxdistill.tables.collect import scan
from auxdistill.tables.figures import aggregate
from auxdistill.tables.render import Cell, build_rows
from auxdistill.tables.layouts import TABLES

from .rundirs import curve, eval_results, make_run

T4 = "table4_lambda"
T3 = "table3_category_pick"


@pytest.fixture
def results(tmp_path: Path) -> Path:
    root = tmp_path / "results"
    aux = {"pick": [0.1, 0.5, 0.9], "place": [0.0, 0.1, 0.2]}
    # lambda0.05: three seeds; seed 2 did not evaluate the hard episodes.
    for seed, (a, h) in enumerate([(0.30, 0.2), (0.36, 0.3), (0.33, None)]):
        cells = {"all": a, "easy": 0.4, **({"hard": h} if h is not None else {})}
        make_run(root, T4, "lambda0.05", seed, eval_results(cells), distill_coef=0.05,
                 metrics=curve("rearrange", [0.0, 0.1 * seed, 0.2 * seed], aux))
    # lambda0.1: two seeds; seed 2's metrics end in a half-written line (still usable).
    for seed, (a, e) in enumerate([(0.20, 0.5), (0.25, 0.6)]):
        make_run(root, T4, "lambda0.1", seed, eval_results({"all": a, "easy": e, "hard": 0.1}),
                 metrics=curve("rearrange", [0.0, 0.05, 0.1], aux))
    broken_metrics = make_run(root, T4, "lambda0.1", 2, eval_results({"all": 0.20, "easy": 0.5, "hard": 0.1}),
                              metrics=curve("rearrange", [0.0, 0.05, 0.1], aux))
    with open(broken_metrics / "metrics.jsonl", "a") as f:
        f.write('{"step": 200, "train/succ')
    # variant from the sweep's interpolation lambda${method.distill_coef}, lambda = 1.0
    make_run(root, T4, "lambda1", 0, eval_results({"all": 0.0, "easy": 0.0, "hard": 0.0}),
             variant_expr="lambda${method.distill_coef}", distill_coef=1.0)
    # bad run directories, each to be skipped with one warning line
    make_run(root, T4, "lambda0.5", 0, None, status="failed", error="RuntimeError: boom")
    make_run(root, T4, "lambda0.5", 1, eval_results({"all": 0.9}), status="running")
    make_run(root, T4, "lambda0.5", 2, eval_results({"all": 0.9}), status=None)
    bad_eval = make_run(root, T4, "lambda0.01", 0, eval_results({"all": 0.9}))
    (bad_eval / "eval.json").write_text('{"step": 10, "results": {"train": ')
    bad_cfg = make_run(root, T4, "lambda0.01", 1, eval_results({"all": 0.9}))
    (bad_cfg / ".hydra" / "config.yaml").write_text("sweep: [unclosed\n  variant: {")
    bad_status = make_run(root, T4, "lambda0.01", 2, eval_results({"all": 0.9}))
    (bad_status / "status.json").write_bytes(b"\x00\xff{")
    unknown_policy = make_run(root, T4, "lambda0.01", 3, eval_results({"all": 0.9}))
    data = json.loads((unknown_policy / "eval.json").read_text())
    (unknown_policy / "eval.json").write_text(json.dumps(dict(data, policy="fancy")))
    # Table 3: Train / Eval only
    for seed, (tr, ev) in enumerate([(0.10, 0.10), (0.14, 0.12)]):
        make_run(root, T3, "auxdistill", seed, eval_results({"all": tr}, {"all": ev}),
                 task="category_pick", aux=["coordinate_pick"])
    make_run(root, T3, "monolithic", 0, eval_results({"all": 0.08}, {"all": 0.09}),
             task="category_pick", aux=[])
    make_run(root, T3, "no_distill", 0, None, status="failed", error="ValueError: nan")
    return root


BAD = {
    f"{T4}/lambda0.5/seed0": "failed (RuntimeError: boom)",
    f"{T4}/lambda0.5/seed1": "incomplete (status running)",
    f"{T4}/lambda0.5/seed2": "incomplete (no status.json)",
    f"{T4}/lambda0.01/seed0": "corrupt eval.json",
    f"{T4}/lambda0.01/seed1": "corrupt .hydra/config.yaml",
    f"{T4}/lambda0.01/seed2": "corrupt status.json",
    f"{T4}/lambda0.01/seed3": "malformed eval.json (policy 'fancy' is not one of stochastic, deterministic)",
    f"{T3}/no_distill/seed0": "failed (ValueError: nan)",
}


def _rows(root, sweep, with_paper=False):
    spec = TABLES[sweep]
    runs = [r for r in scan(root, set(TABLES)).runs if r.sweep == sweep]
    return {r.label: r for r in build_rows(spec, runs, with_paper)}


def test_cells_are_mean_sample_std_and_n(results):
    rows = _rows(results, T4)
    assert list(rows) == ["λ=0.05", "λ=0.1", "λ=1.0"]  # paper order; bad variants absent
    train_all, train_easy, train_hard = rows["λ=0.05"].cells[:3]
    assert (train_all.mean, train_all.std, train_all.n) == pytest.approx((33.0, 3.0, 3))
    assert (train_easy.mean, train_easy.std, train_easy.n) == pytest.approx((40.0, 0.0, 3))
    # seed 2 has no hard cell: n = 2, values 20 and 30
    assert (train_hard.mean, train_hard.std, train_hard.n) == pytest.approx((25.0, math.sqrt(50), 2))
    # lambda0.1: seeds 0, 1, 2 -> 20, 25, 20
    c = rows["λ=0.1"].cells[0]
    assert (c.mean, c.std, c.n) == pytest.approx((65 / 3, math.sqrt(((20 - 65 / 3) ** 2 * 2 + (25 - 65 / 3) ** 2) / 2), 3))
    one = rows["λ=1.0"].cells[0]
    assert (one.mean, one.std, one.n) == (0.0, None, 1)


def test_best_value_per_column_is_bold(results):
    rows = _rows(results, T4)
    bold = {label: [c.bold for c in row.cells] for label, row in rows.items()}
    # columns: Train All / Easy / Hard, Eval All / Easy / Hard (eval = train in these fixtures)
    assert bold["λ=0.05"] == [True, False, True, True, False, True]
    assert bold["λ=0.1"] == [False, True, False, False, True, False]
    assert bold["λ=1.0"] == [False] * 6


def test_ties_are_all_bold():
    from auxdistill.tables.render import Row, _mark_best

    rows = [Row("a", "a", [Cell.of([50.0])]), Row("b", "b", [Cell.of([50.0])]), Row("c", "c", [Cell.of([10.0])])]
    _mark_best(rows)
    assert [r.cells[0].bold for r in rows] == [True, True, False]


def test_markdown_and_latex_files(results, capsys):
    assert main([f"results={results}"]) == 0
    md = (results / "tables" / "table4.md").read_text()
    assert "| Method | Train All | Train Easy | Train Hard | Eval All | Eval Easy | Eval Hard |" in md
    assert "| λ=0.05 | **33.0 ± 3.0** (n=3) | 40.0 ± 0.0 (n=3) | **25.0 ± 7.1** (n=2) |" in md
    assert "| λ=1.0 | 0.0 (n=1) |" in md
    assert "(paper)" not in md
    tex = (results / "tables" / "table4.tex").read_text()
    assert r"\textbf{33.0} {\scriptsize $\pm$ 3.0} {\tiny (3)}" in tex
    assert r"\textbf{$\lambda$=0.05}" in tex and r"\multicolumn{3}{c}{\textbf{Train} (Seen)}" in tex
    md3 = (results / "tables" / "table3.md").read_text()
    assert "| Method | Train (Seen) | Eval (Unseen) |" in md3
    # Table 3's sweep file runs seeds 0, 1, 2: the seeds without a run are counted as missing
    assert "| AuxDistill | **12.0 ± 2.8** (n=2, 1 missing) | **11.0 ± 1.4** (n=2, 1 missing) |" in md3
    assert "| Monolithic | 8.0 (n=1, 2 missing) | 9.0 (n=1, 2 missing) |" in md3
    assert not (results / "tables" / "table1.md").exists()  # no runs of table 1


def test_bad_run_dirs_are_skipped_with_one_warning_line_each(results, capsys):
    main([f"results={results}"])
    err = capsys.readouterr().err.strip().splitlines()
    for rel, reason in BAD.items():
        hits = [line for line in err if f"{results / rel}:" in line]
        assert len(hits) == 1, (rel, err)
        assert reason in hits[0]
    metrics_note = [line for line in err if "lambda0.1/seed2" in line]
    assert len(metrics_note) == 1 and "1 unreadable line(s) of metrics.jsonl" in metrics_note[0]
    # lambda0.05's seed 2 has no hard cells: named, one line each (issue 20 item 5)
    missing = [line for line in err if "lambda0.05/seed2/eval.json: no " in line]
    assert [m.split(": no ")[1].split(" cell")[0] for m in missing] == ["train/hard", "eval/hard"]
    assert len(err) == len(BAD) + 1 + 2


def test_with_paper_adds_labelled_paper_rows(results):
    main([f"results={results}", "with_paper=true"])
    md = (results / "tables" / "table4.md").read_text()
    lines = md.splitlines()
    ours = lines.index(next(line for line in lines if line.startswith("| λ=0.05 |")))
    assert lines[ours + 1] == "| *λ=0.05 (paper)* | 30 | 31 | 28 | 36 | 33 | 38 |"
    assert "| *λ=0.01 (paper)* | 6 | 6 | 5 | 10 | 18 | 2 |" in md  # a paper-only row
    assert "reported in the paper (tab:dist-coef)" in md
    # the paper's rows never change which of our cells is bold
    assert "| λ=0.05 | **33.0 ± 3.0** (n=3) |" in md
    md3 = (results / "tables" / "table3.md").read_text()
    assert "| *AuxDistill (paper)* | 12 ± 2 | 11 ± 1 |" in md3
    assert "| AuxDistill (No Distillation) | – (n=0, 1 failed, 2 missing) |" in md3


def test_sweep_restricts_to_one_table(results, capsys):
    main([f"results={results}", f"sweep={T4}"])
    assert (results / "tables" / "table4.md").exists()
    assert not (results / "tables" / "table3.md").exists()
    assert not list((results / "figures").glob(f"{T3}*"))
    err = capsys.readouterr().err
    assert T3 not in err and "lambda0.5/seed0" in err


def test_rerun_is_idempotent(results):
    first = run(TablesConfig(results=str(results)))
    snapshot = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in first}
    second = run(TablesConfig(results=str(results)))
    assert sorted(first) == sorted(second)
    for p in second:
        assert p.read_bytes() == snapshot[p][0], p
    for p in first:
        if p.suffix in (".md", ".tex"):
            assert p.stat().st_mtime_ns == snapshot[p][1]  # unchanged files are not rewritten
    # the outputs under results/ are not mistaken for run directories
    assert all("tables" not in str(r.path) for r in scan(results).runs)


def test_figures_are_written(results):
    written = run(TablesConfig(results=str(results), sweep=T4))
    figures = sorted(p.name for p in written if p.suffix == ".png")
    assert figures == [f"{T4}_aux_success.png", f"{T4}_main_success.png"]
    for name in figures:
        data = (results / "figures" / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 5000


def test_aggregate_is_mean_and_sample_std_on_common_steps():
    a = (np.array([50.0, 100.0, 150.0]), np.array([0.0, 0.2, 0.4]))
    b = (np.array([50.0, 100.0]), np.array([0.2, 0.4]))
    steps, mean, std = aggregate([a, b])
    assert steps.tolist() == [50.0, 100.0]
    assert mean == pytest.approx([0.1, 0.3])
    assert std == pytest.approx([math.sqrt(0.02)] * 2)
    steps, mean, std = aggregate([a])
    assert std is None and mean.tolist() == [0.0, 0.2, 0.4]


def test_empty_or_missing_results_do_not_crash(tmp_path, capsys):
    assert main([f"results={tmp_path / 'nope'}"]) == 2  # a mistyped path is an error, not success
    assert "no results directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main([f"results={tmp_path / 'empty'}"]) == 0
    assert "nothing written" in capsys.readouterr().out


def test_cli_rejects_bad_options(capsys):
    assert main(["colour=blue"]) == 2
    assert "colour" in capsys.readouterr().err
    assert main(["sweep=table9"]) == 2
    assert "table4_lambda" in capsys.readouterr().err


@pytest.mark.slow
def test_console_script(results):
    exe = Path(sys.executable).with_name("auxdistill-tables")
    out = subprocess.run([str(exe), f"results={results}", f"sweep={T3}"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "wrote" in out.stdout and (results / "tables" / "table3.md").exists()


def test_a_cell_without_episodes_is_missing_not_zero(tmp_path):
    results = eval_results({"all": 0.5, "easy": 0.5, "hard": 0.0})
    results["train"]["hard"]["episodes"] = 0
    make_run(tmp_path, T4, "lambda0.1", 0, results)
    (run,) = scan(tmp_path).runs
    assert run.success("train", "hard") is None and run.success("eval", "hard") == 0.0
    assert run.success("train", "all") == 0.5 and run.success("nope", "all") is None


def test_columns_mixing_evaluation_sizes_are_warned_about(tmp_path, capsys):
    """A run re-evaluated with another episodes= has cells of a different size than its table
    neighbours: the table command names the column, the counts and the runs."""
    make_run(tmp_path, T4, "lambda0.1", 0, eval_results({"all": 0.5, "easy": 0.5, "hard": 0.5}))
    small = eval_results({"all": 0.2, "easy": 0.2, "hard": 0.2})
    small["eval"]["hard"]["episodes"] = 3
    make_run(tmp_path, T4, "lambda0.5", 0, small)
    run(TablesConfig(results=str(tmp_path), figures=False))
    warned = [l for l in capsys.readouterr().err.splitlines() if "mixes evaluations" in l]
    assert warned == ["warning: table 4 column eval/hard mixes evaluations of different sizes "
                      "(3 episodes: lambda0.5/seed0; 10 episodes: lambda0.1/seed0)"]


@pytest.mark.parametrize("cell,reason", [
    ({"success": 45.0}, "train/all success=45.0 is not a rate in [0, 1]"),
    ({"success": -0.2}, "train/all success=-0.2 is not a rate in [0, 1]"),
    ({"picked": 1.5}, "train/all picked=1.5 is not a rate in [0, 1]"),
    ({"episodes": -5}, "train/all episodes=-5 is not a count"),
    ({"episodes": 2.5}, "train/all episodes=2.5 is not a count"),
])
def test_impossible_values_skip_the_run_naming_them(tmp_path, cell, reason):
    results = eval_results({"all": 0.5, "easy": 0.5, "hard": 0.5})
    results["train"]["all"].update(cell)
    make_run(tmp_path, T4, "lambda0.1", 0, results)
    found = scan(tmp_path)
    assert found.runs == [] and len(found.warnings) == 1
    assert found.warnings[0].endswith(f"malformed eval.json ({reason})")
