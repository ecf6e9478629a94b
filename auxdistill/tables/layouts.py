"""Which sweep fills which table, and in what layout (rows, labels, columns)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple

Column = Tuple[str, str]  # (split, difficulty) in eval.json
SIX_COLUMNS: List[Column] = [(s, d) for s in ("train", "eval") for d in ("all", "easy", "hard")]
TWO_COLUMNS: List[Column] = [("train", "all"), ("eval", "all")]


@dataclass(frozen=True)
class TableSpec:
    number: int
    sweep: str
    paper_label: str  # the paper's \label
    caption: str
    columns: List[Column]
    # variant -> row label, in the paper's row order; rows not listed follow, sorted
    rows: Dict[str, str] = field(default_factory=dict)
    row_sort: Optional[Callable[[str], object]] = None  # order for variants not in `rows`
    row_label: Optional[Callable[[str], str]] = None  # label for variants not in `rows`
    # sweep files of their own whose jobs are this table's runs (their `sweep:` is this sweep)
    companions: Tuple[str, ...] = ()

    def canonical(self, variant: str) -> str:
        return canonical_variant(self.sweep, variant)


def _lambda_of(variant: str) -> Optional[float]:
    try:
        return float(variant[len("lambda"):]) if variant.startswith("lambda") else None
    except ValueError:
        return None


def canonical_variant(sweep: str, variant: str) -> str:
    """Table 4's variant is lambda${method.distill_coef}: 'lambda1' and 'lambda1.0' are one row."""
    if sweep == "table4_lambda" and _lambda_of(variant) is not None:
        return f"lambda{_lambda_of(variant)}"
    return variant


METHOD_ROWS = {
    "m3_oracle": "M3 (Oracle)",
    "m3": "M3",
    "galactic": "Galactic",
    "monolithic": "Monolithic RL",
    "skill_transformer": "Skill Transformer",
    "no_distill": "AuxDistill (No Distillation)",
    "rl_curriculum": "RL Curriculum",
    "auxdistill": "AuxDistill",
}

TABLES: Dict[str, TableSpec] = {
    spec.sweep: spec
    for spec in (
        TableSpec(
            1, "table1_methods", "tab:rearrange",
            "Success rate (%) on Rearrange, Train (seen) and Eval (unseen) episodes, "
            "All / Easy / Hard",
            SIX_COLUMNS, METHOD_ROWS, companions=("table1_galactic",),
        ),
        TableSpec(
            2, "table2_aux_sets", "tab:ablation",
            "Robustness to auxiliary task selection: success rate (%) of AuxDistill with four "
            "aux sets on the easy + fridge-hard distribution",
            SIX_COLUMNS,
            {
                "fridge_all": "All Skills",
                "fridge_no_pick_from_fridge": "No Pick From Fridge",
                "fridge_no_open_fridge": "No Open Fridge",
                "fridge_no_pick": "No Pick",
            },
        ),
        TableSpec(
            3, "table3_category_pick", "tab:lang_pick",
            "Success rate (%) on Category Pick, Train (seen) and Eval (unseen) episodes",
            TWO_COLUMNS,
            {
                "auxdistill": "AuxDistill",
                "monolithic": "Monolithic",
                "no_distill": "AuxDistill (No Distillation)",
                "rl_curriculum": "RL Curriculum",
            },
        ),
        TableSpec(
            4, "table4_lambda", "tab:dist-coef",
            "Success rate (%) of AuxDistill for distillation coefficients lambda",
            SIX_COLUMNS,
            {f"lambda{v}": f"λ={v}" for v in (0.01, 0.05, 0.1, 0.5, 1.0)},
            row_sort=lambda v: (_lambda_of(v) is None, _lambda_of(v) or 0.0, v),
            row_label=lambda v: f"λ={_lambda_of(v)}" if _lambda_of(v) is not None else v,
        ),
    )
}


def ordered_rows(spec: TableSpec, variants) -> List[str]:
    """The spec's rows first (paper order), then any other variant (sorted)."""
    known = [v for v in spec.rows if v in variants]
    others = sorted((v for v in variants if v not in spec.rows), key=spec.row_sort or (lambda v: v))
    return known + others


def label(spec: TableSpec, variant: str) -> str:
    if variant in spec.rows:
        return spec.rows[variant]
    return spec.row_label(variant) if spec.row_label else variant
