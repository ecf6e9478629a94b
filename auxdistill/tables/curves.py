"""Learning curves of individual runs, finished or not, straight from their metrics.jsonl.

    python -m auxdistill.tables.curves RUN_DIR [RUN_DIR ...] --out results/learning/cpu_pick
        [--metrics success,return] [--tasks rearrange,pick] [--milestones 100000,500000,1000000,2000000]
        [--bins 1000000]

Writes <out>.png (one panel per metric: train/<metric>/<task> for every task a run logged, or only
those in --tasks, against env steps; one line style per run) and <out>.md (per run and task: the
logged value at each milestone, i.e. the last row at or before it, and at the run's last row), and
prints the table. With --bins N the table shows instead, per run and task, the mean of the logged
values in each window of N env steps ([0, N), [N, 2N), ...; a window without rows is empty): each
value is a share of the last 20 episodes, so a window's mean smooths that noise. Metric families
the trainer logs: success, return, picked, opened, failed, released, force, wrong_pick, horizon
(the share of the last 20 episodes that ended so), finish (success / picked) and action_std (the
policy's std per action dimension; --tasks does not apply). Unlike auxdistill-tables, runs need
no status or eval.json: a stopped or still-running run shows the curve it has so far. A line of
metrics.jsonl that is not JSON (e.g. one being written) is skipped and counted in the output.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np
from matplotlib.figure import Figure
from omegaconf import MISSING

from auxdistill.tables.collect import load_metrics
from auxdistill.tables.figures import Series as Curve
from auxdistill.tables.figures import metric_series, save_figure

PROG = "python -m auxdistill.tables.curves"


PER_DIMENSION = "train/action_std/"  # one curve per action dimension, not per task: --tasks does not apply


@dataclass
class RunCurves:
    label: str
    rows: List[dict]
    skipped_lines: int = 0
    curves: Dict[str, Curve] = field(default_factory=dict)  # metric key -> curve

    @property
    def last_step(self) -> int:
        return max((int(r["step"]) for r in self.rows), default=0)


def value_at(c: Curve, step: int) -> Optional[float]:
    """The last logged value at or before `step`; None before the first row."""
    steps, values = c
    i = int(np.searchsorted(steps, step, side="right")) - 1
    return None if i < 0 else float(values[i])


def load_run(run_dir: Path, label: str, metrics: Sequence[str],
             tasks: Optional[Sequence[str]] = None) -> RunCurves:
    path = run_dir / "metrics.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no metrics.jsonl (is this a run directory?)")
    rows, skipped = load_metrics(run_dir)
    run = RunCurves(label, rows, skipped)
    prefixes = tuple(f"train/{m}/" for m in metrics)
    keys = sorted({k for r in rows for k in r if k.startswith(prefixes)
                   and (tasks is None or k.split("/", 2)[2] in tasks or k.startswith(PER_DIMENSION))})
    for k in keys:
        c = metric_series(rows, k)
        if c is not None:
            run.curves[k] = c
    return run


def default_labels(run_dirs: Sequence[Path]) -> List[str]:
    """Each run's path relative to the runs' common parent (the dir name for a single run)."""
    parts = [d.resolve().parts for d in run_dirs]
    common = 0
    while all(len(p) > common + 1 for p in parts) and len({p[common] for p in parts}) == 1:
        common += 1
    if len(run_dirs) == 1:
        return [run_dirs[0].resolve().name]
    return ["/".join(p[common:]) for p in parts]


def window_means(c: Curve, width: int, windows: int) -> List[Optional[float]]:
    """The mean of the values logged at steps in [k * width, (k + 1) * width), k < windows; None
    for a window without values."""
    steps, values = c
    out: List[Optional[float]] = []
    for k in range(windows):
        inside = (steps >= k * width) & (steps < (k + 1) * width)
        out.append(float(values[inside].mean()) if inside.any() else None)
    return out


def _steps_label(n: int) -> str:
    return f"{n / 1e6:g}M" if n % 100_000 == 0 and n >= 1_000_000 else f"{n:,}"


def markdown(runs: Sequence[RunCurves], metrics: Sequence[str], milestones: Sequence[int],
             bins: Optional[int] = None) -> str:
    windows = -(-max(r.last_step + 1 for r in runs) // bins) if bins else 0
    columns = ([f"{_steps_label(k * bins)}-{_steps_label((k + 1) * bins)}" for k in range(windows)] if bins
               else [f"{m:,}" for m in milestones])
    head = ["run", "metric"] + columns + ["last (step)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for run in runs:
        for key, c in run.curves.items():
            if key.split("/")[1] not in metrics:
                continue
            if bins:
                values = window_means(c, bins, windows)
            else:
                values = [value_at(c, m) if m <= run.last_step else None for m in milestones]
            cells = ["" if v is None else f"{v:.3g}" for v in values]
            cells.append(f"{c[1][-1]:.3g} ({int(c[0][-1]):,})")
            lines.append("| " + " | ".join([run.label, key] + cells) + " |")
    return "\n".join(lines)


def figure(runs: Sequence[RunCurves], metrics: Sequence[str], path: Path) -> None:
    fig = Figure(figsize=(6.0 * len(metrics), 4.0))
    styles = ("-", "--", ":", "-.")
    task_names = sorted({k.split("/", 2)[2] for r in runs for k in r.curves})
    colors = {t: f"C{i % 10}" for i, t in enumerate(task_names)}  # one colour per task
    for i, metric in enumerate(metrics):
        ax = fig.add_subplot(1, len(metrics), i + 1)
        for j, run in enumerate(runs):
            for key, (steps, values) in run.curves.items():
                if key.split("/")[1] == metric:
                    task = key.split("/", 2)[2]
                    ax.plot(steps, values, styles[j % len(styles)], color=colors[task],
                            label=f"{run.label}: {task}")
        ax.set_xlabel("env steps")
        ax.set_ylabel(f"training {metric}")
        if metric == "success":
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


@dataclass
class CurvesOptions:
    runs: List[str] = MISSING  # run directories (each with metrics.jsonl), positional
    out: str = MISSING  # output prefix: writes <out>.png and <out>.md
    labels: Optional[str] = None  # comma-separated labels, one per run
    metrics: str = "success,return"  # train/<metric>/<task> families to show
    tasks: Optional[str] = None  # comma-separated task names to show (default: all)
    milestones: str = "100000,500000,1000000,2000000"  # env steps for the table
    bins: Optional[int] = None  # env steps per window: the table shows window means, not milestones


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Bad options exit with status 2 through SystemExit; a run without the metrics returns 2."""
    from auxdistill.cli import parse_command_or_exit, usage_error

    args = parse_command_or_exit(CurvesOptions, argv, __doc__, PROG, positional=("runs",))
    if args is None:  # --help
        return 0

    def fail(problem):
        sys.exit(usage_error(PROG, problem))

    args.runs, args.out = [Path(r) for r in args.runs], Path(args.out)
    metrics = [m for m in args.metrics.split(",") if m]
    try:
        milestones = [int(float(m)) for m in args.milestones.split(",") if m]
    except ValueError:
        fail(f"--milestones must be comma-separated numbers, got {args.milestones!r}")
    if args.bins is not None and args.bins < 1:
        fail(f"--bins must be a number of env steps >= 1, got {args.bins}")
    labels = args.labels.split(",") if args.labels else default_labels(args.runs)
    if len(labels) != len(args.runs):
        fail(f"--labels has {len(labels)} entries for {len(args.runs)} runs")
    try:
        tasks = args.tasks.split(",") if args.tasks else None
        runs = [load_run(d, lab, metrics, tasks) for d, lab in zip(args.runs, labels)]
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # A name that matches in no run is a typo, even when the others match.
    shown = {tuple(k.split("/", 2)[1:]) for r in runs for k in r.curves}  # (metric, task)
    for flag, names, seen in (("--metrics", metrics, {m for m, _ in shown}),
                              ("--tasks", tasks or [], {t for _, t in shown})):
        missing = [n for n in names if n not in seen]
        if missing and seen:
            print(f"error: {flag} {','.join(missing)} not found in any run (found: {', '.join(sorted(seen))})",
                  file=sys.stderr)
            return 2
    empty = [r.label for r in runs if not r.curves]
    if empty:
        which = f"train/{{{','.join(metrics)}}}/{{{args.tasks or '<task>'}}}"
        print(f"error: no {which} metrics in run(s) {empty}", file=sys.stderr)
        return 2
    table = markdown(runs, metrics, milestones, args.bins)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{args.out}.md").write_text(table + "\n")
    figure(runs, metrics, Path(f"{args.out}.png"))
    print(table)
    for r in runs:
        if r.skipped_lines:
            print(f"{r.label}: skipped {r.skipped_lines} unreadable metrics.jsonl line(s)")
    print(f"wrote {args.out}.md and {args.out}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
