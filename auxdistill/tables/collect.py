"""Reads run directories under a results root into Run records.

A run directory is a directory holding .hydra/config.yaml or status.json, the two files a run
writes at its start (docs/run_directory.md); an eval.json or metrics.jsonl elsewhere (a stray
evaluation, a copied learning curve) makes no run. Every directory below the root is searched,
run directories included, so no file hides the runs below it. A run enters the tables only when
its config is readable, status.json says "completed" and eval.json is well formed; every other
run directory is skipped with one warning line naming it and the reason, and, where its config
names its sweep, variant and seed, it is kept as an Attempt so that the table marks it in its
row (failed, running, unusable). Nothing here raises on a bad file.

Speed: each run directory costs a fixed number of file reads (Scan.files_read counts them);
metrics.jsonl is read only when a figure asks for it.
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import yaml

from auxdistill.rundir import (COMPLETED, DETERMINISTIC, EPISODE_RATES, FAILED, PROTOCOLS, RUNNING,
                               STOCHASTIC, StatusError, eval_protocols, read_status)
from auxdistill.tables.layouts import canonical_variant

RUN_MARKERS = (".hydra/config.yaml", "status.json")
SKIP_DIRS = {"tables", "figures"}  # outputs of this script, directly under the results root
NOT_RUNS = {"checkpoints"}  # folders inside a run directory that hold no run
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

Results = Dict[str, Dict[str, Dict[str, float]]]  # <split>: {<difficulty>: cell}


@dataclass
class Run:
    path: Path
    sweep: str
    variant: str
    seed: int
    task: str  # main task name
    aux_tasks: List[str]
    protocols: Dict[str, Results]  # protocol -> eval.json results of that protocol
    difficulty: str = "all"  # the episodes it trained and was evaluated on (task.difficulty)
    _metrics: Optional[List[dict]] = None
    metrics_note: Optional[str] = None  # a warning about a damaged metrics.jsonl, once read

    @property
    def results(self) -> Results:
        """The results of the tables' protocol (sampled actions), else of the other one."""
        return self.protocols.get(STOCHASTIC) or self.protocols.get(DETERMINISTIC) or {}

    @property
    def metrics(self) -> List[dict]:
        """metrics.jsonl rows (may be empty), read on first use."""
        if self._metrics is None:
            self._metrics, bad = load_metrics(self.path)
            if bad:
                self.metrics_note = f"{self.path}: {bad} unreadable line(s) of metrics.jsonl ignored"
        return self._metrics

    def protocol_for(self, protocol: str) -> Optional[str]:
        """The protocol this run's cells give for `protocol`: itself, or the other one where the
        run's eval.json predates it (the caller warns), or None."""
        if protocol in self.protocols:
            return protocol
        return next(iter(self.protocols), None)

    def success(self, split: str, difficulty: str, protocol: str = STOCHASTIC) -> Optional[float]:
        """Success rate in [0, 1] for one cell, or None when the run did not evaluate it."""
        used = self.protocol_for(protocol)
        cell = self.protocols.get(used, {}).get(split, {}).get(difficulty, {}) if used else {}
        if not cell or cell.get("episodes") == 0:  # nothing evaluated in this cell
            return None
        return float(cell["success"])


@dataclass(frozen=True)
class Attempt:
    """A run directory of a known sweep, variant and seed that gives no numbers."""

    path: Path
    sweep: str
    variant: str
    seed: int
    state: str  # "failed", "running" or "unusable"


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
    attempts: List[Attempt] = field(default_factory=list)  # runs of known sweep/variant/seed without numbers
    files_read: int = 0  # run-directory files opened (the scan's work is linear in the runs)


class SkipRun(Exception):
    """The run directory cannot be used; the message is the reason, `state` what its table cell
    calls it (failed, running, unusable)."""

    def __init__(self, reason: str, state: str = "unusable"):
        super().__init__(reason)
        self.state = state


def find_run_dirs(root: Path) -> List[Path]:
    """Run directories under root, sorted; every folder is searched (hidden ones, checkpoints/
    and the script's own outputs at the root excepted)."""
    found = []
    stack = [root]
    while stack:
        here = stack.pop()
        try:
            entries = list(os.scandir(here))
        except OSError:
            continue
        names = {e.name for e in entries}
        if "status.json" in names or (".hydra" in names and os.path.isfile(here / ".hydra" / "config.yaml")):
            found.append(here)
        for e in entries:
            if e.name.startswith(".") or e.name in NOT_RUNS or (here == root and e.name in SKIP_DIRS):
                continue
            if e.is_dir(follow_symlinks=False):
                stack.append(here / e.name)
    return sorted(found)


class _Reader:
    """Opens run-directory files and counts them."""

    def __init__(self):
        self.count = 0

    def text(self, path: Path) -> str:
        self.count += 1
        return path.read_text(encoding="utf-8")


_REF = re.compile(r"\$\{([A-Za-z_][\w.]*)\}")


def _select(cfg: dict, dotted: str):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        node = node[part]
    return node


def _resolve(cfg: dict, value):
    """A config value with its plain ${a.b} references resolved (what Hydra wrote unresolved,
    e.g. variant: lambda${method.distill_coef}); other interpolations go through OmegaConf."""
    if not isinstance(value, str) or "${" not in value:
        return value
    if _REF.fullmatch(value):
        return _resolve(cfg, _select(cfg, _REF.fullmatch(value).group(1)))
    if not _REF.sub("", value).count("${"):
        return _REF.sub(lambda m: str(_resolve(cfg, _select(cfg, m.group(1)))), value)
    from omegaconf import OmegaConf

    return OmegaConf.create(cfg).variant  # e.g. a resolver; only the variant is ever resolved here


NEEDED = ("sweep", "variant", "seed", "task", "aux", "method")  # what the tables read of a config
_TOP_KEY = re.compile(r"^([A-Za-z_]\w*):", re.M)


def _parse_config(text: str) -> dict:
    """The NEEDED top-level entries of a composed config (Hydra writes one block per top-level
    key: parsing only these keeps a 1,000-run scan fast), or the whole config where the variant
    refers to another entry, or the text is not in that layout."""
    starts = [(m.start(), m.group(1)) for m in _TOP_KEY.finditer(text)]
    if not starts or starts[0][0] != 0:
        return yaml.load(text, Loader=_LOADER)
    blocks = {key: text[a:b] for (a, key), (b, _) in zip(starts, starts[1:] + [(len(text), "")])}
    cfg = yaml.load("".join(blocks[k] for k in NEEDED if k in blocks), Loader=_LOADER) or {}
    refs = {r.split(".")[0] for r in _REF.findall(str(cfg.get("variant", "")))}
    return cfg if refs <= set(NEEDED) else yaml.load(text, Loader=_LOADER)


def _load_config(run_dir: Path, reader: _Reader):
    path = run_dir / ".hydra" / "config.yaml"
    if not path.is_file():
        raise SkipRun("incomplete (no .hydra/config.yaml)")
    try:
        cfg = _parse_config(reader.text(path))
        if not isinstance(cfg, dict):
            raise ValueError("not a mapping")
        sweep, variant, seed = (_resolve(cfg, cfg.get(k)) for k in ("sweep", "variant", "seed"))
        task = str((cfg.get("task") or {}).get("name", ""))
        aux = [str(t["name"]) for t in ((cfg.get("aux") or {}).get("tasks") or [])]
        difficulty = str((cfg.get("task") or {}).get("difficulty", "all"))
    except Exception as exc:  # noqa: BLE001 - yaml, interpolation and type errors alike
        raise SkipRun(f"corrupt .hydra/config.yaml ({type(exc).__name__})") from None
    if not isinstance(sweep, str) or variant is None or isinstance(seed, bool) or not isinstance(seed, int):
        raise SkipRun(".hydra/config.yaml lacks sweep / variant / seed")
    return sweep, canonical_variant(sweep, str(variant)), seed, task, aux, difficulty


def _read_json(path: Path, reader: _Reader, name: str):
    try:
        return json.loads(reader.text(path))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SkipRun(f"corrupt {name} ({type(exc).__name__})") from None


def _load_eval(run_dir: Path, reader: _Reader) -> Dict[str, Results]:
    """protocol -> validated results. An eval.json from before both protocols were written holds
    the action mean only; an eval_stochastic.json of the same step beside it (what auxdistill-eval
    deterministic=false wrote then) gives its sampled-action results."""
    path = run_dir / "eval.json"
    if not path.is_file():
        raise SkipRun("incomplete (no eval.json)")
    data = _read_json(path, reader, "eval.json")
    if not isinstance(data, dict) or "results" not in data:
        raise SkipRun("malformed eval.json (no results.<split>.<difficulty> objects)")
    protocols = eval_protocols(data)
    legacy = run_dir / "eval_stochastic.json"
    if STOCHASTIC not in protocols and legacy.is_file():
        old = _read_json(legacy, reader, "eval_stochastic.json")
        if isinstance(old, dict) and old.get("step") == data.get("step") and "results" in old:
            protocols[STOCHASTIC] = old["results"]
    out = {}
    for protocol, results in protocols.items():
        if protocol not in PROTOCOLS:
            raise SkipRun(f"malformed eval.json (policy {protocol!r} is not one of {', '.join(PROTOCOLS)})")
        if not isinstance(results, dict) or not all(
            isinstance(v, dict) and all(isinstance(c, dict) for c in v.values()) for v in results.values()
        ):
            raise SkipRun("malformed eval.json (no results.<split>.<difficulty> objects)")
        for split, cells in results.items():
            for difficulty, cell in cells.items():
                bad = _impossible_value(cell)
                if bad:
                    where = "" if protocol == STOCHASTIC else f"{protocol} "
                    raise SkipRun(f"malformed eval.json ({where}{split}/{difficulty} {bad})")
        out[protocol] = results
    return out


def _is_rate(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and 0.0 <= v <= 1.0


def _impossible_value(cell: dict) -> Optional[str]:
    """What no evaluation writes (a rate that is not a number in [0, 1]: a percentage, NaN, null,
    a string; a missing success; a negative or fractional episode count), or None."""
    n = cell.get("episodes")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 0):
        return f"episodes={n!r} is not a count"
    if n == 0:
        return None  # nothing evaluated: the cell is missing, whatever its rates say
    if "success" not in cell:
        return "has no success rate"
    for name in EPISODE_RATES:
        if name in cell and not _is_rate(cell[name]):
            return f"{name}={cell[name]!r} is not a rate in [0, 1]"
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


def _state_of(run_dir: Path, reader: _Reader) -> dict:
    try:
        reader.count += 1
        return read_status(run_dir)
    except StatusError as exc:
        reason = str(exc)
        raise SkipRun(f"incomplete ({reason})" if reason.startswith("no ") else reason) from None


def scan(root: Path, known_sweeps=None, only_sweep: Optional[str] = None) -> Scan:
    """Loads every run under root. With only_sweep, other sweeps are not read beyond their
    config and produce no warnings."""
    runs: Dict[Tuple[str, str, int], Run] = {}
    attempts: List[Attempt] = []
    warnings: List[str] = []
    ignored: Dict[str, int] = {}
    reader = _Reader()
    for run_dir in find_run_dirs(root):
        try:
            sweep, variant, seed, task, aux, difficulty = _load_config(run_dir, reader)
        except SkipRun as exc:
            if only_sweep is None:
                warnings.append(f"skipping {run_dir}: {exc}")
            continue
        if only_sweep is not None and sweep != only_sweep:
            continue
        if known_sweeps is not None and sweep not in known_sweeps:
            ignored[sweep] = ignored.get(sweep, 0) + 1
            continue
        try:
            status = _state_of(run_dir, reader)
            if status["status"] == FAILED:
                raise SkipRun(f"failed ({_first_line(status['error']) or 'no error message'})", "failed")
            if status["status"] != COMPLETED:
                raise SkipRun(f"incomplete (status {status['status']})",
                              "running" if status["status"] == RUNNING else "unusable")
            protocols = _load_eval(run_dir, reader)
        except SkipRun as exc:
            warnings.append(f"skipping {run_dir}: {exc}")
            attempts.append(Attempt(run_dir, sweep, variant, seed, exc.state))
            continue
        run = Run(run_dir, sweep, variant, seed, task, aux, protocols, difficulty)
        key = (sweep, variant, seed)
        if key in runs:
            older, newer = sorted([runs[key], run], key=_eval_mtime)
            warnings.append(
                f"skipping {older.path}: duplicate of {newer.path} "
                f"(sweep {sweep}, variant {variant}, seed {seed}; the newer is kept)"
            )
            run = newer
        runs[key] = run
    # a seed that has numbers elsewhere (a re-run in another folder) is not marked as failed
    attempts = [a for a in attempts if (a.sweep, a.variant, a.seed) not in runs]
    return Scan(sorted(runs.values(), key=lambda r: (r.sweep, r.variant, r.seed)), warnings, ignored,
                attempts, reader.count)


def _first_line(text: Optional[str], limit: int = 200) -> str:
    """A status.json error as one short line (older runs stored whole tensor dumps there)."""
    line = (text or "").strip().splitlines()[0] if (text or "").strip() else ""
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _eval_mtime(run: Run):
    try:
        return ((run.path / "eval.json").stat().st_mtime_ns, str(run.path))
    except OSError:
        return (0, str(run.path))
