"""Table cells (mean +- std over seeds, n per cell, best in bold) and their Markdown / LaTeX text."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

from auxdistill.rundir import DETERMINISTIC, STOCHASTIC
from auxdistill.tables.collect import Attempt, Run
from auxdistill.tables.plan import TablePlan
from auxdistill.tables.paper import PAPER
from auxdistill.tables.layouts import TableSpec, label, ordered_rows

HEADERS = {"all": "All", "easy": "Easy", "hard": "Hard"}
SPLITS = {"train": "Train (Seen)", "eval": "Eval (Unseen)"}


@dataclass(frozen=True)
class Cell:
    """Success rate in percent over the seeds that evaluated this cell."""

    mean: Optional[float]
    std: Optional[float]  # sample standard deviation (ddof = 1); None for fewer than 2 seeds
    n: int
    bold: bool = False
    notes: Tuple[str, ...] = ()  # seeds without a number ("1 failed", "2 missing", ...)

    @staticmethod
    def of(values: Sequence[float], notes: Tuple[str, ...] = ()) -> "Cell":
        n = len(values)
        if n == 0:
            return Cell(None, None, 0, notes=notes)
        mean = sum(values) / n
        std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else None
        return Cell(mean, std, n, notes=notes)


@dataclass(frozen=True)
class Row:
    variant: str
    label: str
    cells: List[Cell]
    paper: bool = False  # the paper's reported numbers, not ours
    deterministic: bool = False  # ours under the action mean (protocol=both), beside the main row


# what a seed without numbers is called in its cell, in this order
SEED_STATES = ("failed", "running", "unusable", "missing")


def _seed_notes(variant: str, runs: List[Run], attempts: Sequence[Attempt], plan: Optional[TablePlan]) -> List[str]:
    have = {r.seed for r in runs}
    counts = {state: len({a.seed for a in attempts if a.variant == variant and a.state == state} - have)
              for state in SEED_STATES[:-1]}
    tried = have | {a.seed for a in attempts if a.variant == variant}
    counts["missing"] = len(set(plan.seeds_of(variant)) - tried) if plan else 0
    return [f"{counts[s]} {s}" for s in SEED_STATES if counts[s]]


def build_rows(spec: TableSpec, runs: List[Run], with_paper: bool = False, attempts: Sequence[Attempt] = (),
               plan: Optional[TablePlan] = None, protocol: str = STOCHASTIC,
               warnings: Optional[List[str]] = None) -> List[Row]:
    """Our rows (every variant of the sweep plan, of a run or of an attempt), cells under
    `protocol` ("both": the stochastic rows, each followed by its action-mean row); with_paper
    adds the paper's rows. Cells a run lacks, and cells shown under the other protocol because the
    run's eval.json predates it, are reported in `warnings`."""
    warnings = [] if warnings is None else warnings
    by_variant: Dict[str, List[Run]] = {v: [] for v in (plan.variants if plan else ())}
    for a in attempts:
        by_variant.setdefault(a.variant, [])
    for run in runs:
        by_variant.setdefault(run.variant, []).append(run)
    paper = PAPER.get(spec.sweep, {}) if with_paper else {}
    main = STOCHASTIC if protocol == "both" else protocol

    def row(variant: str, proto: str) -> Row:
        seed_notes = _seed_notes(variant, by_variant[variant], attempts, plan)
        cells = []
        for split, difficulty in spec.columns:
            values, other = [], 0
            for r in by_variant[variant]:
                v = r.success(split, difficulty, proto)
                if v is None:
                    if r.difficulty not in ("all", difficulty):
                        continue  # a run of one difficulty (Galactic: easy) has no cells of the others
                    warnings.append(f"{r.path / 'eval.json'}: no {split}/{difficulty} cell; table "
                                    f"{spec.number} row {label(spec, variant)} counts one seed fewer there")
                    continue
                values.append(100.0 * v)
                other += r.protocol_for(proto) != proto
            notes = tuple(seed_notes) + ((f"{other} {OTHER_NOTE[proto]}",) if other else ())
            cells.append(Cell.of(values, notes))
        name = label(spec, variant) + (" (action mean)" if protocol == "both" and proto == DETERMINISTIC else "")
        return Row(variant, name, cells, deterministic=protocol == "both" and proto == DETERMINISTIC)

    ours = [row(v, main) for v in ordered_rows(spec, by_variant)]
    for run in runs:
        used = run.protocol_for(main)
        if used is not None and used != main:
            warnings.append(f"{run.path / 'eval.json'} holds no {main} evaluation (written before both "
                            f"protocols were kept); its cells in table {spec.number} show the {used} policy")
    _mark_best(ours)
    extra = {r.variant: row(r.variant, DETERMINISTIC) for r in ours} if protocol == "both" else {}

    rows: List[Row] = []
    for variant in ordered_rows(spec, set(by_variant) | set(paper)):
        rows.extend(r for r in ours if r.variant == variant)
        if variant in extra:
            rows.append(extra[variant])
        if variant in paper:
            cells = [Cell(None, None, 0) if c is None else Cell(c[0], c[1], 0) for c in paper[variant]]
            rows.append(Row(variant, f"{label(spec, variant)} (paper)", cells, paper=True))
    return rows


OTHER_NOTE = {STOCHASTIC: "action mean", DETERMINISTIC: "sampled"}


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
                r.cells[j] = Cell(c.mean, c.std, c.n, bold=True, notes=c.notes)


def _number(x: float, paper: bool) -> str:
    return f"{x:.0f}" if paper else f"{x:.1f}"


def md_cell(cell: Cell, paper: bool) -> str:
    count = ", ".join([f"n={cell.n}", *cell.notes])
    if cell.mean is None:
        return "–" if paper else f"– ({count})"
    text = _number(cell.mean, paper)
    if cell.std is not None:
        text += f" ± {_number(cell.std, paper)}"
    if cell.bold:
        text = f"**{text}**"
    return text if paper else f"{text} ({count})"


def tex_cell(cell: Cell, paper: bool) -> str:
    count = "; ".join([str(cell.n), *cell.notes])
    if cell.mean is None:
        return "-" if paper else rf"- {{\tiny ({count})}}"
    mean = _number(cell.mean, paper)
    mean = rf"\textbf{{{mean}}}" if cell.bold else mean
    std = rf" {{\scriptsize $\pm$ {_number(cell.std, paper)}}}" if cell.std is not None else ""
    n = "" if paper else rf" {{\tiny ({count})}}"
    return mean + std + n


PROTOCOL_TEXT = {
    STOCHASTIC: "evaluated with sampled actions, the noise seeded from the episode (the paper's protocol)",
    DETERMINISTIC: "evaluated with the action mean (deterministic policy; the paper samples actions)",
    "both": ("evaluated with sampled actions, the noise seeded from the episode (the paper's protocol); "
             "rows marked (action mean) evaluate the same runs' deterministic policy and take no bold"),
}


def _notes(spec: TableSpec, runs: List[Run], with_paper: bool, protocol: str = STOCHASTIC) -> str:
    seeds = sorted({r.seed for r in runs})
    text = (f"{spec.caption}. Ours: mean ± sample standard deviation over seeds from "
            f"{len(runs)} completed run(s) of sweep `{spec.sweep}` (seeds {', '.join(map(str, seeds)) or 'none'}), "
            f"{PROTOCOL_TEXT[protocol]}; n = seeds per cell, then seeds without a number (failed, running, "
            "unusable, missing from the sweep file's seeds); the best of our rows per column in bold.")
    if with_paper:
        text += (f" Rows marked (paper) are the numbers reported in the paper ({spec.paper_label}),"
                 " not ours.")
    return text


def markdown(spec: TableSpec, rows: List[Row], runs: List[Run], with_paper: bool, protocol: str = STOCHASTIC) -> str:
    head = ["Method"] + [f"{SPLITS[s].split()[0]} {HEADERS[d]}" if len(spec.columns) > 2
                         else SPLITS[s] for s, d in spec.columns]
    lines = [f"# Table {spec.number} ({spec.paper_label})", "", _notes(spec, runs, with_paper, protocol), "",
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


def latex(spec: TableSpec, rows: List[Row], runs: List[Run], with_paper: bool, protocol: str = STOCHASTIC) -> str:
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
    caption = _tex_escape(_notes(spec, runs, with_paper, protocol).replace("`", "").replace("±", r"$\pm$"))
    out += [r"\bottomrule", r"  \end{tabular}", rf"  \caption{{{caption}}}",
            rf"  \label{{ours:{spec.paper_label.split(':', 1)[1]}}}", r"\end{table*}"]
    return "\n".join(out) + "\n"
