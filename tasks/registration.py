"""The world's env ids in gymnasium's registry, in any process of the installed environment.

`register_gym_envs()` puts every id of tasks.catalog.MAX_EPISODE_STEPS into gymnasium's registry
without importing the world: each spec builds its env through `make_env`, which registers the
world's env classes with ManiSkill (tasks.world_envs) on first use. The spec is the one ManiSkill's register_env
gives (horizon, ManiSkill's TimeLimitWrapper, env checker off), except that its entry points name
this module, so a spec pickled into a forkserver / spawn worker builds there too.

How it is called:
  * gymnasium < 1.0 runs it at `import gymnasium`, through the `gymnasium.envs` entry point of
    pyproject.toml (gymnasium's plugin system);
  * gymnasium >= 1.0 dropped that plugin system (nothing reads the entry point), so
    `python -m tasks.registration --install-startup-hook` (run by `make setup`) writes the one-line
    `auxdistill_gym_envs.pth` into site-packages: at interpreter start it adds an import hook
    (`install_import_hook`) that runs register_gym_envs right after `gymnasium.envs` is imported;
  * `import tasks.world_envs` registers the ids itself (`register_world_env`).

Import-light on purpose (it runs at interpreter start): the standard library at module level only.
"""
from __future__ import annotations

import functools
import importlib.util
import sys

from tasks.catalog import MAX_EPISODE_STEPS, MULTITASK_ENV_ID

HOOK_FILE = "auxdistill_gym_envs.pth"
# One line: a .pth runs lines that start with "import"; a stale file (package removed) stays silent.
HOOK_LINE = ("import importlib.util as _u; _s = _u.find_spec('tasks') and _u.find_spec('tasks.registration'); "
             "_s and __import__('tasks.registration').registration.install_import_hook()\n")


def make_env(env_id: str, **kwargs):
    """gymnasium entry point of a world id: ManiSkill's make, after the world registered its ids."""
    from mani_skill.utils.registration import make

    from tasks.world_envs import register_world_envs

    register_world_envs()
    return make(env_id, **kwargs)


def make_vec_env(env_id: str, **kwargs):
    """gymnasium vector entry point of a world id (ManiSkill's make_vec: a ManiSkillVectorEnv)."""
    from mani_skill.utils.registration import make_vec

    from tasks.world_envs import register_world_envs

    register_world_envs()
    return make_vec(env_id, **kwargs)


def gym_spec(env_id: str):
    """The gymnasium EnvSpec of a world id (see the module docstring)."""
    from gymnasium.envs.registration import EnvSpec, WrapperSpec

    steps = MAX_EPISODE_STEPS[env_id]
    time_limit = WrapperSpec("MSTimeLimit", "mani_skill.utils.registration:TimeLimitWrapper",
                             {"max_episode_steps": steps})
    return EnvSpec(env_id, entry_point=functools.partial(make_env, env_id=env_id),
                   vector_entry_point=functools.partial(make_vec_env, env_id=env_id), max_episode_steps=steps,
                   disable_env_checker=True, additional_wrappers=(time_limit,))


def register_gym_envs() -> None:
    """Every world id into gymnasium's registry (ids already there are kept). Also
    FetchMultiTask-v0, as tasks.multitask registers it."""
    from gymnasium.envs.registration import EnvSpec, registry

    for env_id in MAX_EPISODE_STEPS:  # into the registry itself: plain ids, whatever plugin namespace is open
        registry.setdefault(env_id, gym_spec(env_id))
    registry.setdefault(MULTITASK_ENV_ID, EnvSpec(MULTITASK_ENV_ID, entry_point="tasks.multitask:_make_from_gym",
                                                  disable_env_checker=True, order_enforce=False))


def register_world_env(env_id: str):
    """Class decorator for a world env: ManiSkill's register_env (its horizon from
    tasks.catalog.MAX_EPISODE_STEPS), then this module's gymnasium spec in place of ManiSkill's, so
    the id builds in processes that never imported the class's module."""
    from gymnasium.envs.registration import registry
    from mani_skill.utils.registration import register_env

    def register(cls):
        registry.pop(env_id, None)  # a spec of register_gym_envs: ManiSkill would warn it overrides it
        cls = register_env(env_id, max_episode_steps=MAX_EPISODE_STEPS[env_id])(cls)
        registry[env_id] = gym_spec(env_id)
        return cls
    return register


class _RegisterAfterGymnasium:
    """A meta path finder (not derived from importlib.abc, whose import costs ~40 ms at every
    interpreter start) that runs register_gym_envs once `gymnasium.envs` (whose import fills
    gymnasium's registry) has been executed; gymnasium >= 1.0 has no plugin hook of its own."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium.envs":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            register_gym_envs()
        spec.loader.exec_module = exec_module
        return spec


def install_import_hook() -> None:
    """Register the world ids as soon as gymnasium is imported (now, if it already is)."""
    if "gymnasium.envs" in sys.modules:
        register_gym_envs()
    elif not any(isinstance(f, _RegisterAfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterAfterGymnasium())


def install_startup_hook(site_dir: str | None = None):
    """Write HOOK_FILE into site_dir (default: this interpreter's site-packages); returns its path."""
    import sysconfig
    from pathlib import Path

    path = Path(site_dir or sysconfig.get_paths()["purelib"]) / HOOK_FILE
    path.write_text(HOOK_LINE)
    return path


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] != ["--install-startup-hook"] or len(args) > 2:
        print("usage: python -m tasks.registration --install-startup-hook [SITE_DIR]", file=sys.stderr)
        return 2
    print(f"wrote {install_startup_hook(args[1] if len(args) == 2 else None)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
