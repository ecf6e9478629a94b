"""The paper's reported numbers (success rate, %), typed from auxdistill.tex for
`auxdistill-tables with_paper=true`. They are shown only as rows labelled "(paper)" beside our
results and never enter our cells, means or bold marks.

Each row: one (mean, std) pair per table column (std None where the paper gives none, the whole
pair None where the paper has "-"). Columns as in layouts.py: Train All/Easy/Hard, Eval All/Easy/Hard
(Tables 1, 2, 4) or Train, Eval (Table 3).
"""
from __future__ import annotations

from typing import Dict, List, Optional, Tuple

Cell = Optional[Tuple[float, Optional[float]]]


def _pm(*pairs) -> List[Cell]:
    return [None if p is None else (float(p[0]), float(p[1])) for p in pairs]


def _plain(*values) -> List[Cell]:
    return [(float(v), None) for v in values]


PAPER: Dict[str, Dict[str, List[Cell]]] = {
    # Table 1 (tab:rearrange). M3, M3 (Oracle), Monolithic RL and Skill Transformer are numbers
    # the paper took from Huang et al. 2023; Galactic from Berges et al. 2023 (easy only).
    "table1_methods": {
        "m3_oracle": _pm((27, 0), (57, 2), (12, 1), (28, 0), (58, 2), (13, 2)),
        "m3": _pm((25, 1), (56, 1), (9, 2), (13, 1), (53, 4), (0, 0)),
        "galactic": _pm(None, (37, 0), None, None, (26, 0), None),
        "monolithic": _pm((0, 0), (0, 0), (0, 0), (0, 0), (0, 0), (0, 0)),
        "skill_transformer": _pm((25, 1), (44, 1), (16, 1), (23, 1), (37, 1), (16, 1)),
        "no_distill": _pm((0, 0), (0, 0), (0, 0), (0, 0), (0, 0), (0, 0)),
        "rl_curriculum": _pm((0, 0), (1, 0), (0, 0), (0, 0), (1, 1), (0, 0)),
        "auxdistill": _pm((49, 2), (74, 2), (36, 2), (52, 2), (75, 2), (41, 2)),
    },
    # Table 2 (tab:ablation): one seed, no std.
    "table2_aux_sets": {
        "fridge_all": _plain(28, 36, 19, 30, 39, 21),
        "fridge_no_pick_from_fridge": _plain(20, 32, 7, 12, 23, 2),
        "fridge_no_open_fridge": _plain(41, 49, 33, 48, 57, 39),
        "fridge_no_pick": _plain(0, 0, 0, 0, 0, 0),
    },
    # Table 3 (tab:lang_pick): Train, Eval.
    "table3_category_pick": {
        "auxdistill": _pm((12, 2), (11, 1)),
        "monolithic": _pm((8, 0), (9, 1)),
        "no_distill": _pm((3, 1), (4, 1)),
        "rl_curriculum": _pm((6, 1), (8, 0)),
    },
    # Table 4 (tab:dist-coef): one seed, no std.
    "table4_lambda": {
        "lambda0.01": _plain(6, 6, 5, 10, 18, 2),
        "lambda0.05": _plain(30, 31, 28, 36, 33, 38),
        "lambda0.1": _plain(22, 26, 19, 30, 39, 21),
        "lambda0.5": _plain(2, 3, 0, 2, 5, 0),
        "lambda1.0": _plain(0, 1, 0, 1, 2, 0),
    },
}
