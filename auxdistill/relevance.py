"""Declarative aux-task relevance (paper table "tab:aux-skills").

Each aux task's config carries a `relevant_when` rule: the object receptacles, picked-yet values
and receptacle-opened values under which the task is relevant to a main-task step. This module
turns any list of such rules into a lookup table and maps the plan state of a batch of steps to
w[step, aux_task] in {0, 1}. No aux task or aux set is named in code: removing a task from the
config removes its column, nothing else.
"""
from __future__ import annotations

from typing import Sequence

import torch

from auxdistill.config.schema import RECEPTACLES, RelevanceRule
from tasks.api import RECEPTACLE_IDS


def relevance_table(rules: Sequence[RelevanceRule]) -> torch.Tensor:
    """float32 [R, 2, 2, N]: table[receptacle, picked, opened, i] = 1 where rule i holds."""
    table = torch.zeros(len(RECEPTACLES), 2, 2, len(rules))
    for i, rule in enumerate(rules):
        for rec in rule.receptacle:
            if rec not in RECEPTACLE_IDS:
                raise ValueError(f"relevance rule {i}: unknown receptacle {rec!r}")
            for picked in rule.picked:
                for opened in rule.opened:
                    table[RECEPTACLE_IDS[rec], int(bool(picked)), int(bool(opened)), i] = 1.0
    return table


def relevance_weights(
    table: torch.Tensor,
    receptacle: torch.Tensor,
    picked: torch.Tensor,
    opened: torch.Tensor,
) -> torch.Tensor:
    """w[..., i] for plan-state tensors of any common shape (long receptacle ids, bool flags)."""
    table = table.to(receptacle.device)
    return table[receptacle.long(), picked.long(), opened.long()]


class Relevance:
    """The relevance function of one aux set: rules -> w[step, aux_task]."""

    def __init__(self, rules: Sequence[RelevanceRule]):
        self.table = relevance_table(rules)
        self.num_aux = len(rules)

    def __call__(self, receptacle, picked, opened) -> torch.Tensor:
        return relevance_weights(self.table, receptacle, picked, opened)
