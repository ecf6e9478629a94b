"""Table cells (mean +- std over seeds, n per cell, best in bold) and their Markdown / LaTeX text."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

from auxdistill.tables.collect import Run
from auxdistill.tables.paper import PAPER
from auxdistill.tables.specs import TableSpec, label, ordered_rows

HEADERS = {"all": "All", "easy": "Easy", "hard": "Hard"}
SPLITS = {"train": "Train (Seen)", "eval": "Eval (Unseen)"}


@dataclass(frozen=True)
class Cell:
    """Success rate in percent over the seeds that evaluated this cell."""

    mean: Optional[float]
    std: Optional[float]  # sample standard deviation (ddof = 1); None for fewer than 2 seeds
    n: int
    bold: bool = False

    @staticmethod
    def of(values: Sequence[float]) -> "Cell":
        n = len(values)
        if n == 0:
            return Cell(None, None, 0)
        mean = sum(values) / n
        std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else None
        return Cell(mean, std, n)


@dataclass(frozen=True)
class Row:
    variant: str
    label: str
    cells: List[Cell]
    paper: bool = False  # the paper's reported numbers, not ours


def build_rows(spec: TableSpec, runs: List[Run], with_paper: bool = False) -> List[Row]:
    by_variant: Dict[str, List[Run]] = {}
    for run in runs:
        by_variant.setdefault(run.variant, []).append(run)
    paper = PAPER.get(spec.sweep, {}) if with_paper else {}
    ours = []
    for variant in ordered_rows(spec, by_variant):
        cells = []
        for split, difficulty in spec.columns:
            values = [100.0 * v for r in by_variant[variant]
                      if (v := r.success(split, difficulty)) is not None]
            cells.append(Cell.of(values))
        ours.append(Row(variant, label(spec, variant), cells))
    _mark_best(ours)

    rows: List[Row] = []
    for variant in ordered_rows(spec, set(by_variant) | set(paper)):
        rows.extend(r for r in ours if r.variant == variant)
        if variant in paper:
            cells = [Cell(None, None, 0) if c is None else Cell(c[0], c[1], 0) for c in paper[variant]]
            rows.append(Row(variant, f"{label(spec, variant)} (paper)", cells, paper=True))
    return rows


def _mark_best(rows: List[Row]) -> None:
    """Bolds, per column, every row whose displayed mean equals the best displayed mean."""
    for j in range(len(rows[0].cells) if rows else 0):
        means = [round(r.cells[j].mean, 1) for r in rows if r.cells[j].mean is not None]
        if not means:
            continue
        best = max(means)
        for r in rows:
            c = r.cells[j]
            if c.mean is not None and round(c.mean, 1) == best:
                r.cells[j] = Cell(c.mean, c.std, c.n, bold=True)


def _number(x: float, paper: bool) -> str:
    return f"{x:.0f}" if paper else f"{x:.1f}"


def md_cell(cell: Cell, paper: bool) -> str:
    if cell.mean is None:
        return "–" if paper else "– (n=0)"
    text = _number(cell.mean, paper)
    if cell.std is not None:
        text += f" ± {_number(cell.std, paper)}"
    if cell.bold:
        text = f"**{text}**"
    return text if paper else f"{text} (n={cell.n})"


def tex_cell(cell: Cell, paper: bool) -> str:
    if cell.mean is None:
        return "-"
    mean = _number(cell.mean, paper)
    mean = rf"\textbf{{{mean}}}" if cell.bold else mean
    std = rf" {{\scriptsize $\pm$ {_number(cell.std, paper)}}}" if cell.std is not None else ""
    n = "" if paper else rf" {{\tiny ({cell.n})}}"
    return mean + std + n


def _notes(spec: TableSpec, runs: List[Run], with_paper: bool) -> str:
    seeds = sorted({r.seed for r in runs})
    text = (f"{spec.caption}. Ours: mean ± sample standard deviation over seeds from "
            f"{len(runs)} completed run(s) of sweep `{spec.sweep}` (seeds {', '.join(map(str, seeds))}); "
            "n = seeds per cell; the best of our rows per column in bold.")
    if with_paper:
        text += (f" Rows marked (paper) are the numbers reported in the paper ({spec.paper_label}),"
                 " not ours.")
    return text


def markdown(spec: TableSpec, rows: List[Row], runs: List[Run], with_paper: bool) -> str:
    head = ["Method"] + [f"{SPLITS[s].split()[0]} {HEADERS[d]}" if len(spec.columns) > 2
                         else SPLITS[s] for s, d in spec.columns]
    lines = [f"# Table {spec.number} ({spec.paper_label})", "", _notes(spec, runs, with_paper), "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        name = f"*{row.label}*" if row.paper else row.label
        lines.append("| " + " | ".join([name] + [md_cell(c, row.paper) for c in row.cells]) + " |")
    return "\n".join(lines) + "\n"


def _tex_escape(text: str) -> str:
    text = text.replace("λ", r"$\lambda$")
    for a, b in (("_", r"\_"), ("%", r"\%"), ("&", r"\&"), ("#", r"\#")):
        text = text.replace(a, b)
    return text


def latex(spec: TableSpec, rows: List[Row], runs: List[Run], with_paper: bool) -> str:
    six = len(spec.columns) > 2
    out = [r"% Generated by auxdistill-tables from results/; do not edit.",
           r"\begin{table*}[t]", r"  \centering",
           r"  \begin{tabular}{l" + "c" * len(spec.columns) + "}", r"\toprule"]
    if six:
        out += [r"& \multicolumn{3}{c}{\textbf{Train} (Seen)} & \multicolumn{3}{c}{\textbf{Eval} (Unseen)} \\",
                r"\cmidrule(rl){2-4} \cmidrule(rl){5-7}",
                r"Method & \textbf{All Episodes} & \textbf{Easy} & \textbf{Hard} & "
                r"\textbf{All Episodes} & \textbf{Easy} & \textbf{Hard} \\"]
    else:
        out += [r"Method & \textbf{Train} (Seen) & \textbf{Eval} (Unseen) \\"]
    out.append(r"\midrule")
    for row in rows:
        name = _tex_escape(row.label)
        name = rf"\textit{{{name}}}" if row.paper else rf"\textbf{{{name}}}"
        out.append(" & ".join([name] + [tex_cell(c, row.paper) for c in row.cells]) + r" \\")
    caption = _tex_escape(_notes(spec, runs, with_paper).replace("`", "").replace("±", r"$\pm$"))
    out += [r"\bottomrule", r"  \end{tabular}", rf"  \caption{{{caption}}}",
            rf"  \label{{ours:{spec.paper_label.split(':', 1)[1]}}}", r"\end{table*}"]
    return "\n".join(out) + "\n"
