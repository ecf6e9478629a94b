"""auxdistill-tables [key=value ...]: regenerates results/tables/table<k>.{md,tex} and
results/figures/*.png from the run directories under results/.

  results=results       root scanned for run directories (multiruns write results/<sweep>/...)
  sweep=<name>          only this sweep's table and figures (table1_methods, table2_aux_sets,
                        table3_category_pick, table4_lambda)
  with_paper=false      true: add the paper's reported numbers as rows labelled "(paper)"
  protocol=stochastic   the evaluation shown: stochastic (sampled actions, the noise seeded from the
                        episode: the paper's protocol), deterministic (the action mean), or both
                        (each row followed by its "(action mean)" row)
  figures=true          false: tables only
  tables_dir, figures_dir  default <results>/tables and <results>/figures

Every variant the sweep file defines has a row; seeds without a number are named in the cell
(e.g. `– (n=0, 1 failed)`). Bad run directories (incomplete, failed, corrupt) are skipped with one
warning line each on stderr. A table without any run directory is not written, and its files
from an earlier call are removed (each named). Re-running with the same results rewrites the
same files; nothing is written when any output cannot be (one line naming the path, exit 1).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

from auxdistill.cli import UsageError, parse_command, usage_error
from auxdistill.rundir import DETERMINISTIC, STOCHASTIC
from auxdistill.tables.collect import episode_count_warnings, scan
from auxdistill.tables.figures import aux_success_figure, main_success_figure
from auxdistill.tables.outputs import OutputError, Outputs
from auxdistill.tables.plan import table_plan
from auxdistill.tables.render import build_rows, latex, markdown
from auxdistill.tables.layouts import TABLES

TABLE_PROTOCOLS = (STOCHASTIC, DETERMINISTIC, "both")


@dataclass
class TablesConfig:
    results: str = "results"
    sweep: Optional[str] = None
    with_paper: bool = False
    protocol: str = STOCHASTIC
    figures: bool = True
    tables_dir: Optional[str] = None
    figures_dir: Optional[str] = None


def check_options(cfg: TablesConfig) -> None:
    if cfg.sweep is not None and cfg.sweep not in TABLES:
        raise UsageError(f"sweep={cfg.sweep!r} is not one of {', '.join(TABLES)}")
    if cfg.protocol not in TABLE_PROTOCOLS:
        raise UsageError(f"protocol={cfg.protocol!r} is not one of {', '.join(TABLE_PROTOCOLS)}")


def run(cfg: TablesConfig, out=None, err=None) -> List[Path]:
    """Writes the tables and figures; returns the written paths. Raises OutputError (nothing
    half-written) when an output cannot be written."""
    out = out or sys.stdout
    err = err or sys.stderr
    root = Path(cfg.results)
    tables_dir = Path(cfg.tables_dir) if cfg.tables_dir else root / "tables"
    figures_dir = Path(cfg.figures_dir) if cfg.figures_dir else root / "figures"
    if not root.is_dir():
        print(f"auxdistill-tables: no results directory {root}", file=err)
        return []
    result = scan(root, known_sweeps=set(TABLES), only_sweep=cfg.sweep)
    warnings = list(result.warnings)
    for sweep, n in sorted(result.ignored_sweeps.items()):
        print(f"note: {n} run(s) of sweep {sweep!r} belong to no table", file=out)

    outputs = Outputs()
    summary: List[str] = []
    specs = [TABLES[cfg.sweep]] if cfg.sweep else list(TABLES.values())
    for spec in specs:
        runs = [r for r in result.runs if r.sweep == spec.sweep]
        attempts = [a for a in result.attempts if a.sweep == spec.sweep]
        stems = [tables_dir / f"table{spec.number}.{suffix}" for suffix in ("md", "tex")]
        figures = {kind: (draw, figures_dir / f"{spec.sweep}_{kind}.png")
                   for kind, draw in (("main_success", main_success_figure), ("aux_success", aux_success_figure))}
        if not runs and not attempts:
            stale = outputs.remove_stale([*stems, *(p for _, p in figures.values())])
            summary.append(f"table {spec.number} ({spec.sweep}): no run directories, nothing written"
                           + (f"; removed stale {', '.join(map(str, stale))}" if stale else ""))
            continue
        warnings += episode_count_warnings(f"table {spec.number}", spec.columns, runs)
        rows = build_rows(spec, runs, cfg.with_paper, attempts, table_plan(spec), cfg.protocol, warnings)
        outputs.text(stems[0], markdown(spec, rows, runs, cfg.with_paper, cfg.protocol))
        outputs.text(stems[1], latex(spec, rows, runs, cfg.with_paper, cfg.protocol))
        if cfg.figures:
            for draw, path in figures.values():
                if not outputs.figure(path, lambda p, draw=draw: draw(spec, runs, p)):
                    stale = outputs.remove_stale([path])
                    if stale:
                        summary.append(f"table {spec.number}: no curves for {path.name}; removed the stale file")
            warnings += [r.metrics_note for r in runs if r.metrics_note]
        variants = sorted({r.variant for r in runs})
        summary.append(f"table {spec.number} ({spec.sweep}): {len(runs)} run(s), variants {', '.join(variants) or 'none'}"
                       + (f", {len(attempts)} without numbers" if attempts else ""))
    for line in dict.fromkeys(warnings):  # in order, each once
        print(f"warning: {line}", file=err)
    written = outputs.commit()
    for line in summary:
        print(line, file=out)
    for path in written:
        print(f"wrote {path}", file=out)
    return written


def main(argv: Optional[List[str]] = None) -> int:
    cfg = parse_command(TablesConfig, argv, __doc__, "auxdistill-tables", check=check_options)
    if isinstance(cfg, int):
        return cfg
    if not Path(cfg.results).is_dir():
        return usage_error("auxdistill-tables", f"no results directory {cfg.results}")
    try:
        run(cfg)
    except OutputError as exc:
        print(f"auxdistill-tables: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
