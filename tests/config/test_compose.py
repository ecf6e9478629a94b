"""Every config file composes and validates; bad values fail with one readable line."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from omegaconf.errors import ReadonlyConfigError

from auxdistill.config import ConfigError, validate
from auxdistill.config.store import CONF_DIR, GROUP_SCHEMAS, SWEEPS_DIR, compose_config
from auxdistill.tables.layouts import TABLES

GROUP_FILES = sorted(
    (p.parent.name, p.stem)
    for p in CONF_DIR.glob("*/*.yaml")
    if p.parent.name in (*GROUP_SCHEMAS, "experiment")
)
SWEEP_FILES = sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml"))


def compose_train(overrides: list[str]):
    return compose_config(overrides)


def test_every_config_group_is_covered():
    groups = {g for g, _ in GROUP_FILES}
    assert set(GROUP_SCHEMAS) | {"experiment"} == groups


@pytest.mark.parametrize("group,name", GROUP_FILES, ids=[f"{g}={n}" for g, n in GROUP_FILES])
def test_group_file_composes(group, name):
    overrides = [f"{group}={name}"]
    # A few files only make sense with a matching partner (the method needs aux tasks, or the
    # aux set needs the task it was written for); compose them in that pairing.
    if group == "aux" and name == "none":
        overrides.append("method=monolithic")
    if group == "aux" and name == "coordinate_pick":
        overrides += ["task=category_pick", "obs=rgb"]
    if group == "task" and name in ("pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge"):
        overrides += ["aux=none", "method=monolithic"]  # a skill alone: the default aux set holds it
    if group == "task" and name == "category_pick":
        overrides += ["aux=coordinate_pick", "obs=rgb"]
    cfg = compose_train(overrides)
    validate(cfg)
    assert OmegaConf.is_readonly(cfg)


@pytest.mark.parametrize("name", SWEEP_FILES)
@pytest.mark.parametrize("scale", ["smoke", "cpu", "paper"])
def test_sweep_file_composes(name, scale):
    cfg = compose_train([f"+sweep={name}", f"scale={scale}"])
    validate(cfg)
    # its own name, or, for a companion sweep, the name of the table it fills
    assert cfg.sweep == name or name in TABLES[cfg.sweep].companions


def test_defaults_are_the_paper_hyperparameters():
    cfg = compose_train([])
    assert cfg.method.name == "auxdistill" and cfg.method.distill_coef == 0.1
    assert cfg.method.distill_kl_reduction == "mean"  # the normalisation the paper's lambda was set in
    assert (cfg.ppo.gamma_main, cfg.ppo.gamma_aux) == (0.999, 0.99)
    assert (cfg.ppo.value_coef, cfg.ppo.entropy_coef, cfg.ppo.lr) == (0.5, 0.001, 3e-4)
    assert cfg.ppo.popart_beta == 3e-4 and cfg.ppo.rollout_steps == 128
    assert [t.name for t in cfg.aux.tasks] == [
        "pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge"
    ]


def test_scale_sets_budget_and_model_in_one_place():
    paper = compose_train(["scale=paper"])
    assert paper.scale.total_steps == 475_000_000
    assert paper.policy.visual_encoder == "resnet50" and paper.policy.hidden_size == 512
    assert paper.obs.mode == "depth" and paper.obs.camera_size == 256
    assert paper.scale.envs_per_task * 6 == 192  # the paper's 24 envs on each of 8 GPUs
    # A command-line override still beats the scale preset.
    custom = compose_train(["scale=paper", "policy.hidden_size=64"])
    assert custom.policy.hidden_size == 64


def test_experiment_budget_gives_way_to_a_command_line_scale():
    pick = compose_train(["experiment=cpu_pick"])
    assert (pick.task.name, pick.method.name, pick.aux.tasks) == ("pick", "monolithic", [])
    assert (pick.scale.name, pick.scale.total_steps, pick.scale.envs_per_task) == ("cpu_pick", 1_000_000, 8)
    assert (pick.ppo.lr, pick.ppo.epochs) == (1e-3, 4)  # ppo=small_budget
    assert pick.ppo.gamma_main == 0.99  # Pick's aux-task discount, not Rearrange's 0.999
    assert compose_train(["experiment=cpu_pick", "ppo.gamma_main=0.999"]).ppo.gamma_main == 0.999
    smoke = compose_train(["experiment=cpu_pick", "scale=smoke"])
    assert (smoke.scale.name, smoke.scale.total_steps) == ("smoke", 1536)
    assert smoke.task.name == "pick" and smoke.ppo.lr == 1e-3


@pytest.mark.parametrize("skill,env_id", [("place", "FetchPlace-v0"), ("open_fridge", "FetchOpenFridge-v0"),
                                          ("open_cabinet", "FetchOpenCabinet-v0"),
                                          ("pick_from_fridge", "FetchPickFromFridge-v0")])
def test_each_skill_benchmark_is_the_pick_benchmark_with_its_own_task(skill, env_id):
    pick = OmegaConf.to_container(compose_train(["experiment=cpu_pick"]))
    alone = OmegaConf.to_container(compose_train([f"experiment=cpu_{skill}"]))
    assert (alone["task"]["name"], alone["task"]["env_id"]) == (skill, env_id)
    pick.pop("task"), alone.pop("task")
    assert alone == pick


def test_the_rearrange_benchmark_pairs_auxdistill_with_no_distill_on_easy_episodes():
    ours = compose_train(["experiment=cpu_rearrange"])
    assert (ours.task.env_id, ours.task.difficulty, ours.method.name) == ("FetchRearrange-v0", "easy", "auxdistill")
    assert [t.name for t in ours.aux.tasks] == ["pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge"]
    assert ours.ppo.gamma_main == 0.999 and ours.scale.total_steps == 5_000_000
    validate(ours)
    theirs = OmegaConf.to_container(compose_train(["experiment=cpu_rearrange", "method=no_distill"]))
    ours = OmegaConf.to_container(ours)
    assert (ours.pop("method")["distill_coef"], theirs.pop("method")["distill_coef"]) == (0.1, 0.0)
    assert ours == theirs


def test_the_twin_benchmark_is_the_rearrange_benchmark_on_the_twin_at_20m_steps():
    base = OmegaConf.to_container(compose_train(["experiment=cpu_rearrange"]))
    for method in ("auxdistill", "no_distill", "monolithic"):
        twin = compose_train(["experiment=twin_rearrange", f"method={method}"])
        validate(twin)
        assert (twin.sim.backend, twin.scale.total_steps, twin.scale.envs_per_task) == ("kinematic", 20_000_000, 16)
        twin = OmegaConf.to_container(twin)
        assert twin["method"]["name"] == method
        for key in ("task", "aux", "ppo", "policy", "obs"):
            assert twin[key] == base[key], key
        # the twin's runs keep the tucked arm, the self-colliding physx Fetch, the one instant 30 kN
        # force limit, the free handle hold and physx's physical base they were started with; the
        # rest of the world is the same
        assert twin["world"] == {**base["world"], "rest_pose": "tucked", "self_collision": True,
                                 "open_grasp_rule": "any_grasp", "force_rule": "instant", "handle_hold": "free",
                                 "base_motion": "physical"}
        assert (twin["sim"]["force_threshold"], twin["sim"]["skill_force_threshold"]) == (30000.0, 30000.0)
        assert base["world"]["rest_pose"] == "forward" and base["world"]["self_collision"] is False
        assert base["world"]["open_grasp_rule"] == "first_grasp" and base["world"]["force_rule"] == "accumulated"
        assert base["world"]["handle_hold"] == "constraint" and base["world"]["base_motion"] == "navmesh"
        assert (base["sim"]["force_threshold"], base["sim"]["skill_force_threshold"]) == (30000.0, 10000.0)


def test_validated_config_is_read_only():
    cfg = validate(compose_train([]))
    with pytest.raises(ReadonlyConfigError):
        cfg.method.distill_coef = 0.5


@pytest.mark.parametrize(
    "overrides,fragment",
    [
        (["method.distill_coef=-0.5"], "method.distill_coef=-0.5 must be >= 0"),
        (["method=no_distill", "method.curriculum_aux_fraction=0.4"], "only rl_curriculum (and it always)"),
        (["method=rl_curriculum", "method.curriculum_aux_fraction=0"], "only rl_curriculum (and it always)"),
        (["method.train_aux_tasks=false"], "method.train_aux_tasks=False with method=auxdistill"),
        (["method=monolithic", "method.train_aux_tasks=true"], "only monolithic (and it always)"),
        (["ppo.popart_beta=0"], "ppo.popart_beta=0.0 must be in (0, 1]"),
        (["ppo.popart_beta=2"], "ppo.popart_beta=2.0 must be in (0, 1]"),
        (["sim.force_threshold=-5"], "sim.force_threshold=-5.0 must be > 0 N, or null"),
        (["sim.skill_force_threshold=0"], "sim.skill_force_threshold=0.0 must be > 0 N, or null"),
        (["sim.device=foo"], "sim.device='foo' is not cpu, cuda or cuda:<k>"),
        (["sim.train_backend=bullet"], "sim.train_backend='bullet' is not one of physx_cpu, physx_cuda, kinematic"),
        (["sim.train_backend=kinematic", "obs=rgb"], "sim.train_backend=kinematic has no colour renderer"),
        (["aux.tasks.0.env_id=FetchNope-v0"], "aux.tasks[0].env_id (aux task 'pick')='FetchNope-v0'"),
        (["scale.envs_per_task=0"], "scale.envs_per_task=0 must be >= 1"),
        (["experiment=cpu_pick", "scale.envs_per_task=3"],
         "3 envs (3 per task) are not divisible by ppo.num_minibatches=2"),
        (["aux=none"], "method=auxdistill needs aux tasks"),
        (["task.max_tasks=3"], "task.max_tasks=3 is smaller than the 6 task ids needed"),
        (["method=rl_curriculum", "task.max_tasks=6"], "smaller than the 7 task ids needed"),
        (["obs.mode=lidar"], "obs.mode='lidar' is not one of state, depth, rgb, rgbd"),
        (["obs.target_frame=hand"], "obs.target_frame='hand' is not one of ee, start, base"),
        (["world.arm_step=0.2"], "world.arm_step=0.2 must be in (0, 0.1] rad"),
        (["world.release_rule=never"], "world.release_rule='never' is not one of habitat, free"),
        (["world.open_reward=dense"], "world.open_reward='dense' is not one of reference, paper"),
        (["world.rest_pose=up"], "world.rest_pose='up' is not one of tucked, forward"),
        (["world.open_grasp_rule=last"], "world.open_grasp_rule='last' is not one of first_grasp, any_grasp"),
        (["world.force_rule=peak"], "world.force_rule='peak' is not one of accumulated, instant"),
        (["method.distill_kl_reduction=max"], "method.distill_kl_reduction='max' is not one of sum, mean"),
        (["ppo.lr_decay_horizon=0.5"], "ppo.lr_decay_horizon=0.5 must be >= 1"),
        (["ppo.depth_storage=float16"], "ppo.depth_storage='float16' is not one of int16_mm, float32"),
        (["task.difficulty=medium"], "task.difficulty='medium' is not one of easy, hard, all"),
        (["ppo.gamma_aux=1.5"], "ppo.gamma_aux=1.5 must be in [0, 1]"),
        (["ppo.micro_batch_envs=0"], "ppo.micro_batch_envs=0 must be >= 1 (or null: one pass)"),
        (["+ppo.lrr=1"], "ppo.lrr is not a config key (known under ppo: clip,"),
        (["+aux.tasks.0.weight=2"], "aux.tasks[0].weight is not a config key"),
        (["method=no_distill", "method.distill_coef=0.2"],
         "method=no_distill does not distil: method.distill_coef must be 0 (got 0.2)"),
        (["scale.checkpoint_every=0"], "scale.checkpoint_every=0 must be >= 1"),
        (["scale.eval_envs=0"], "scale.eval_envs=0 must be >= 1"),
        (["scale.eval_every=-1"], "scale.eval_every=-1 must be >= 0 (0: off)"),
        (["ppo.clip=-0.2"], "ppo.clip=-0.2 must be > 0"),
        (["ppo.entropy_coef=-1"], "ppo.entropy_coef=-1.0 must be >= 0"),
        (["obs=depth", "policy.visual_base_width=0"], "policy.visual_base_width=0 must be >= 1"),
        (["task.receptacles=[open,garage]"], "task.receptacles='garage'"),
        (["task.kinds=[plain,ajar]"], "task.kinds='ajar' is not one of plain, open_cabinet,"),
        (["task.kinds=[]"], "task.kinds is empty"),
        (["task.kinds=[closed_fridge]"], "task.kinds=['closed_fridge'] holds no easy kind (plain, open_cabinet, "
                                         "open_fridge), but task.difficulty=all trains or evaluates easy episodes"),
        (["task.eval_easy_hard=[1,0]"], "task.eval_easy_hard=[1, 0] must be two integers >= 1"),
        (["task.eval_easy_hard=[1,2,3]"], "must be two integers >= 1"),
        (["task=category_pick", "aux=coordinate_pick", "obs=rgb", "task.difficulty=hard"],
         "task.difficulty=hard: FetchCategoryPick-v0 has no easy and hard episodes"),
        (["task=category_pick", "aux=coordinate_pick", "obs=depth"],
         "task.env_id=FetchCategoryPick-v0 names its target by category (colour, shape, size), "
         "which obs.mode='depth' cannot show: use obs=rgb"),
    ],
)
def test_bad_value_gives_one_readable_error(overrides, fragment):
    with pytest.raises(ConfigError) as exc:
        validate(compose_train(overrides))
    message = str(exc.value)
    assert fragment in message
    assert "\n" not in message


def run_cli(*overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "auxdistill.train", *overrides],
        capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[2],
    )


@pytest.mark.slow
def test_cli_reports_bad_value_in_one_line_and_exits_2():
    proc = run_cli("method.distill_coef=-1")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == ["config error: method.distill_coef=-1.0 must be >= 0 (lambda)"]
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_cli_refuses_more_eval_episodes_than_the_fixed_lists_hold():
    """The eval split holds 300 hard Rearrange episodes: 600 episodes at 1 : 2 would need 400. The
    run stops before training, in one line."""
    proc = run_cli("scale.eval_episodes=600")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == ["config error: evaluating 600 episodes asks for 400 eval-split hard episodes of "
                     "FetchRearrange-v0, whose list holds 300 (task.kinds / task.receptacles applied): "
                     "evaluate fewer episodes"]


@pytest.mark.slow
def test_cli_names_a_misspelled_key():
    proc = run_cli("ppo.lrr=0.1")
    assert proc.returncode == 2
    assert proc.stderr.startswith("config error: ppo.lrr=0.1: 'lrr' is not a key of ppo (keys: clip,")
    assert proc.stderr.count("\n") == 1


@pytest.mark.slow
def test_cli_names_an_unknown_group_option():
    proc = run_cli("method=fancy")
    assert proc.returncode == 2
    assert proc.stderr == ("config error: method=fancy is not an option of method "
                           "(options: auxdistill, monolithic, no_distill, rl_curriculum)\n")
