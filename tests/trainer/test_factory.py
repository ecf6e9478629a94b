"""The env factory: what it asks tasks.multitask.make_multitask_env for, per stage and for eval."""
import sys
import types

from auxdistill.envs.factory import layouts_for, make_env
from auxdistill.envs.toy import ToyTaskEnv
from tests.trainer.conftest import typed_cfg


def _capture(monkeypatch):
    calls = []
    fake = types.ModuleType("tasks.multitask")
    fake.make_multitask_env = lambda **kw: calls.append(kw) or "env"
    monkeypatch.setitem(sys.modules, "tasks.multitask", fake)
    return calls


def test_kwargs_for_each_method_layout(monkeypatch):
    calls = _capture(monkeypatch)
    cfg = typed_cfg(["method=rl_curriculum", "obs=depth", "obs.camera_size=32", "obs.target_frame=base",
                     "sim.num_workers=3", "sim.force_threshold=25000", "sim.skill_force_threshold=8000"])
    names = [cfg.task.name] + [t.name for t in cfg.aux.tasks]
    ids = [cfg.task.env_id] + [t.env_id for t in cfg.aux.tasks]
    stage1, stage2 = layouts_for(names, ids, 2, cfg.task.max_tasks, True, True)
    make_env(stage1, cfg.task, cfg.obs, cfg.sim, seed=5)
    make_env(stage2, cfg.task, cfg.obs, cfg.sim, seed=6, split="eval", difficulty="hard", training=False)
    a, b = calls
    assert a["env_ids"] == ids[1:] and a["onehot_index"] == [1, 2, 3, 4, 5] and a["envs_per_task"] == 2
    assert b["env_ids"] == ids[:1] and b["onehot_index"] == [6] and b["envs_per_task"] == 12
    assert (a["force_threshold"], a["skill_force_threshold"]) == (25000.0, 8000.0)  # each kind its own
    assert (b["force_threshold"], b["skill_force_threshold"]) == (None, None)  # evaluation: no limit
    assert (b["split"], b["difficulty"]) == ("eval", "hard")
    for kw in (a, b):
        assert kw["obs_mode"] == "depth" and kw["camera_size"] == 32 and kw["num_workers"] == 3
        assert kw["target_frame"] == "base"
        assert kw["num_tasks_max"] == cfg.task.max_tasks and kw["sim_backend"] == cfg.sim.backend
        assert kw["receptacles"] == list(cfg.task.receptacles)


def test_the_worlds_rules_reach_the_env(monkeypatch):
    calls = _capture(monkeypatch)
    cfg = typed_cfg(["world.rest_pose=forward", "world.arm_step=0.025", "world.release_rule=free",
                     "world.open_reward=paper", "world.self_collision=true", "world.open_grasp_rule=any_grasp",
                     "world.force_rule=accumulated", "world.handle_hold=constraint",
                     "world.base_motion=navmesh"])
    layout = layouts_for([cfg.task.name], [cfg.task.env_id], 1, cfg.task.max_tasks, False, False)[0]
    make_env(layout, cfg.task, cfg.obs, cfg.sim, seed=0, world=cfg.world)
    assert calls[0]["world_kwargs"] == dict(arm_step=0.025, release_rule="free", open_reward="paper",
                                            rest_pose="forward", self_collision=True, open_grasp_rule="any_grasp",
                                            force_rule="accumulated", handle_hold="constraint",
                                            base_motion="navmesh")


def test_monolithic_puts_all_envs_on_the_main_task():
    cfg = typed_cfg(["method=monolithic"])
    names = [cfg.task.name] + [t.name for t in cfg.aux.tasks]
    ids = [cfg.task.env_id] + [t.env_id for t in cfg.aux.tasks]
    (layout,) = layouts_for(names, ids, 2, cfg.task.max_tasks, False, False)
    assert layout.tasks == (0,) and layout.num_envs == 2 * len(names)


def test_toy_switch_builds_the_toy_twin():
    cfg = typed_cfg(["sim.toy_env=true"])
    names = [cfg.task.name] + [t.name for t in cfg.aux.tasks]
    ids = [cfg.task.env_id] + [t.env_id for t in cfg.aux.tasks]
    (layout,) = layouts_for(names, ids, 2, cfg.task.max_tasks, True, False)
    env = make_env(layout, cfg.task, cfg.obs, cfg.sim, seed=0)
    assert isinstance(env, ToyTaskEnv) and env.num_envs == 12
    obs, info = env.reset(seed=0)
    assert obs["task_onehot"].argmax(-1).tolist() == layout.onehot_index
    for k in ("plan_receptacle", "plan_picked", "plan_opened", "plan_holding", "plan_stage"):
        assert info[k].shape == (12,)


def test_a_gpu_config_without_cuda_is_one_clear_error():
    import pytest
    import torch

    from auxdistill.envs.factory import EnvBuildError

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    cfg = typed_cfg(["sim=gpu"])
    layout = layouts_for([cfg.task.name], [cfg.task.env_id], 1, cfg.task.max_tasks, True, False)[0]
    with pytest.raises(EnvBuildError, match="need a CUDA GPU, and this torch build sees none"):
        make_env(layout, cfg.task, cfg.obs, cfg.sim, seed=0)


def test_a_run_with_a_train_backend_trains_there_and_evaluates_in_sim_backend(monkeypatch, tmp_path):
    """Galactic's protocol (sweeps/table1_galactic.yaml): training envs on the kinematic twin,
    every evaluation in sim.backend, the physics world."""
    import auxdistill.runner as runner_module
    from auxdistill.train import build_runner

    calls = _capture(monkeypatch)
    builders = []
    monkeypatch.setattr(runner_module, "Runner", lambda config, envs, *a, **k: builders.append(envs))
    cfg = typed_cfg(["method=monolithic", "sim.train_backend=kinematic"])
    (layout,) = layouts_for([cfg.task.name], [cfg.task.env_id], 2, cfg.task.max_tasks, False, False)
    build_runner(cfg, tmp_path, {})
    (envs,) = builders
    envs.train(layout, 0)
    envs.eval(layout, 1, "eval", "easy")
    assert [kw["sim_backend"] for kw in calls] == ["kinematic", "physx_cpu"]
    assert calls[0]["force_threshold"] == cfg.sim.force_threshold and calls[1]["force_threshold"] is None
