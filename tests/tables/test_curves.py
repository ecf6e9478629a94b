"""Learning curves of single runs: milestone values are the last row at or before the milestone,
a half-written line is skipped and counted, bad input gets one clear error."""
import json

import pytest

from auxdistill.tables.collect import load_metrics
from auxdistill.tables.curves import main, value_at, window_means
from auxdistill.tables.figures import metric_series as curve


def _write_run(path, rows, tail=""):
    path.mkdir(parents=True)
    text = "".join(json.dumps(r) + "\n" for r in rows) + tail
    (path / "metrics.jsonl").write_text(text)
    return path


ROWS = [
    {"step": 1000, "train/success/pick": 0.0, "train/return/pick": 0.1},
    {"step": 2000, "losses/total": 1.0},
    {"step": 3000, "train/success/pick": 0.25, "train/return/pick": 0.7},
    {"step": 5000, "train/success/pick": 0.5, "train/return/pick": float("nan")},
]


def test_value_at_is_the_last_value_at_or_before_the_step(tmp_path):
    run = _write_run(tmp_path / "r", ROWS, tail='{"step": 6000, "train/succ')
    rows, skipped = load_metrics(run)
    assert skipped == 1 and [r["step"] for r in rows] == [1000, 2000, 3000, 5000]
    c = curve(rows, "train/success/pick")
    assert list(c[0]) == [1000, 3000, 5000]
    assert value_at(c, 999) is None
    assert value_at(c, 1000) == 0.0
    assert value_at(c, 2999) == 0.0
    assert value_at(c, 4000) == 0.25
    assert value_at(c, 10**9) == 0.5
    r = curve(rows, "train/return/pick")  # NaN rows are dropped
    assert list(r[0]) == [1000, 3000]


def test_window_means_average_the_rows_in_each_window(tmp_path):
    rows, _ = load_metrics(_write_run(tmp_path / "r", ROWS))
    c = curve(rows, "train/success/pick")  # 0.0 at 1000, 0.25 at 3000, 0.5 at 5000
    assert window_means(c, 4000, 2) == [0.125, 0.5]
    assert window_means(c, 2000, 4) == [0.0, 0.25, 0.5, None]  # 6000-8000: no rows


def test_cli_bins_show_window_means(tmp_path, capsys):
    run = _write_run(tmp_path / "r", ROWS)
    assert main([str(run), "--out", str(tmp_path / "o"), "--metrics", "success", "--bins", "4000"]) == 0
    table = (tmp_path / "o.md").read_text()
    assert table.splitlines()[0] == "| run | metric | 0-4,000 | 4,000-8,000 | last (step) |"
    assert "| r | train/success/pick | 0.125 | 0.5 | 0.5 (5,000) |" in table
    with pytest.raises(SystemExit) as exc:
        main([str(run), "--out", str(tmp_path / "o"), "--bins", "0"])
    assert exc.value.code == 2 and "--bins must be a number of env steps >= 1, got 0" in capsys.readouterr().err


def test_cli_writes_table_and_figure(tmp_path, capsys):
    a = _write_run(tmp_path / "runs" / "a", ROWS, tail="{broken\n")
    b = _write_run(tmp_path / "runs" / "b", [{"step": 4000, "train/success/main": 1.0}])
    out = tmp_path / "out" / "curves"
    assert main([str(a), str(b), "--out", str(out), "--milestones", "2000,4000,6000"]) == 0
    md = (tmp_path / "out" / "curves.md").read_text().splitlines()
    assert md[0] == "| run | metric | 2,000 | 4,000 | 6,000 | last (step) |"
    assert "| a | train/success/pick | 0 | 0.25 |  | 0.5 (5,000) |" in md
    assert "| a | train/return/pick | 0.1 | 0.7 |  | 0.7 (3,000) |" in md
    assert "| b | train/success/main |  | 1 |  | 1 (4,000) |" in md
    assert main([str(a), "--out", str(out), "--tasks", "pick", "--metrics", "success"]) == 0
    md = (tmp_path / "out" / "curves.md").read_text()
    assert "train/success/pick" in md and "return" not in md
    assert (tmp_path / "out" / "curves.png").stat().st_size > 0
    assert "a: skipped 1 unreadable metrics.jsonl line(s)" in capsys.readouterr().out


def test_cli_errors_name_the_problem(tmp_path, capsys):
    run = _write_run(tmp_path / "r", [{"step": 1, "losses/total": 0.0}])
    assert main([str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "no metrics.jsonl" in capsys.readouterr().err
    assert main([str(run), "--out", str(tmp_path / "o")]) == 2
    assert "no train/{success,return}/{<task>} metrics in run(s) ['r']" in capsys.readouterr().err
    ok = _write_run(tmp_path / "ok", ROWS)
    assert main([str(ok), "--out", str(tmp_path / "o"), "--tasks", "place"]) == 2
    assert "no train/{success,return}/{place} metrics in run(s) ['ok']" in capsys.readouterr().err
    # one misspelt name among good ones is not silently dropped
    assert main([str(ok), "--out", str(tmp_path / "o"), "--tasks", "pick,plcae"]) == 2
    assert "--tasks plcae not found in any run (found: pick" in capsys.readouterr().err
    assert main([str(ok), "--out", str(tmp_path / "o"), "--metrics", "success,retrun"]) == 2
    assert "--metrics retrun not found in any run (found: " in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(run), "--out", str(tmp_path / "o"), "--labels", "x,y"])
    assert "--labels has 2 entries for 1 runs" in capsys.readouterr().err
