"""The command lines' one style (docs/architecture.md): key=value options read by
auxdistill.cli.parse_options, --help that lists them and exits 0, bad input as one line and exit 2."""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import List, Optional

import pytest
from omegaconf import MISSING

from auxdistill import checkpoint, evaluate, m3, oracle
from auxdistill.cli import UsageError, parse_command, parse_options
from auxdistill.tables import cli as tables_cli
from auxdistill.tables import curves
from tests.script_modules import load_script

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Options:
    runs: List[str] = MISSING
    out: str = MISSING
    episodes: int = 3
    sampled: bool = False
    labels: Optional[str] = None
    name: str = "x"


def test_every_spelling_of_an_option_reads_the_same():
    got = parse_options(Options, ["a", "b c", "--out", "o", "--sampled", "episodes=5", "--labels=p,q", "name="],
                        positional=("runs",))
    assert got == Options(runs=["a", "b c"], out="o", episodes=5, sampled=True, labels="p,q", name="")
    assert parse_options(Options, ["runs=[a]", "+out=o"]) == Options(runs=["a"], out="o")


@pytest.mark.parametrize("argv,problem", [
    (["a"], "missing out=<value>"),
    (["a", "out=o", "episodes=x"], "episodes: Value 'x' of type 'str' could not be converted to Integer"),
    (["a", "out=o", "colour=red"], "unknown argument 'colour'; known: ['episodes', 'labels', 'name', 'out', 'runs', 'sampled']"),
    (["out=o", "runs=3"], "runs: Invalid value assigned"),
    (["a", "--out"], "--out needs a value"),
])
def test_bad_input_names_the_problem(argv, problem):
    with pytest.raises(UsageError) as exc:
        parse_options(Options, argv, positional=("runs",))
    assert str(exc.value).startswith(problem)


def test_a_command_without_positionals_wants_key_value():
    with pytest.raises(UsageError, match="arguments are key=value, got 'a'"):
        parse_options(Options, ["a", "out=o", "runs=[b]"])


def _no_x(options):
    if options.name == "x!":
        raise UsageError("name='x!' is refused")


@pytest.mark.parametrize("help_arg", ["-h", "--help", "help"])
def test_parse_command_prints_the_help_and_returns_0(help_arg, capsys):
    status = parse_command(Options, ["a", help_arg, "bogus=1"], "Usage: cmd RUNS... out=OUT", "cmd",
                           positional=("runs",), check=_no_x)
    out, err = capsys.readouterr()
    assert status == 0 and err == ""
    assert out.startswith("Usage: cmd RUNS... out=OUT\n\noptions (key=value; --key value is the same):\n")
    assert "\n  runs=<required> (or positional)\n" in out and "\n  sampled=false\n" in out


@pytest.mark.parametrize("argv,line", [
    (["a", "out=o", "colour=red"], "cmd: unknown argument 'colour'; known: "),
    (["a"], "cmd: missing out=<value>"),
    (["a", "out=o", "name=x!"], "cmd: name='x!' is refused"),  # the command's own check
])
def test_parse_command_turns_a_usage_error_into_one_line_and_2(argv, line, capsys):
    status = parse_command(Options, argv, "doc", "cmd", positional=("runs",), check=_no_x)
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert err.startswith(line) and err.count("\n") == 1, err


def test_parse_command_returns_the_typed_options(capsys, monkeypatch):
    got = parse_command(Options, ["a", "b", "--out", "o", "episodes=5", "--sampled"], "doc", "cmd",
                        positional=("runs",), check=_no_x)
    assert got == Options(runs=["a", "b"], out="o", episodes=5, sampled=True)
    monkeypatch.setattr(sys, "argv", ["cmd", "runs=[c]", "out=p"])  # argv None: the process's arguments
    assert parse_command(Options, None, "doc", "cmd") == Options(runs=["c"], out="p")
    assert capsys.readouterr() == ("", "")


def _commands():
    return {
        "auxdistill-oracle": (oracle.main, oracle.OracleOptions),
        "auxdistill-tables": (tables_cli.main, tables_cli.TablesConfig),
        "auxdistill-eval": (evaluate.main, evaluate.EvalConfig),
        "auxdistill.m3": (m3.main, m3.M3Config),
        "auxdistill.checkpoint": (checkpoint.main, checkpoint.ExportOptions),
        "auxdistill.tables.curves": (curves.main, curves.CurvesOptions),
        "closest_approach": lambda: ((m := load_script("closest_approach")).main, m.ApproachOptions),
        "episode_endings": lambda: ((m := load_script("episode_endings")).main, m.EndingsOptions),
        "bench_tables": lambda: ((m := load_script("bench_tables")).main, m.BenchOptions),
        "twin_speed": lambda: ((m := load_script("twin_speed")).main, m.SpeedOptions),
    }


def _run(main, argv, capsys):
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return (0 if status is None else status), out, err


def _main_and_schema(name):
    command = _commands()[name]
    return command() if callable(command) else command


@pytest.mark.parametrize("name", list(_commands()))
def test_help_lists_every_option_and_exits_0(name, capsys):
    main, schema = _main_and_schema(name)
    status, out, _ = _run(main, ["--help"], capsys)
    assert status == 0
    for f in fields(schema):
        assert f"\n  {f.name}=" in out, f.name


@pytest.mark.parametrize("name", list(_commands()))
def test_an_unknown_option_is_one_line_and_exit_2(name, capsys):
    main, _ = _main_and_schema(name)
    status, out, err = _run(main, ["bogus=1"], capsys)
    assert status == 2
    assert err.count("\n") == 1 and "unknown argument 'bogus'" in err, err


@pytest.mark.slow
@pytest.mark.parametrize("module", ["auxdistill.train", "auxdistill.bench.app"])
def test_the_hydra_apps_have_help_too(module):
    p = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert p.returncode == 0 and "== Config" in p.stdout, p.stderr[-2000:]
