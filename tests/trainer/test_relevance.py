"""The relevance function reproduces the paper's table tab:aux-skills row by row, from the config
files alone, and adapts to reduced aux sets without code changes."""
import itertools

import pytest
import torch

from auxdistill.relevance import Relevance
from tests.trainer.conftest import typed_cfg

# The paper's table, typed in independently of conf/aux: task -> (receptacles, picked?, opened?)
PAPER = {
    "pick": ({"open"}, {False}, {True}),
    "place": ({"open", "fridge", "cabinet"}, {True}, {True, False}),
    "open_fridge": ({"fridge"}, {False}, {False}),
    "open_cabinet": ({"cabinet"}, {False}, {False}),
    "pick_from_fridge": ({"fridge"}, {False}, {True}),
}
REC = ["open", "fridge", "cabinet"]
STATES = list(itertools.product(range(3), (False, True), (False, True)))


def _weights(aux_name, main="task=rearrange", *extra):
    cfg = typed_cfg([main, f"aux={aux_name}", *extra])
    rel = Relevance([t.relevant_when for t in cfg.aux.tasks])
    rec = torch.tensor([s[0] for s in STATES])
    picked = torch.tensor([s[1] for s in STATES])
    opened = torch.tensor([s[2] for s in STATES])
    return [t.name for t in cfg.aux.tasks], rel(rec, picked, opened)


def _expected(name, state):
    recs, picked, opened = PAPER[name]
    r, p, o = state
    return float(REC[r] in recs and p in picked and o in opened)


@pytest.mark.parametrize("row", list(PAPER))
def test_paper_table_row(row):
    names, w = _weights("rearrange_all")
    assert sorted(names) == sorted(PAPER)
    col = names.index(row)
    for i, state in enumerate(STATES):
        assert w[i, col].item() == _expected(row, state), (row, state)


def test_weights_are_binary_and_pick_then_place_example():
    names, w = _weights("rearrange_all")
    assert set(w.unique().tolist()) <= {0.0, 1.0}
    # Before picking an object on an open receptacle only Pick applies; once picked only Place.
    i_before = STATES.index((0, False, True))
    i_after = STATES.index((0, True, True))
    assert [names[j] for j in w[i_before].nonzero().flatten()] == ["pick"]
    assert [names[j] for j in w[i_after].nonzero().flatten()] == ["place"]


@pytest.mark.parametrize("aux", ["fridge_all", "fridge_no_pick", "fridge_no_open_fridge",
                                 "fridge_no_pick_from_fridge"])
def test_reduced_aux_sets_follow_the_table(aux):
    names, w = _weights(aux, main="task=rearrange_fridge")
    assert w.shape == (len(STATES), len(names))
    for col, name in enumerate(names):
        for i, state in enumerate(STATES):
            assert w[i, col].item() == _expected(name, state), (aux, name, state)


@pytest.mark.parametrize("drop", list(PAPER))
def test_dropping_a_task_only_drops_its_column(drop):
    cfg = typed_cfg(["aux=rearrange_all"])
    full_names = [t.name for t in cfg.aux.tasks]
    rec = torch.tensor([s[0] for s in STATES])
    picked = torch.tensor([s[1] for s in STATES])
    opened = torch.tensor([s[2] for s in STATES])
    full = Relevance([t.relevant_when for t in cfg.aux.tasks])(rec, picked, opened)
    kept = [t for t in cfg.aux.tasks if t.name != drop]
    reduced = Relevance([t.relevant_when for t in kept])(rec, picked, opened)
    keep_cols = [full_names.index(t.name) for t in kept]
    assert torch.equal(reduced, full[:, keep_cols])


def test_coordinate_pick_always_relevant():
    names, w = _weights("coordinate_pick", "task=category_pick", "obs=rgb")
    assert names == ["coordinate_pick"] and bool((w == 1).all())


def test_batched_shapes():
    cfg = typed_cfg(["aux=rearrange_all"])
    rel = Relevance([t.relevant_when for t in cfg.aux.tasks])
    rec = torch.randint(0, 3, (7, 4))
    out = rel(rec, torch.rand(7, 4) > 0.5, torch.rand(7, 4) > 0.5)
    assert out.shape == (7, 4, 5)
