"""The task specs are functions of the world-state record alone: a record filled by hand (as a
second backend of the world would fill it) gives their stages, successes, failures and rewards,
with no simulator."""
from __future__ import annotations

import dataclasses

import pytest
import torch

from tasks.catalog import RECEPTACLE_IDS, TASK_HORIZONS, TASK_OF_ENV, WORLD_ENVS
from tasks.registry import TASK_SPECS, task_spec
from tasks.world_record import DISTANCES, WorldRecord


RULES = ("open_reward", "open_grasp_rule")  # the world's rules: strings, not tensors


def record(**values) -> WorldRecord:
    """A record of 2 sub-scenes, all False / 0 but `values` (lists, one entry per sub-scene)."""
    fields = {f.name: f for f in dataclasses.fields(WorldRecord)}
    out = dict(receptacle=torch.tensor([0, 0]), delta={n: torch.zeros(2) for n in DISTANCES},
               stage=torch.zeros(2, dtype=torch.long), stage_steps=torch.zeros(2, dtype=torch.long))
    for name in fields:
        if name not in out and name not in RULES:
            out[name] = torch.zeros(2) if name.startswith(("dist_", "obj_speed")) else torch.zeros(2, dtype=torch.bool)
    for name, v in values.items():
        if name == "delta":
            out["delta"].update({k: torch.tensor(x, dtype=torch.float32) for k, x in v.items()})
        elif name in RULES:
            out[name] = v
        else:
            out[name] = torch.tensor(v, dtype=out[name].dtype)
    return WorldRecord(**out)


FAR = dict(dist_obj_goal=[1.0, 1.0], dist_ee_rest=[1.0, 1.0])


def test_every_env_id_names_a_spec_and_its_horizon():
    assert set(TASK_OF_ENV.values()) <= set(TASK_SPECS)
    for env_id, (task, steps, _) in WORLD_ENVS.items():
        assert task_spec(task).horizon == steps == TASK_HORIZONS[task], env_id
    with pytest.raises(ValueError, match="unknown task 'fly'"):
        task_spec("fly")


def test_rearrange_stages_success_and_reward():
    spec = task_spec("rearrange")
    w = record(opened=[False, True], picked=[False, False], **FAR)
    assert spec.stage(w).tolist() == [0, 1]
    w = record(picked=[True, True], holding_obj=[True, False], placed=[False, True], first_place=[False, True],
               delta={"ee_obj": [0.5, 0.5], "obj_goal": [0.25, 0.25]}, **FAR)
    assert spec.stage(w).tolist() == [2, 2]
    # holding: the object->goal term; placed and released: no distance term, the place bonus
    assert spec.reward(w, torch.tensor([False, True])).tolist() == [0.25, 1.0 + 10.0]
    at_goal = record(dist_obj_goal=[0.1, 0.1], obj_speed=[0.0, 0.5], dist_ee_rest=[1.0, 1.0])
    assert spec.success(at_goal).tolist() == [True, False]  # the object must be at rest too


def test_the_stage_caps_fail_an_episode():
    spec = task_spec("rearrange")
    w = record(stage=[0, 1], stage_steps=[600, 699], **FAR)
    assert spec.fail(w).tolist() == [True, False]


def test_open_reward_rule_and_wrong_grasp():
    spec = task_spec("open_fridge")
    w = record(receptacle=[RECEPTACLE_IDS["fridge"]] * 2, holding_drawer=[True, False], first_open=[False, True],
               delta={"ee_handle": [0.1, 0.1], "joint_open": [0.2, 0.2]}, open_grasp_rule="any_grasp", **FAR)
    assert spec.wrong_grasp(w).tolist() == [True, False] and spec.fail(w).tolist() == [True, False]
    r = spec.reward(w, torch.tensor([False, False]))
    assert r.tolist() == pytest.approx([0.1 + 2.0 - 5.0, 0.1 + 2.0 + 5.0])
    paper = dataclasses.replace(w, open_reward="paper")
    assert not spec.wrong_grasp(paper).any()
    assert spec.reward(paper, torch.tensor([False, False])).tolist() == pytest.approx([0.1, 0.1 + 5.0])


def test_under_the_first_grasp_rule_only_the_episodes_first_grasp_can_be_wrong():
    spec = task_spec("open_cabinet")
    cab = [RECEPTACLE_IDS["cabinet"]] * 2
    # the first grasp: the object (wrong: ends with penalty 5) and the drawer's handle (the grasp bonus)
    first = record(receptacle=cab, first_grasp=[True, True], holding_obj=[True, False], holding_drawer=[False, True],
                   first_handle_grasp=[False, True], **FAR)
    assert spec.wrong_grasp(first).tolist() == [True, False] and spec.fail(first).tolist() == [True, False]
    assert spec.reward(first, torch.tensor([False, False])).tolist() == [-5.0, 5.0]
    # after the handle: gripping the object in the open drawer, or the fridge's handle, ends nothing
    later = record(receptacle=cab, holding_obj=[True, False], holding_fridge=[False, True], **FAR)
    assert not spec.wrong_grasp(later).any() and not spec.fail(later).any()
    assert spec.wrong_grasp(dataclasses.replace(later, open_grasp_rule="any_grasp")).tolist() == [True, True]


def test_under_the_first_grasp_rule_success_needs_the_gripper_empty():
    spec = task_spec("open_fridge")
    at_rest_open = dict(receptacle=[RECEPTACLE_IDS["fridge"]] * 2, receptacle_open=[True, True],
                        dist_ee_rest=[0.1, 0.1], dist_obj_goal=[1.0, 1.0])
    w = record(holding_fridge=[True, False], **at_rest_open)
    assert spec.success(w).tolist() == [False, True]
    assert spec.success(dataclasses.replace(w, open_grasp_rule="any_grasp")).tolist() == [True, True]


def test_pick_keeps_the_object_and_fails_on_a_drop():
    spec = task_spec("pick")
    assert spec.release_blocked(torch.tensor([0.0, 9.0])).all()
    assert task_spec("place").release_blocked(torch.tensor([0.1, 0.2])).tolist() == [False, True]
    w = record(release_event=[True, False], holding_obj=[False, True], dist_ee_rest=[1.0, 0.1],
               dist_obj_goal=[1.0, 1.0])
    assert spec.fail(w).tolist() == [True, False] and spec.success(w).tolist() == [False, True]
    cat = task_spec("category_pick")
    assert cat.fail(record(distractor_grip=[False, True], **FAR)).tolist() == [False, True]


def test_start_states_are_declared_not_applied():
    assert task_spec("place").starts_holding and not task_spec("pick").starts_holding
    assert task_spec("open_cabinet").start_receptacle == "cabinet"
    assert task_spec("coordinate_pick").needs_distractors and not task_spec("pick_from_fridge").needs_distractors
