"""Reads run directories under a results root into Run records.

A run directory is any directory holding one of .hydra/config.yaml, status.json, eval.json or
metrics.jsonl (docs/run_directory.md). A run enters the tables only when its config is readable,
status.json says "completed" and eval.json is well formed; every other run directory is skipped
with one warning line naming it and the reason. Nothing here raises on a bad file.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from omegaconf import OmegaConf

from auxdistill.tables.specs import canonical_variant
from auxdistill.rundir import COMPLETED, EPISODE_RATES, FAILED, StatusError, read_status

MARKERS = (".hydra/config.yaml", "status.json", "eval.json", "metrics.jsonl")
SKIP_DIRS = {"tables", "figures"}  # outputs of this script, directly under the results root


@dataclass
class Run:
    path: Path
    sweep: str
    variant: str
    seed: int
    task: str  # main task name
    aux_tasks: List[str]
    results: Dict[str, Dict[str, Dict[str, float]]]  # eval.json "results"
    metrics: List[dict] = field(default_factory=list)  # metrics.jsonl rows (may be empty)

    def success(self, split: str, difficulty: str) -> Optional[float]:
        """Success rate in [0, 1] for one cell, or None when the run did not evaluate it."""
        cell = self.results.get(split, {}).get(difficulty, {})
        value = cell.get("success")
        if cell.get("episodes") == 0:  # nothing evaluated in this cell
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            return None
        return float(value)


def episode_count_warnings(label: str, columns, runs: List[Run]) -> List[str]:
    """One line per column whose runs were evaluated on different numbers of episodes. The
    evaluation lists are fixed, so equal counts mean the same episodes; different counts usually
    mean a run was re-evaluated with another episodes= (its eval.json cells were replaced)."""
    lines = []
    for split, difficulty in columns:
        counts: Dict[int, List[str]] = {}
        for r in runs:
            n = r.results.get(split, {}).get(difficulty, {}).get("episodes")
            if isinstance(n, int) and not isinstance(n, bool) and n > 0:
                counts.setdefault(n, []).append(f"{r.variant}/seed{r.seed}")
        if len(counts) > 1:
            parts = "; ".join(f"{n} episodes: {', '.join(names)}" for n, names in sorted(counts.items()))
            lines.append(f"{label} column {split}/{difficulty} mixes evaluations of different sizes ({parts})")
    return lines


@dataclass
class Scan:
    runs: List[Run]
    warnings: List[str]  # one line per skipped or damaged run directory
    ignored_sweeps: Dict[str, int]  # good runs of sweeps no table uses


class SkipRun(Exception):
    """The run directory cannot be used; the message is the reason."""


def find_run_dirs(root: Path) -> List[Path]:
    """Run directories under root, sorted; does not descend into a run directory."""
    found = []
    for dirpath, dirnames, _ in os.walk(root):
        here = Path(dirpath)
        if here == root:
            dirnames[:] = [d for d in dirnames if d not in SKIP_DIRS]
        if any((here / m).is_file() for m in MARKERS):
            found.append(here)
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
    return sorted(found)


def _load_config(run_dir: Path):
    path = run_dir / ".hydra" / "config.yaml"
    if not path.is_file():
        raise SkipRun("incomplete (no .hydra/config.yaml)")
    try:
        cfg = OmegaConf.load(path)
        sweep = OmegaConf.select(cfg, "sweep", throw_on_missing=True)
        variant = OmegaConf.select(cfg, "variant", throw_on_missing=True)
        seed = OmegaConf.select(cfg, "seed", throw_on_missing=True)
        task = OmegaConf.select(cfg, "task.name", default="")
        aux = [str(t.name) for t in (OmegaConf.select(cfg, "aux.tasks", default=None) or [])]
    except Exception as exc:  # noqa: BLE001 - yaml, interpolation and type errors alike
        raise SkipRun(f"corrupt .hydra/config.yaml ({type(exc).__name__})") from None
    if not isinstance(sweep, str) or variant is None or isinstance(seed, bool) or not isinstance(seed, int):
        raise SkipRun(".hydra/config.yaml lacks sweep / variant / seed")
    return sweep, str(variant), seed, str(task), aux


def _load_eval(run_dir: Path) -> dict:
    path = run_dir / "eval.json"
    if not path.is_file():
        raise SkipRun("incomplete (no eval.json)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SkipRun(f"corrupt eval.json ({type(exc).__name__})") from None
    results = data.get("results") if isinstance(data, dict) else None
    if not isinstance(results, dict) or not all(
        isinstance(v, dict) and all(isinstance(c, dict) for c in v.values()) for v in results.values()
    ):
        raise SkipRun("malformed eval.json (no results.<split>.<difficulty> objects)")
    if data.get("policy", "deterministic") != "deterministic":  # the paper's rows are one policy mode
        raise SkipRun(f"eval.json holds a {data.get('policy')!r} evaluation (tables use the deterministic policy)")
    for split, cells in results.items():
        for difficulty, cell in cells.items():
            bad = _impossible_value(cell)
            if bad:
                raise SkipRun(f"malformed eval.json ({split}/{difficulty} {bad})")
    return results


def _impossible_value(cell: dict) -> Optional[str]:
    """What no evaluation writes (a rate outside [0, 1], e.g. a percentage; a negative or
    fractional episode count), or None."""
    n = cell.get("episodes")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 0):
        return f"episodes={n!r} is not a count"
    for name in EPISODE_RATES:
        v = cell.get(name)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v) and not 0.0 <= v <= 1.0:
            return f"{name}={v!r} is not a rate in [0, 1]"
    return None


def load_metrics(run_dir: Path) -> Tuple[List[dict], int]:
    """metrics.jsonl rows with an integer `step`, and the number of unreadable lines."""
    path = run_dir / "metrics.jsonl"
    rows, bad = [], 0
    if not path.is_file():
        return rows, bad
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return rows, 1
    for line in lines:
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(row, dict) and isinstance(row.get("step"), (int, float)):
            rows.append(row)
        else:
            bad += 1
    return rows, bad


def load_run(run_dir: Path) -> Tuple[Run, Optional[str]]:
    """A usable Run and an optional warning about a damaged metrics file; raises SkipRun."""
    try:
        status = read_status(run_dir)
    except StatusError as exc:
        reason = str(exc)
        raise SkipRun(f"incomplete ({reason})" if reason.startswith("no ") else reason) from None
    if status["status"] == FAILED:
        raise SkipRun(f"failed ({status['error'] or 'no error message'})")
    if status["status"] != COMPLETED:
        raise SkipRun(f"incomplete (status {status['status']})")
    sweep, variant, seed, task, aux = _load_config(run_dir)
    variant = canonical_variant(sweep, variant)
    results = _load_eval(run_dir)
    metrics, bad = load_metrics(run_dir)
    note = f"{bad} unreadable line(s) of metrics.jsonl ignored" if bad else None
    return Run(run_dir, sweep, variant, seed, task, aux, results, metrics), note


def scan(root: Path, known_sweeps=None, only_sweep: Optional[str] = None) -> Scan:
    """Loads every run under root. With only_sweep, other sweeps are not read at all (beyond
    their config) and produce no warnings."""
    runs: Dict[Tuple[str, str, int], Run] = {}
    warnings: List[str] = []
    ignored: Dict[str, int] = {}
    for run_dir in find_run_dirs(root):
        if only_sweep is not None and _sweep_of(run_dir) not in (only_sweep, None):
            continue
        try:
            run, note = load_run(run_dir)
        except SkipRun as exc:
            warnings.append(f"skipping {run_dir}: {exc}")
            continue
        if note:
            warnings.append(f"{run_dir}: {note}")
        if only_sweep is not None and run.sweep != only_sweep:
            continue
        if known_sweeps is not None and run.sweep not in known_sweeps:
            ignored[run.sweep] = ignored.get(run.sweep, 0) + 1
            continue
        key = (run.sweep, run.variant, run.seed)
        if key in runs:
            older, newer = sorted([runs[key], run], key=_eval_mtime)
            warnings.append(
                f"skipping {older.path}: duplicate of {newer.path} "
                f"(sweep {run.sweep}, variant {run.variant}, seed {run.seed}; the newer is kept)"
            )
            run = newer
        runs[key] = run
    return Scan(sorted(runs.values(), key=lambda r: (r.sweep, r.variant, r.seed)), warnings, ignored)


def _sweep_of(run_dir: Path) -> Optional[str]:
    try:
        return OmegaConf.select(OmegaConf.load(run_dir / ".hydra" / "config.yaml"), "sweep")
    except Exception:  # noqa: BLE001 - unreadable configs are reported by load_run
        return None


def _eval_mtime(run: Run):
    try:
        return ((run.path / "eval.json").stat().st_mtime_ns, str(run.path))
    except OSError:
        return (0, str(run.path))
