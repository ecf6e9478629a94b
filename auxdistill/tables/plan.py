"""What each table's sweep file defines: its variants (the table's rows) and seeds, read from
sweeps/<sweep>.yaml, so that a table shows every row its sweep defines even where no seed of it
finished (the cell then says which seeds failed, are running or are missing).

A sweep varies one key besides the seed (hydra.sweeper.params), and its `variant` expression
names that key: `${method.name}` for `method: a,b`, `lambda${method.distill_coef}` for
`method.distill_coef: 0.1,1.0`, or the sweep's own variant files (`+sweep/<name>@_global_: a,b`,
each file named by its variant). A companion sweep (TableSpec.companions) varies the seed only
and names its one variant outright (`variant: galactic`); its jobs carry the table's sweep name.
tests/tables/test_trust.py checks this reading against Hydra's composition of every sweep."""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Dict, Optional, Tuple

import yaml

from auxdistill.config.store import SWEEPS_DIR
from auxdistill.tables.layouts import TableSpec, canonical_variant


@dataclass(frozen=True)
class SweepPlan:
    variants: Tuple[str, ...]
    seeds: Tuple[int, ...]


@dataclass(frozen=True)
class TablePlan:
    """The variants and seeds of a table's sweep file and of its companions, in that order."""

    seeds_by_variant: Dict[str, Tuple[int, ...]]

    @property
    def variants(self) -> Tuple[str, ...]:
        return tuple(self.seeds_by_variant)

    def seeds_of(self, variant: str) -> Tuple[int, ...]:
        return self.seeds_by_variant.get(variant, ())


def table_plan(spec: TableSpec, sweeps_dir: Path = SWEEPS_DIR) -> Optional[TablePlan]:
    """What the table's sweep file and its companion sweeps define; None where none is readable."""
    plans = [p for p in (sweep_plan(name, sweeps_dir) for name in (spec.sweep, *spec.companions)) if p]
    if not plans:
        return None
    seeds: Dict[str, Tuple[int, ...]] = {}
    for plan in plans:
        for variant in plan.variants:
            seeds.setdefault(variant, plan.seeds)
    return TablePlan(seeds)


def _options(value) -> Tuple[str, ...]:
    return tuple(str(v).strip() for v in str(value).split(",") if str(v).strip())


@lru_cache(maxsize=None)
def sweep_plan(sweep: str, sweeps_dir: Path = SWEEPS_DIR) -> Optional[SweepPlan]:
    """The sweep's variants and seeds, or None where the file is missing or says neither."""
    path = Path(sweeps_dir) / f"{sweep}.yaml"
    try:
        cfg = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        params = dict(cfg["hydra"]["sweeper"]["params"])
        expr = str(cfg["variant"])
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return None
    seeds = tuple(int(s) for s in _options(params.pop("seed", "0")))
    ref = re.search(r"\$\{([\w.]+)\}", expr)
    if ref is None and not params:  # a companion sweep: one variant, named outright
        return SweepPlan((canonical_variant(sweep, expr),), seeds)
    if ref is None or len(params) != 1:
        return None
    key, values = next(iter(params.items()))
    group = key.lstrip("+").split("@")[0]
    if ref.group(1) not in (group, f"{group}.name") and not group.startswith("sweep/"):
        return None
    variants = tuple(canonical_variant(sweep, expr.replace(ref.group(0), v)) for v in _options(values))
    return SweepPlan(variants, seeds)
