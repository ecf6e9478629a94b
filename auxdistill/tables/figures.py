"""Learning-curve figures from metrics.jsonl: main-task training success vs env steps (mean +- std
over seeds, one line per variant) and the aux tasks' success curves, as PNG files."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from auxdistill.tables.collect import Run
from auxdistill.tables.layouts import TableSpec, label, ordered_rows

Series = Tuple[np.ndarray, np.ndarray]  # steps, values


def series(run: Run, key: str) -> Optional[Series]:
    """(steps, values) of one metric of a run; see metric_series."""
    return metric_series(run.metrics, key)


def metric_series(rows: Sequence[dict], key: str) -> Optional[Series]:
    """(steps, values) of one metric over metrics.jsonl rows, finite values only, sorted by step;
    None when absent."""
    points = {}
    for row in rows:
        value = row.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            points[float(row["step"])] = float(value)
    if not points:
        return None
    steps = np.array(sorted(points))
    return steps, np.array([points[s] for s in steps])


def aggregate(curves: Sequence[Series]) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """Mean and sample std (None for one seed) on the steps all seeds cover, interpolating each
    seed onto the step grid of the seed with the most points in that range."""
    if len(curves) == 1:
        return curves[0][0], curves[0][1], None
    lo = max(s[0] for s, _ in curves)
    hi = min(s[-1] for s, _ in curves)
    grids = [s[(s >= lo) & (s <= hi)] for s, _ in curves]
    grid = max(grids, key=len)
    if grid.size == 0:
        grid = np.array([lo])
    values = np.stack([np.interp(grid, s, v) for s, v in curves])
    return grid, values.mean(axis=0), values.std(axis=0, ddof=1)


def main_task_key(runs: List[Run]) -> Dict[str, str]:
    """Per variant: the metric key of its main task's training success."""
    keys = {}
    for run in runs:
        keys.setdefault(run.variant, f"train/success/{run.task}")
    return keys


def _plot(ax, spec: TableSpec, by_variant: Dict[str, List[Series]], percent: bool = True) -> bool:
    drawn = False
    for variant in ordered_rows(spec, by_variant):
        curves = by_variant[variant]
        if not curves:
            continue
        steps, mean, std = aggregate(curves)
        scale = 100.0 if percent else 1.0
        (line,) = ax.plot(steps, scale * mean, label=f"{label(spec, variant)} (n={len(curves)})")
        if std is not None:
            ax.fill_between(steps, scale * (mean - std), scale * (mean + std),
                            color=line.get_color(), alpha=0.2, linewidth=0)
        drawn = True
    low, high = ax.get_ylim()
    ax.set_ylim(min(low, -1.0), max(high, 5.0))  # all-zero curves stay visible at the bottom
    return drawn


def save_figure(fig: Figure, path: Path, dpi: int = 120) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi, metadata={"Software": None})


def main_success_figure(spec: TableSpec, runs: List[Run], path: Path) -> bool:
    """Main-task training success vs steps; False (nothing written) when no run logged it."""
    keys = main_task_key(runs)

    def collect(key_of) -> Dict[str, List[Series]]:
        out: Dict[str, List[Series]] = {}
        for run in runs:
            s = series(run, key_of(run))
            if s is not None:
                out.setdefault(run.variant, []).append(s)
        return out

    by_variant = collect(lambda run: keys[run.variant])
    ylabel = "training success (%)"
    if not by_variant:
        # Short runs may finish no main-task episode in training (1,500-step horizon); the
        # periodic and final evaluations on the eval split still give a curve, labelled as such.
        by_variant = collect(lambda run: "eval/eval/all/success")
        ylabel = "evaluation success, eval split (%)"
    if not by_variant:
        return False
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    _plot(ax, spec, by_variant)
    ax.set_xlabel("environment steps (all tasks)")
    ax.set_ylabel(ylabel)
    task = runs[0].task
    ax.set_title(f"Table {spec.number}: {task}\n{ylabel.split(' (')[0]}, mean ± std over seeds",
                 fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    save_figure(fig, path)
    return True


def aux_success_figure(spec: TableSpec, runs: List[Run], path: Path) -> bool:
    """One panel per aux task: its training success vs steps, one line per variant."""
    tasks = sorted({t for r in runs for t in r.aux_tasks})
    panels = []
    for task in tasks:
        by_variant: Dict[str, List[Series]] = {}
        for run in runs:
            if task in run.aux_tasks and (s := series(run, f"train/success/{task}")) is not None:
                by_variant.setdefault(run.variant, []).append(s)
        if by_variant:
            panels.append((task, by_variant))
    if not panels:
        return False
    cols = min(3, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.3 * rows), layout="constrained")
    for i, (task, by_variant) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, i + 1)
        _plot(ax, spec, by_variant)
        ax.set_title(f"aux task: {task}")
        ax.set_xlabel("environment steps (all tasks)")
        ax.set_ylabel("training success (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small")
    fig.suptitle(f"Table {spec.number} ({spec.sweep}): aux-task success, mean ± std over seeds")
    save_figure(fig, path)
    return True
