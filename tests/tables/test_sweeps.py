"""Every job of every sweep composes and validates at every scale; the sweep leaves budgets and
model size to `scale`; grouping keys never contain the seed; sweeps/ is config group `sweep` from
any working directory; the launcher configs select the intended Hydra launchers."""
from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from auxdistill.config import ConfigError, validate
from auxdistill.evaluate import check_episode_lists
from auxdistill.config.store import CONF_DIR, SWEEPS_DIR, compose_config
from auxdistill.tables.layouts import TABLES

SWEEPS = sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml"))
SCALES = sorted(p.stem for p in (CONF_DIR / "scale").glob("*.yaml"))
# what `scale` owns: a sweep must leave these exactly as the scale sets them
SCALE_OWNED = ("scale", "policy", "obs", "sim")
# what the README's paper-scale commands add to a sweep's jobs beyond scale=paper and the budget:
# the skills' own episode lists are smaller than the 300 episodes scale=paper evaluates
README_PAPER_EXTRA = {"table1_m3_skills": ["scale.eval_episodes=100"], "table2_aux_sets": ["scale.eval_episodes=100"],
                      "table3_category_pick": ["scale.eval_episodes=600"], "table4_lambda": ["scale.eval_episodes=100"]}


def _compose(overrides, hydra_cfg=False):
    return compose_config(overrides, return_hydra_config=hydra_cfg)


def sweep_jobs(name: str, scale: str):
    """The override lists of the sweep's jobs, expanded as Hydra's basic sweeper does."""
    cfg = _compose([f"+sweep={name}", f"scale={scale}"], hydra_cfg=True)
    params = cfg.hydra.sweeper.params or {}
    parser = OverridesParser.create()
    axes = []
    for key, value in params.items():
        (override,) = parser.parse_overrides([f"{key}={value}"])
        values = list(override.sweep_string_iterator()) if override.is_sweep_override() else [str(value)]
        axes.append([f"{key}={v}" for v in values])
    return [[f"+sweep={name}", f"scale={scale}", *combo] for combo in itertools.product(*axes)]


def test_the_four_tables_have_sweeps():
    assert set(TABLES) <= set(SWEEPS)
    assert SCALES == ["cpu", "cpu_pick", "cpu_rearrange", "paper", "smoke", "twin_rearrange"]
    # the episode-list check of test_every_job_composes_and_validates runs at the largest evaluation
    assert max(SCALES, key=lambda sc: _compose([f"scale={sc}"]).scale.eval_episodes) == "paper"


_LISTS_CHECKED = set()


def _check_episode_lists_once(typed) -> None:
    """The job's final evaluation fits the fixed episode lists (auxdistill-train checks it before
    training); asked once per distinct evaluation, since most jobs differ only in method or seed.
    A scale sets only the number of episodes, not which lists they come from."""
    t = typed.task
    key = (t.env_id, t.difficulty, typed.scale.eval_episodes, tuple(t.receptacles), tuple(t.kinds or ()),
           tuple(t.eval_easy_hard), typed.sim.toy_env)
    if key not in _LISTS_CHECKED:
        check_episode_lists(t, t.difficulty, typed.scale.eval_episodes, toy_env=typed.sim.toy_env)
        _LISTS_CHECKED.add(key)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("name", SWEEPS)
def test_every_job_composes_and_validates(name, scale):
    jobs = sweep_jobs(name, scale)
    assert len(jobs) >= 2
    plain = _compose([f"scale={scale}"])
    groups = {}
    for overrides in jobs:
        cfg = _compose(overrides)
        # a sweep's jobs carry its name, or, for a companion sweep, the name of the table it fills
        assert cfg.sweep == name or name in TABLES[cfg.sweep].companions
        for key in SCALE_OWNED:  # the sweep does not pin what scale sets
            mine, theirs = OmegaConf.to_container(cfg[key]), OmegaConf.to_container(plain[key])
            if key == "sim" and name == "table1_galactic":  # except where it trains: the twin
                assert mine.pop("train_backend") == "kinematic" and theirs.pop("train_backend") is None
            if key == "obs" and name == "table3_category_pick":  # except the colour camera its task needs
                assert mine.pop("mode") == "rgb"
                theirs.pop("mode")
            assert mine == theirs, key
        validate(cfg)
        if scale == "paper":  # the most evaluation episodes: if the lists hold these, they hold any scale's
            extra = README_PAPER_EXTRA.get(name, [])
            _check_episode_lists_once(OmegaConf.to_object(_compose(overrides + extra) if extra else cfg))
        groups.setdefault(cfg.variant, set()).add(cfg.seed)
        assert f"seed{cfg.seed}" not in cfg.variant
    # every job has its own run directory <variant>/seed<k>
    assert sum(len(s) for s in groups.values()) == len(jobs)


def test_the_readme_paper_commands_add_what_the_sweep_check_assumes():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    for name in SWEEPS:
        (line,) = [l for l in readme.splitlines() if f"+sweep={name} " in l and "scale=paper" in l]
        added = [w for w in line.split() if w.startswith("scale.eval_episodes=")]
        assert added == README_PAPER_EXTRA.get(name, []), name


def test_the_skills_need_fewer_eval_episodes_than_scale_paper():
    """Why the README's paper command for the M3 skills adds scale.eval_episodes=100: Pick from
    Fridge holds 100 held-out episodes, the open skills 150."""
    typed = OmegaConf.to_object(_compose(["+sweep=table1_m3_skills", "scale=paper",
                                          "+sweep/table1_m3_skills@_global_=pick_from_fridge"]))
    with pytest.raises(ConfigError, match="300 episodes .* FetchPickFromFridge-v0, whose list holds 100"):
        check_episode_lists(typed.task, typed.task.difficulty, typed.scale.eval_episodes)


def test_sweeps_list_their_seeds():
    for name in SWEEPS:
        cfg = _compose([f"+sweep={name}"], hydra_cfg=True)
        assert "seed" in cfg.hydra.sweeper.params, name


@pytest.mark.parametrize(
    "name,variants",
    [
        ("table1_methods", {"auxdistill", "no_distill", "monolithic", "rl_curriculum"}),
        ("table2_aux_sets", {"fridge_all", "fridge_no_pick_from_fridge", "fridge_no_open_fridge", "fridge_no_pick"}),
        ("table3_category_pick", {"auxdistill", "no_distill", "monolithic", "rl_curriculum"}),
        ("table4_lambda", {"lambda0.01", "lambda0.05", "lambda0.1", "lambda0.5", "lambda1.0"}),
        ("table1_m3_skills", {"pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge"}),
    ],
)
def test_sweep_variants_are_the_tables_rows(name, variants):
    cfgs = [_compose(job) for job in sweep_jobs(name, "smoke")]
    assert {c.variant for c in cfgs} == variants
    if name in TABLES:
        assert variants <= set(TABLES[name].rows)


def test_sweep_settings_follow_the_paper():
    by_variant = {c.variant: c for c in map(_compose, sweep_jobs("table3_category_pick", "cpu"))}
    assert by_variant["auxdistill"].method.distill_coef == 0.5
    assert {by_variant[v].method.distill_coef for v in ("no_distill", "monolithic", "rl_curriculum")} == {0.0}
    assert all(c.task.name == "category_pick" and c.aux.name == "coordinate_pick" for c in by_variant.values())
    assert {c.obs.mode for c in by_variant.values()} == {"rgb"}  # the paper's RGB; the target is a category
    # 2e-4 decayed over 200M steps of a 140M-step run
    assert {(c.ppo.lr, round(c.ppo.lr_decay_horizon * 140)) for c in by_variant.values()} == {(2e-4, 200)}
    assert {(c.ppo.gamma_main, c.ppo.gamma_aux) for c in by_variant.values()} == {(0.99, 0.99)}  # coordinate pick's
    assert {_compose(j).obs.mode for j in sweep_jobs("table3_category_pick", "paper")} == {"rgb"}  # beats scale's depth
    t2 = [_compose(j) for j in sweep_jobs("table2_aux_sets", "cpu")]
    assert {c.task.name for c in t2} == {"rearrange_fridge"} and {c.method.name for c in t2} == {"auxdistill"}
    # the section's distribution (every easy kind + the closed fridge), All = the mean of Easy and Hard
    for c in t2 + [_compose(j) for j in sweep_jobs("table4_lambda", "cpu")]:
        assert c.task.kinds == ["plain", "open_cabinet", "open_fridge", "closed_fridge"]
        assert c.task.eval_easy_hard == [1, 1] and c.task.receptacles == ["open", "fridge", "cabinet"]
    t1 = [_compose(j) for j in sweep_jobs("table1_methods", "cpu")]
    assert {c.task.name for c in t1} == {"rearrange"} and {c.aux.name for c in t1} == {"rearrange_all"}
    assert {tuple(c.task.eval_easy_hard) for c in t1} == {(1, 2)}  # 100 easy : 200 hard
    assert {c.seed for c in t1} == {0, 1, 2}
    m3 = {c.variant: c for c in map(_compose, sweep_jobs("table1_m3_skills", "cpu"))}
    assert m3["open_fridge"].task.env_id == "FetchOpenFridge-v0" and m3["place"].method.name == "monolithic"


def test_a_command_line_value_beats_the_sweep():
    cfg = _compose(["+sweep=table4_lambda", "scale=smoke", "seed=7", "method.distill_coef=0.2"])
    assert (cfg.seed, cfg.variant) == (7, "lambda0.2")


@pytest.mark.slow
def test_sweep_group_is_found_from_any_working_directory(tmp_path):
    exe = Path(sys.executable).with_name("auxdistill-train")
    out = subprocess.run([str(exe), "+sweep=table4_lambda", "scale=smoke", "--cfg", "job"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    cfg = OmegaConf.create(out.stdout)
    assert cfg.sweep == "table4_lambda" and cfg.scale.name == "smoke"


def test_an_unknown_sweep_lists_the_available_ones():
    with pytest.raises(Exception) as info:
        _compose(["+sweep=table9"])
    assert "table4_lambda" in str(info.value)


@pytest.mark.parametrize(
    "launcher,target,fields",
    [
        ("parallel", "JoblibLauncher", {"n_jobs": 2}),
        ("slurm", "SlurmLauncher", {"gpus_per_node": 1, "cpus_per_task": 16, "timeout_min": 2880,
                                    "max_num_timeout": 3}),
        ("slurm_local", "LocalLauncher", {"gpus_per_node": 0}),
    ],
)
def test_launcher_configs(launcher, target, fields):
    cfg = _compose([f"hydra/launcher={launcher}", "+sweep=table4_lambda"], hydra_cfg=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    for key, value in fields.items():
        assert cfg.hydra.launcher[key] == value
    assert cfg.hydra.sweep.dir == "results/table4_lambda"
    assert cfg.hydra.sweep.subdir == "lambda0.1/seed0"
