"""The batched multi-task env (tasks/multitask/) on CPU, with the deterministic test env of
tasks/testing.py (horizon 5 / reward scale 1 for variant A, 3 / 2 for variant B) and, for a real
ManiSkill env, PickCube-v1. GPU checks are marked `gpu` and skip without CUDA."""
from __future__ import annotations

import gc
import time

import gymnasium as gym
import pytest
import torch

import tasks.testing  # noqa: F401  (registers the test env ids)
from tasks.multitask import VectorTaskEnv, WorkerError, env_make_kwargs, episode_seed, make_multitask_env
from tasks.testing import TEST_ENV_B_ID, TEST_ENV_ID
from tests.marks import needs_physx_cuda

A, Bv = TEST_ENV_ID, TEST_ENV_B_ID
HORIZON = {A: 5, Bv: 3}
SCALE = {A: 1.0, Bv: 2.0}
M = 2
TASKS = [A, Bv, A]  # main + 2 aux (the same env may appear twice under different task ids)


def _gone(procs, timeout=10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(p.is_alive() for p in procs):
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def pool():
    env = make_multitask_env(TASKS, M, num_workers=2, seed=7, num_tasks_max=8)
    yield env
    env.close()


def _actions(n, a0=0.0, terminate=()):
    a = torch.zeros(n, 10)
    a[:, 0] = a0
    for b in terminate:
        a[b, 1] = 1.0
    return a


@pytest.mark.slow
def test_layout_and_ids(pool):
    assert pool.num_envs == M * len(TASKS)
    assert pool.task_index.tolist() == [0, 0, 1, 1, 2, 2]
    assert pool.onehot_index.tolist() == [0, 0, 1, 1, 2, 2]
    assert pool.obs_shapes == {"state": (4,), "task_onehot": (8,)}
    obs, info = pool.reset(seed=7)
    assert obs["state"].dtype == torch.float32 and obs["state"].shape == (6, 4)
    assert torch.equal(obs["task_onehot"], torch.nn.functional.one_hot(pool.onehot_index, 8).float())
    assert info["task_index"].tolist() == pool.task_index.tolist()
    for k in ("plan_receptacle", "plan_picked", "plan_opened", "plan_holding", "plan_stage", "success",
              "episode_done", "episode_return", "episode_length", "episode_success", "episode_picked",
              "episode_opened", "episode_failed", "episode_wrong_pick"):
        assert info[k].shape == (6,), k


@pytest.mark.slow
def test_custom_onehot_ids():
    # e.g. the RL Curriculum's main task under a fresh id
    env = make_multitask_env(TASKS, M, onehot_index=[7, 1, 2], num_workers=2, seed=7, num_tasks_max=8)
    try:
        env.reset(seed=7)
        obs, *_, info = env.step(_actions(6))
        assert obs["task_onehot"].argmax(1).tolist() == [7, 7, 1, 1, 2, 2]
        assert info["onehot_index"].tolist() == [7, 7, 1, 1, 2, 2]
        assert env.task_index.tolist() == [0, 0, 1, 1, 2, 2]
    finally:
        env.close()
    with pytest.raises(ValueError, match="onehot_index"):
        make_multitask_env(TASKS, M, onehot_index=[8, 1, 2], num_workers=2, seed=7, num_tasks_max=8)


@pytest.mark.slow
def test_slot_tasks_survive_partial_resets(pool):
    pool.reset(seed=3)
    gen = torch.Generator().manual_seed(0)
    dones = torch.zeros(6, dtype=torch.long)
    for _ in range(17):
        term = [b for b in range(6) if torch.rand(1, generator=gen).item() < 0.2]
        obs, r, te, tr, info = pool.step(_actions(6, terminate=term))
        dones += info["episode_done"].long()
        assert pool.task_index.tolist() == [0, 0, 1, 1, 2, 2]
        assert info["task_index"].tolist() == [0, 0, 1, 1, 2, 2]
        for b in range(6):
            task = TASKS[b // M]
            # the env's own parameters show which task the slot's instance runs
            assert obs["state"][b, 2].item() == SCALE[task]
            assert obs["state"][b, 3].item() == HORIZON[task]
            assert obs["task_onehot"][b].argmax().item() == b // M
            assert info["plan_receptacle"][b].item() == (0 if task == A else 1)
    # slots finished at different times: resets really were partial
    assert (dones > 0).all() and len(set(dones.tolist())) > 1


@pytest.mark.slow
def test_auto_reset_and_episode_stats(pool):
    obs, _ = pool.reset(seed=11)
    x0 = obs["state"][:, 0].clone()
    # slot 0 (task A) terminates with success at its 2nd step; the rest run to their horizons.
    for t in range(1, 6):
        term = [0] if t == 2 else []
        prev = obs
        obs, r, te, tr, info = pool.step(_actions(6, a0=0.5, terminate=term))
        for b in range(6):
            task = TASKS[b // M]
            step_in_episode = prev["state"][b, 1].item() + 1
            assert r[b].item() == pytest.approx(SCALE[task] * (step_in_episode + 0.5))
        done = info["episode_done"]
        assert torch.equal(done, te | tr)
        if t == 2:
            assert te[0] and info["success"][0] and info["episode_success"][0]
            # picked at the last step (the test env picks from its 2nd step on), not after the reset
            assert info["episode_picked"][0] and not info["plan_picked"][0]
            assert not info["episode_picked"][1:].any()  # unfinished slots
            assert info["episode_return"][0].item() == pytest.approx(1.5 + 2.5)
            assert info["episode_length"][0].item() == 2
        if t == 3:  # variant B (slots 2, 3) truncates at its horizon of 3
            for b in (2, 3):
                assert tr[b] and not te[b] and not info["episode_success"][b]
                assert info["episode_return"][b].item() == pytest.approx(2.0 * (1.5 + 2.5 + 3.5))
                assert info["episode_length"][b].item() == 3
        if t == 5:
            for b in (1, 4, 5):  # variant A truncates at 5
                assert tr[b]
                assert info["episode_return"][b].item() == pytest.approx(sum(k + 0.5 for k in range(1, 6)))
                assert info["episode_length"][b].item() == 5
        for b in torch.nonzero(done).flatten().tolist():
            # final_obs is the pre-reset obs: the finished episode's x0, one step after `prev`
            fin = info["final_obs"]["state"][b]
            assert fin[1].item() == prev["state"][b, 1].item() + 1
            assert fin[0].item() == prev["state"][b, 0].item()
            assert torch.equal(info["final_obs"]["task_onehot"][b], obs["task_onehot"][b])
            # the returned obs starts a new episode, and plan_* describe it
            assert obs["state"][b, 1].item() == 0.0
            assert info["plan_stage"][b].item() == 0
            assert obs["state"][b, 0].item() != fin[0].item()
        for b in torch.nonzero(~done).flatten().tolist():
            assert obs["state"][b, 1].item() == prev["state"][b, 1].item() + 1
            assert info["plan_stage"][b].item() == obs["state"][b, 1].item()
            assert info["episode_return"][b].item() == 0.0
    assert x0[1].item() != obs["state"][1, 0].item()


def _rollout(env, seed, steps=12):
    obs, _ = env.reset(seed=seed)
    out = [obs["state"].clone()]
    gen = torch.Generator().manual_seed(1)
    for _ in range(steps):
        a = torch.rand(env.num_envs, 10, generator=gen) * 2 - 1
        obs, r, te, tr, info = env.step(a)
        out += [obs["state"].clone(), r.clone(), info["final_obs"]["state"][te | tr].clone()]
        out += [info[k].clone() for k in ("episode_done", "episode_return", "episode_success", "episode_picked",
                                          "episode_opened", "episode_failed", "episode_wrong_pick")]
    return out


@pytest.mark.slow
def test_determinism_same_seed_any_worker_count(pool):
    first = _rollout(pool, seed=5)
    again = _rollout(pool, seed=5)
    other = make_multitask_env(TASKS, M, num_workers=1, seed=0)
    try:
        one_worker = _rollout(other, seed=5)
        different = _rollout(other, seed=6)
    finally:
        other.close()
    for x, y, z in zip(first, again, one_worker):
        assert torch.equal(x, y) and torch.equal(x, z)
    assert not torch.equal(first[0], different[0])
    # episode k of slot b uses episode_seed(seed, b, k): all slots start differently
    assert len(set(first[0][:, 0].tolist())) == 6
    assert episode_seed(5, 0, 0) != episode_seed(5, 1, 0) != episode_seed(5, 0, 1)


@pytest.mark.slow
def test_vector_backend_matches_pool(pool):
    """The single-batch (GPU-path) wrapper, run here on CPU with the test env hosting every task
    in its sub-scenes via scene_tasks, gives exactly the pool's rollout."""
    vec = make_multitask_env(TASKS, M, sim_backend="physx_cuda", seed=0)
    try:
        assert isinstance(vec, VectorTaskEnv)
        assert vec.env.unwrapped.scene_tasks == [TASKS[b // M] for b in range(6)]
        for x, y in zip(_rollout(pool, seed=9), _rollout(vec, seed=9)):
            assert torch.equal(x, y)
    finally:
        vec.close()


@pytest.mark.slow
def test_failed_and_wrong_pick_episodes_on_both_backends(pool):
    """The world's fail / wrong_pick on an episode's last step become episode_failed /
    episode_wrong_pick (read before the auto-reset; the test env fails on a[2] > 0.5 and calls
    it a wrong pick when a[3] > 0.5 too), on the pool and on the single batch."""
    vec = make_multitask_env(TASKS, M, sim_backend="physx_cuda", seed=0)
    try:
        for env in (pool, vec):
            env.reset(seed=4)
            a = _actions(6, terminate=[4])  # slot 4: success
            a[0, 2] = 1.0  # slot 0: failure
            a[2, 2] = a[2, 3] = 1.0  # slot 2: a wrong pick
            a[3, 3] = 1.0  # slot 3: wrong_pick's flag alone is no failure
            _, _, term, _, info = env.step(a)
            assert term.tolist() == [True, False, True, False, True, False]
            assert info["episode_failed"].tolist() == [True, False, True, False, False, False]
            assert info["episode_wrong_pick"].tolist() == [False, False, True, False, False, False]
            assert info["episode_success"].tolist() == [False, False, False, False, True, False]
            _, _, _, _, info = env.step(_actions(6))  # the new episodes carry nothing over
            assert not info["episode_failed"].any() and not info["episode_wrong_pick"].any()
    finally:
        vec.close()


@pytest.mark.slow
def test_episode_index_starts_the_listed_episodes_on_both_backends(pool):
    """reset(options={"episode_index": ...}) starts episode i of each slot's fixed list (the test
    env's x0 = i / 1000) on every worker and on the single batch; later episodes auto-reset as
    usual."""
    index = [7, 0, 3, 12, 5, 999]
    vec = make_multitask_env(TASKS, M, sim_backend="physx_cuda", seed=0)
    try:
        for env in (pool, vec):
            obs, _ = env.reset(seed=3, options={"episode_index": index})
            assert obs["state"][:, 0].tolist() == pytest.approx([i / 1000 for i in index])
            for _ in range(3):  # past the horizon of Bv: its slots auto-reset to seeded episodes
                obs, *_ = env.step(_actions(6))
            assert obs["state"][2, 0].item() != pytest.approx(index[2] / 1000)
            assert obs["state"][0, 0].item() == pytest.approx(index[0] / 1000)  # still episode 7
    finally:
        vec.close()


@pytest.mark.slow
def test_episode_index_bad_input(pool):
    with pytest.raises(ValueError, match="6 slots"):
        pool.reset(options={"episode_index": [0, 1]})
    with pytest.raises(ValueError, match="negative"):
        pool.reset(options={"episode_index": [0, 1, 2, 3, 4, -1]})
    with pytest.raises(ValueError, match="unknown reset options.*'env_idx'"):
        pool.reset(options={"env_idx": [0]})
    stock = make_multitask_env(["PickCube-v1"], 1, num_workers=1, seed=0)
    try:
        with pytest.raises(ValueError, match="PickCube-v1.*no episode_index"):
            stock.reset(options={"episode_index": [0]})
    finally:
        stock.close()


@pytest.mark.slow
def test_bad_input():
    with pytest.raises(ValueError, match="unknown env ids.*NoSuchTask-v0"):
        make_multitask_env([A, "NoSuchTask-v0"], 1)
    with pytest.raises(ValueError, match="envs_per_task"):
        make_multitask_env([A], 0)
    with pytest.raises(ValueError, match="empty"):
        make_multitask_env([], 2)
    with pytest.raises(ValueError, match="onehot_index"):
        make_multitask_env([A, Bv], 1, onehot_index=[0, 8], num_tasks_max=8)
    with pytest.raises(ValueError, match="obs_mode"):
        make_multitask_env([A], 1, obs_mode="pointcloud")


@pytest.mark.slow
def test_close_and_gc_leave_no_workers():
    env = make_multitask_env([A, Bv], 1, num_workers=2)
    procs = env.worker_processes
    assert all(p.is_alive() for p in procs)
    env.reset()
    env.close()
    env.close()  # idempotent
    assert _gone(procs)
    with pytest.raises(RuntimeError, match="closed"):
        env.step(torch.zeros(2, 10))
    env = gym.make("FetchMultiTask-v0", tasks=[A], envs_per_task=2, num_workers=2)
    procs = env.worker_processes
    env.reset()
    del env
    gc.collect()
    assert _gone(procs)


@pytest.mark.slow
def test_worker_crash_names_worker_and_env():
    env = make_multitask_env([A, Bv], 1, num_workers=2, env_kwargs={Bv: {"crash_at_step": 2}})
    procs = env.worker_processes
    env.reset()
    env.step(torch.zeros(2, 10))
    with pytest.raises(WorkerError, match=r"worker 1 .*exit code 3.*slot 1 \(AuxDistillTestEnvB-v0\)"):
        env.step(torch.zeros(2, 10))
    assert _gone(procs)
    with pytest.raises(WorkerError, match="earlier failure"):
        env.step(torch.zeros(2, 10))


@pytest.mark.slow
def test_worker_exception_is_reported():
    env = make_multitask_env([A, Bv], 1, num_workers=1, env_kwargs={A: {"raise_at_step": 1}})
    procs = env.worker_processes
    env.reset()
    with pytest.raises(WorkerError, match=r"worker 0 .*slot 0 \(AuxDistillTestEnv-v0\)(.|\n)*injected failure"):
        env.step(torch.zeros(2, 10))
    assert _gone(procs)


@pytest.mark.slow
def test_env_construction_error_is_reported():
    with pytest.raises(WorkerError, match=r"worker 1 .*slot 1 \(AuxDistillTestEnvB-v0\)(.|\n)*unknown test variant"):
        make_multitask_env([A, Bv], 1, num_workers=2, env_kwargs={Bv: {"variant": "nope"}})


@pytest.mark.slow
def test_depth_obs_through_shared_memory():
    env = make_multitask_env([A, Bv], 1, num_workers=2, obs_mode="depth", camera_size=6)
    try:
        obs, _ = env.reset(seed=2)
        assert env.obs_shapes["depth"] == (1, 6, 6)
        obs, *_, info = env.step(_actions(2, a0=0.0))
        assert obs["depth"].dtype == torch.float32 and obs["depth"].shape == (2, 1, 6, 6)
        expect = (obs["state"][:, 0] + obs["state"][:, 1]).view(2, 1, 1, 1).expand(2, 1, 6, 6)
        assert torch.allclose(obs["depth"], expect)
    finally:
        env.close()


@pytest.mark.slow
def test_maniskill_pickcube_pool():
    env = make_multitask_env(["PickCube-v1"], 2, num_workers=2, seed=0)
    try:
        obs, info = env.reset()
        assert obs["state"].shape == (2, 42)
        assert info["plan_stage"].tolist() == [0, 0]  # defaults for an env without plan info
        for _ in range(3):
            obs, r, te, tr, info = env.step(torch.rand(2, 10) * 2 - 1)
            assert torch.isfinite(r).all() and torch.isfinite(obs["state"]).all()
    finally:
        env.close()


def test_world_envs_get_the_world_kwargs():
    kw = env_make_kwargs("FetchPick-v0", 1, "physx_cpu", "depth", 32, "eval", "easy", ["open"], None, "base",
                      {"FetchPick-v0": {"data_dir": "/x"}, "FetchPlace-v0": {"data_dir": "/y"}})
    assert (kw["target_frame"], kw["camera_size"], kw["split"], kw["difficulty"]) == ("base", 32, "eval", "easy")
    assert kw["receptacles"] == ["open"] and kw["force_threshold"] is None and kw["data_dir"] == "/x"
    assert kw["reward_mode"] == "normalized_dense"  # stated, not left to ManiSkill's default
    assert kw["skill_force_threshold"] == "same"  # the skills take the one limit given
    kw = env_make_kwargs("FetchPick-v0", 1, "physx_cpu", "state", 64, "train", "all", None, 30_000.0, "base", {},
                         skill_force_threshold=10_000.0)
    assert (kw["force_threshold"], kw["skill_force_threshold"]) == (30_000.0, 10_000.0)


@pytest.mark.slow
@pytest.mark.parametrize("device,sim,render", [("cuda:3", "physx_cuda:3", "sapien_cuda:3"),
                                                ("cuda", "physx_cuda", None), (None, "physx_cuda", None)])
def test_a_gpu_index_places_simulation_and_rendering_on_that_gpu(monkeypatch, device, sim, render):
    """device="cuda:k" (a data-parallel rank's GPU) reaches ManiSkill as physx_cuda:k and
    sapien_cuda:k; ManiSkill's bare "cuda" would put every rank's simulator on the first GPU."""
    import tasks.multitask as MT

    seen = {}

    class Stop(Exception):
        pass

    def fake_vector_env(env_ids, m, onehot, k, kwargs, seed):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr(MT, "VectorTaskEnv", fake_vector_env)
    monkeypatch.setattr(MT, "require_physx_gpu", lambda: None)  # no GPU physics here
    with pytest.raises(Stop):
        make_multitask_env(["FetchRearrange-v0", "FetchPick-v0"], 2, sim_backend="physx_cuda", device=device)
    assert {kw["sim_backend"] for kw in seen.values()} == {sim}
    assert {kw.get("render_backend") for kw in seen.values()} == {render}


@pytest.mark.slow
def test_the_learners_reward_is_the_dense_reward_over_ten():
    rewards = {}
    for mode in ("dense", "normalized_dense"):
        env = gym.make("FetchPick-v0", num_envs=1, obs_mode="state", split="eval", reward_mode=mode)
        try:
            env.reset(seed=3)
            gen = torch.Generator().manual_seed(0)
            rewards[mode] = torch.stack([env.step(torch.rand(1, 10, generator=gen) * 2 - 1)[1].reshape(())
                                         for _ in range(30)])
        finally:
            env.close()
    assert rewards["dense"].abs().max() > 0  # the random arm moves shape the reward
    torch.testing.assert_close(rewards["normalized_dense"], rewards["dense"] / 10.0)


@pytest.mark.slow
def test_vector_backend_with_maniskill_env_on_cpu():
    """The GPU-path wrapper around a real ManiSkill env (physx_cpu, one sub-scene): per-slot
    horizon from the registry, partial reset through env_idx, seeds through reset(seed=[...])."""
    kw = {"PickCube-v1": env_make_kwargs("PickCube-v1", 1, "physx_cpu", "state", 64, "train", "all",
                                      None, None, "start", {})}
    assert "target_frame" not in kw["PickCube-v1"]  # stock envs get no world kwargs
    env = VectorTaskEnv(["PickCube-v1"], 1, [0], 8, kw, seed=0)
    try:
        assert env._horizon.tolist() == [50]
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=4)
            states = [obs["state"].clone()]
            gen = torch.Generator().manual_seed(0)
            for t in range(1, 53):
                obs, r, te, tr, info = env.step(torch.rand(1, 10, generator=gen) * 2 - 1)
                states.append(obs["state"].clone())
                if t == 50:
                    assert info["episode_done"][0] and info["episode_length"][0].item() == 50
                    assert tr[0]
            runs.append(states)
        for x, y in zip(*runs):
            assert torch.allclose(x, y)
        # the auto-reset (which re-seeds only the finished sub-scenes) starts exactly the episode
        # that ManiSkill's own reset with that episode's seed starts
        after_auto_reset = runs[0][50]
        raw, _ = env.env.reset(seed=[episode_seed(4, 0, 1)])
        assert torch.allclose(env._contract(raw)["state"], after_auto_reset)
        raw, _ = env.env.reset(seed=[episode_seed(4, 0, 2)])
        assert not torch.allclose(env._contract(raw)["state"], after_auto_reset)
    finally:
        env.close()


@pytest.mark.slow
def test_rebuild_draws_new_scenes_in_a_batch_that_builds_once():
    """reset(options={"rebuild": True}) builds the sub-scenes anew. Here a world env on CPU built
    once like a GPU batch (reconfiguration_freq=0): seeded resets alone keep its layout and object,
    a rebuild draws them from the seed, as a fresh env does."""
    import tasks.world_envs  # noqa: F401  (registers the world env ids)

    kw = env_make_kwargs("FetchPick-v0", 1, "physx_cpu", "state", 64, "train", "all", None, None,
                         "start", {})
    kw = {"FetchPick-v0": {**kw, "reconfiguration_freq": 0}}
    env = VectorTaskEnv(["FetchPick-v0"], 1, [0], 8, kw, seed=0)
    other = VectorTaskEnv(["FetchPick-v0"], 1, [0], 8, kw, seed=7)
    try:
        u = env.env.unwrapped

        def scene(e=env):
            return e.env.unwrapped.layouts[0].seed, e.env.unwrapped.categories[0]

        built = scene()
        # the first build is drawn from the env's seed (not ManiSkill's fixed build seeds), as a
        # rebuild with that seed draws it
        assert scene(other) != built
        other.reset(seed=0, options={"rebuild": True})
        assert scene(other) == built
        for seed in range(1, 4):
            env.reset(seed=seed)
            assert scene() == built  # a batch's resets draw episodes of the built scene only
        rebuilt = set()
        for seed in range(1, 4):
            obs, info = env.reset(seed=seed, options={"rebuild": True})
            rebuilt.add(scene())
            assert u.current_episodes[0]["layout"] == scene()[0]
            obs, *_ = env.step(torch.zeros(1, 10))  # steps on the new scene
            assert torch.isfinite(obs["state"]).all()
        assert len(rebuilt) > 1
        with pytest.raises(ValueError, match="'rebuild' must be True or False"):
            env.reset(options={"rebuild": "yes"})
    finally:
        env.close()
        other.close()


@pytest.mark.slow
def test_world_env_in_pool():
    """The real world env (tasks/world_envs.py) in the pool: contract state, plan info."""
    import tasks.world_envs  # noqa: F401  (registers the envs; an ImportError here is a failure)

    assert "FetchRearrange-v0" in gym.registry
    env = make_multitask_env(["FetchRearrange-v0"], 1, num_workers=1, seed=0)
    try:
        obs, info = env.reset()
        assert obs["state"].shape == (1, 20) and obs["task_onehot"].shape == (1, 8)
        for _ in range(3):
            obs, r, te, tr, info = env.step(torch.zeros(1, 10))
            assert torch.isfinite(r).all() and torch.isfinite(obs["state"]).all()
        assert info["plan_receptacle"].item() in (0, 1, 2)
    finally:
        env.close()


@pytest.mark.slow
@needs_physx_cuda
def test_gpu_pickcube_batch():
    env = make_multitask_env(["PickCube-v1"], 8, sim_backend="physx_cuda", seed=0)
    try:
        obs, info = env.reset()
        assert obs["state"].is_cuda and obs["state"].shape[0] == 8
        dones = 0
        for _ in range(60):
            obs, r, te, tr, info = env.step(torch.rand(8, 10, device=env.device) * 2 - 1)
            assert r.is_cuda and torch.isfinite(r).all()
            dones += int(info["episode_done"].sum())
        assert dones >= 8  # PickCube-v1 truncates at 50 steps
        assert (info["episode_length"][info["episode_done"]] > 0).all()
    finally:
        env.close()


@pytest.mark.slow
@needs_physx_cuda
def test_gpu_determinism():
    env = make_multitask_env(["PickCube-v1"], 4, sim_backend="physx_cuda", seed=3)
    try:
        outs = [[o.cpu() for o in _rollout(env, seed=3, steps=5)] for _ in range(2)]
    finally:
        env.close()
    # Same seed, same episodes and trajectories up to float noise: not bit equality, which
    # PhysX GPU does not promise across resets of one scene (contact caches persist). This
    # tolerance is a choice, not yet checked on a GPU.
    for x, y in zip(*outs):
        torch.testing.assert_close(x, y, rtol=1e-4, atol=1e-4)
