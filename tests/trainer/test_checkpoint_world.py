"""The world a checkpoint was trained in, read back from its stored config: rules it predates are
the old world's, never today's defaults."""
from __future__ import annotations

from omegaconf import OmegaConf

from auxdistill.config.schema import LEGACY_WORLD, TrainConfig
from auxdistill.evaluate import train_config_of


def _stored(**world) -> dict:
    cfg = OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    if world.pop("drop_world", False):
        del cfg["world"]
    else:
        cfg["world"].update(world)
    return {"config": cfg}


def test_a_checkpoint_without_world_rules_is_the_legacy_world():
    assert train_config_of(_stored(drop_world=True)).world == LEGACY_WORLD


def test_a_checkpoint_from_before_the_rest_pose_keeps_the_tucked_arm_and_its_other_rules():
    stored = _stored(arm_step=0.025)
    del stored["config"]["world"]["rest_pose"]
    world = train_config_of(stored).world
    assert world.rest_pose == "tucked" and world.arm_step == 0.025


def test_a_stored_rest_pose_is_kept():
    assert train_config_of(_stored(rest_pose="forward")).world.rest_pose == "forward"


def test_a_checkpoint_from_before_the_open_grasp_rule_keeps_ending_open_tasks_on_any_wrong_grasp():
    stored = _stored(self_collision=False)
    del stored["config"]["world"]["open_grasp_rule"]
    world = train_config_of(stored).world
    assert world.open_grasp_rule == "any_grasp" and world.self_collision is False
    assert train_config_of(_stored()).world.open_grasp_rule == "first_grasp"  # stored: kept


def test_a_checkpoint_from_before_the_force_rule_keeps_the_instant_force_limit():
    stored = _stored(open_grasp_rule="any_grasp")
    del stored["config"]["world"]["force_rule"]
    world = train_config_of(stored).world
    assert world.force_rule == "instant" and world.open_grasp_rule == "any_grasp"
    assert train_config_of(_stored(force_rule="accumulated")).world.force_rule == "accumulated"  # stored: kept


def test_a_run_from_before_a_world_rule_resumes_only_with_the_rule_it_ran():
    from auxdistill.resume import config_changes, with_schema_defaults

    stored = _stored()
    del stored["config"]["world"]["open_grasp_rule"]  # trained before the key: any wrong grasp ended
    today = OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    assert config_changes(with_schema_defaults(stored["config"]), with_schema_defaults(today)) == [
        "world.open_grasp_rule: 'any_grasp' -> 'first_grasp'"]
    today["world"]["open_grasp_rule"] = "any_grasp"
    assert config_changes(with_schema_defaults(stored["config"]), with_schema_defaults(today)) == []


def test_a_run_from_before_world_rules_existed_resumes_only_in_the_legacy_world():
    from auxdistill.resume import config_changes, with_schema_defaults

    today = OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    changes = config_changes(with_schema_defaults(_stored(drop_world=True)["config"]), with_schema_defaults(today))
    assert "world.release_rule: 'free' -> 'habitat'" in changes and "world.arm_step: 0.1 -> 0.05" in changes


def test_a_checkpoint_from_before_the_skill_force_limit_kept_its_one_limit_for_every_task():
    stored = _stored()
    del stored["config"]["sim"]["skill_force_threshold"]
    stored["config"]["sim"]["force_threshold"] = 12_000.0
    sim = train_config_of(stored).sim
    assert (sim.force_threshold, sim.skill_force_threshold) == (12_000.0, 12_000.0)
    assert train_config_of(_stored()).sim.skill_force_threshold == 10_000.0  # stored: kept


def test_a_run_resumes_only_with_the_force_limits_it_ran():
    from auxdistill.resume import config_changes, with_schema_defaults

    stored = _stored()
    del stored["config"]["sim"]["skill_force_threshold"]  # one 30 kN limit for every task
    today = OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    assert config_changes(with_schema_defaults(stored["config"]), with_schema_defaults(today)) == [
        "sim.skill_force_threshold: 30000.0 -> 10000.0"]
    today["sim"]["skill_force_threshold"] = 30_000.0
    assert config_changes(with_schema_defaults(stored["config"]), with_schema_defaults(today)) == []
