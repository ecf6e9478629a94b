"""Rollout storage: depth kept as int16 millimetres is exactly the depth the policy acted on."""
from __future__ import annotations

import pytest
import torch

from auxdistill.storage import Columns, DepthStorageError, RolloutStorage
from tasks.observations import depth_m_to_mm, depth_mm_to_m, to_contract_obs

from .conftest import make_runner, params, same_params, tiny_cfg

DEPTH_RUN = ["obs=depth", "obs.camera_size=16", "policy.visual_base_width=4"]


def test_every_int16_millimetre_survives_the_round_trip():
    mm = torch.arange(-32768, 32768, dtype=torch.int32).to(torch.int16)
    assert torch.equal(depth_m_to_mm(depth_mm_to_m(mm)), mm)


def _storage(depth_storage: str, size: int = 4) -> RolloutStorage:
    shapes = {"state": (20,), "task_onehot": (6,), "depth": (1, size, size)}
    dtypes = {k: torch.float32 for k in shapes}
    return RolloutStorage(3, 2, shapes, dtypes, 10, 1, 8, "cpu", depth_storage,
                          Columns(torch.zeros(2, dtype=torch.long), torch.ones(2, dtype=torch.bool), torch.ones(2)))


def _insert(st: RolloutStorage, t: int, depth: torch.Tensor) -> None:
    obs = {"state": torch.randn(2, 20), "task_onehot": torch.zeros(2, 6), "depth": depth}
    plan = {"plan_receptacle": torch.zeros(2, dtype=torch.long), "plan_picked": torch.zeros(2, dtype=torch.bool),
            "plan_opened": torch.zeros(2, dtype=torch.bool)}
    st.insert(t, obs, torch.zeros(2, dtype=torch.bool), plan, torch.zeros(2, 10), torch.zeros(2), torch.zeros(2))


def test_camera_depth_is_stored_in_half_the_bytes_and_read_back_unchanged():
    st = _storage("int16_mm")
    g = torch.Generator().manual_seed(0)
    frames = []
    for t in range(3):  # ManiSkill's camera gives int16 mm [B, H, W, 1]; the contract makes metres
        raw = torch.randint(0, 12_000, (2, 4, 4, 1), generator=g).to(torch.int16)
        depth = to_contract_obs({"extra": {"state": torch.zeros(2, 20), "task_onehot": torch.zeros(2, 6)},
                                 "sensor_data": {"fetch_head": {"depth": raw}}})["depth"]
        frames.append(depth)
        _insert(st, t, depth)
    assert st.obs["depth"].dtype == torch.int16 and st.obs["depth"].element_size() == 2
    batch = st.batch(torch.tensor([1, 0]))
    expected = torch.stack(frames)[:, [1, 0]]
    assert batch.obs["depth"].dtype == torch.float32
    assert torch.equal(batch.obs["depth"], expected)


def test_depth_that_is_not_whole_millimetres_is_refused_and_float32_keeps_it():
    depth = torch.full((2, 1, 4, 4), 1.2345)
    with pytest.raises(DepthStorageError, match="not whole millimetres.*ppo.depth_storage=float32"):
        _insert(_storage("int16_mm"), 0, depth)
    st = _storage("float32")
    _insert(st, 0, depth)
    assert st.obs["depth"].dtype == torch.float32 and torch.equal(st.obs["depth"][0], depth)


def test_an_unknown_depth_storage_is_refused():
    with pytest.raises(ValueError, match="depth_storage='half'"):
        _storage("half")


def test_int16_and_float32_depth_storage_make_the_same_update(tmp_path):
    """The toy env's depth is whole millimetres, as a camera's: one rollout and update with either
    storage gives bit-identical parameters."""
    out = {}
    for storage in ("int16_mm", "float32"):
        r = make_runner(tiny_cfg([*DEPTH_RUN, f"ppo.depth_storage={storage}"]), tmp_path / storage)
        r.collect_rollout()
        assert r.storage.obs["depth"].dtype == (torch.int16 if storage == "int16_mm" else torch.float32)
        r.update_policy()
        out[storage] = params(r.model)
        r.close_envs()
    assert same_params(out["int16_mm"], out["float32"])


@pytest.mark.parametrize("per_task,num_tasks,num_minibatches", [(2, 6, 2), (3, 4, 2), (4, 3, 4), (5, 2, 5)])
def test_minibatches_hold_every_task_in_equal_shares(per_task, num_tasks, num_minibatches):
    B = per_task * num_tasks
    task_ids = torch.arange(num_tasks).repeat_interleave(per_task)[torch.randperm(B, generator=torch.Generator().manual_seed(1))]
    st = RolloutStorage(2, B, {"state": (20,)}, {"state": torch.float32}, 10, 1, 4, "cpu", "int16_mm",
                        Columns(task_ids, task_ids == 0, torch.ones(B)))
    splits = set()
    for seed in range(20):
        sets = list(st.minibatch_indices(num_minibatches, torch.Generator().manual_seed(seed)))
        assert sorted(torch.cat(sets).tolist()) == list(range(B))  # a partition of the env columns
        assert all(len(idx) == B // num_minibatches for idx in sets)
        counts = torch.stack([torch.bincount(task_ids[idx], minlength=num_tasks) for idx in sets])
        # each task's envs spread over the minibatches as evenly as they divide
        assert ((counts == per_task // num_minibatches) | (counts == -(-per_task // num_minibatches))).all()
        splits.add(tuple(sorted(tuple(sorted(i.tolist())) for i in sets)))
    assert len(splits) > 1  # still random
