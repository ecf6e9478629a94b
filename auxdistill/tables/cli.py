"""auxdistill-tables [key=value ...]: regenerates results/tables/table<k>.{md,tex} and
results/figures/*.png from the run directories under results/.

  results=results       root scanned for run directories (multiruns write results/<sweep>/...)
  sweep=<name>          only this sweep's table and figures (table1_methods, table2_aux_sets,
                        table3_category_pick, table4_lambda)
  with_paper=false      true: add the paper's reported numbers as rows labelled "(paper)"
  figures=true          false: tables only
  tables_dir, figures_dir  default <results>/tables and <results>/figures

Bad run directories (incomplete, failed, corrupt) are skipped with one warning line each on
stderr. Re-running with the same results rewrites the same files.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from auxdistill.cli import UsageError
from auxdistill.tables.collect import episode_count_warnings, scan
from auxdistill.tables.figures import aux_success_figure, main_success_figure
from auxdistill.tables.render import build_rows, latex, markdown
from auxdistill.tables.specs import TABLES


@dataclass
class TablesConfig:
    results: str = "results"
    sweep: Optional[str] = None
    with_paper: bool = False
    figures: bool = True
    tables_dir: Optional[str] = None
    figures_dir: Optional[str] = None


def parse_args(argv: List[str]) -> TablesConfig:
    for arg in argv:
        if "=" not in arg or arg.startswith("-"):
            raise UsageError(f"expected key=value, got {arg!r}")
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(TablesConfig), OmegaConf.from_dotlist(argv))
    except OmegaConfBaseException as exc:
        options = ", ".join(TablesConfig.__dataclass_fields__)
        raise UsageError(f"{str(exc).splitlines()[0]} (options: {options})") from None
    cfg = OmegaConf.to_object(cfg)
    if cfg.sweep is not None and cfg.sweep not in TABLES:
        raise UsageError(f"sweep={cfg.sweep!r} is not one of {', '.join(TABLES)}")
    return cfg


def run(cfg: TablesConfig, out=None, err=None) -> List[Path]:
    """Writes the tables and figures; returns the written paths."""
    out = out or sys.stdout
    err = err or sys.stderr
    root = Path(cfg.results)
    tables_dir = Path(cfg.tables_dir) if cfg.tables_dir else root / "tables"
    figures_dir = Path(cfg.figures_dir) if cfg.figures_dir else root / "figures"
    if not root.is_dir():
        print(f"auxdistill-tables: no results directory {root}", file=err)
        return []
    result = scan(root, known_sweeps=set(TABLES), only_sweep=cfg.sweep)
    for line in result.warnings:
        print(f"warning: {line}", file=err)
    for sweep, n in sorted(result.ignored_sweeps.items()):
        print(f"note: {n} run(s) of sweep {sweep!r} belong to no table", file=out)

    written: List[Path] = []
    specs = [TABLES[cfg.sweep]] if cfg.sweep else list(TABLES.values())
    for spec in specs:
        runs = [r for r in result.runs if r.sweep == spec.sweep]
        if not runs:
            print(f"table {spec.number} ({spec.sweep}): no completed runs, nothing written", file=out)
            continue
        for line in episode_count_warnings(f"table {spec.number}", spec.columns, runs):
            print(f"warning: {line}", file=err)
        rows = build_rows(spec, runs, with_paper=cfg.with_paper)
        for suffix, text in (("md", markdown(spec, rows, runs, cfg.with_paper)),
                             ("tex", latex(spec, rows, runs, cfg.with_paper))):
            path = tables_dir / f"table{spec.number}.{suffix}"
            _write_if_changed(path, text)
            written.append(path)
        if cfg.figures:
            for kind, draw in (("main_success", main_success_figure), ("aux_success", aux_success_figure)):
                path = figures_dir / f"{spec.sweep}_{kind}.png"
                if draw(spec, runs, path):
                    written.append(path)
        variants = sorted({r.variant for r in runs})
        print(f"table {spec.number} ({spec.sweep}): {len(runs)} run(s), variants {', '.join(variants)}",
              file=out)
    for path in written:
        print(f"wrote {path}", file=out)
    return written


def _write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(__doc__)
        return 0
    try:
        cfg = parse_args(argv)
    except UsageError as exc:
        print(f"auxdistill-tables: {exc}", file=sys.stderr)
        return 2
    if not Path(cfg.results).is_dir():
        print(f"auxdistill-tables: no results directory {cfg.results}", file=sys.stderr)
        return 2
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
