"""Shared helpers for the Hydra entry points: compose-time registration and error reporting."""
from __future__ import annotations

import functools
import os
import re
import sys
from typing import Callable, List, Optional, Sequence

from auxdistill.config import ConfigError
from auxdistill.config import store  # noqa: F401  (registers the schemas before Hydra composes)

CONFIG_PATH = str(store.CONF_DIR)


class UsageError(ValueError):
    """A bad key=value argument of a plain (non-Hydra) command line; its main() prints it in one
    line and exits with status 2."""


def report_config_errors(fn: Callable) -> Callable:
    """Turns a ConfigError raised inside a Hydra task function into one line and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            sys.exit(2)

    return wrapper


def hydra_error_line(exc: BaseException, argv: Sequence[str]) -> Optional[str]:
    """One line for a config error Hydra raised while composing (an unknown key, an unknown
    option of a group, a value of the wrong type, an override it cannot parse): the key, the value
    and what is allowed. None for other exceptions."""
    from hydra.errors import ConfigCompositionException, HydraException, MissingConfigException, OverrideParseException
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException, ValidationError

    def given(key: str) -> str:
        for arg in argv:
            name, _, value = arg.partition("=")
            if name.lstrip("+~") == key:
                return f"{key}={value}"
        return key

    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if isinstance(exc, MissingConfigException):
        found = re.search(r"Could not find '([^']+)/([^']+)'", str(exc))
        if found:
            group, option = found.groups()
            options = group_options(group)
            return (f"{group}={option} is not an option of {group}"
                    + (f" (options: {', '.join(options)})" if options else ""))
        return first
    if isinstance(exc, OverrideParseException):
        override = getattr(exc, "override", None)
        return f"{override}: {first}" if override and override not in first else first
    if isinstance(exc, ConfigCompositionException):
        cause = exc.__cause__
        key = re.search(r"override '([^']+)'", str(exc)) or re.search(r"merging override ([^=\s]+)", str(exc))
        key = key.group(1) if key else None
        if isinstance(cause, (ConfigAttributeError, ConfigKeyError)) and key:
            parent, _, leaf = key.rpartition(".")
            known = schema_keys(parent)
            return (f"{given(key)}: {leaf!r} is not a key of {parent or 'the config'}"
                    + (f" (keys: {', '.join(known)})" if known else ""))
        if isinstance(cause, ValidationError) and key:
            return f"{given(key)}: {str(cause).strip().splitlines()[0]}"
        if isinstance(cause, OmegaConfBaseException):
            return f"{first} {str(cause).strip().splitlines()[0]}"
        return first
    if isinstance(exc, (HydraException, OmegaConfBaseException)):
        return first
    return None


def group_options(group: str) -> List[str]:
    """The selectable options of a config group: its files in conf/ (sweeps/ for `sweep`)."""
    folder = store.SWEEPS_DIR if group == "sweep" else store.CONF_DIR / group
    return sorted(p.stem for p in folder.glob("*.yaml"))


def schema_keys(dotted: str) -> List[str]:
    """The keys of the training config's node at `dotted` ("" for the root), from the schema."""
    import dataclasses
    import typing

    from auxdistill.config.schema import TrainConfig

    tp = TrainConfig
    for part in [p for p in dotted.split(".") if p]:
        hints = typing.get_type_hints(tp) if dataclasses.is_dataclass(tp) else {}
        tp = hints.get(part)
        if tp is None or not dataclasses.is_dataclass(tp):
            return []
    return sorted(typing.get_type_hints(tp))


def run_hydra_app(app: Callable, argv: Optional[Sequence[str]] = None) -> None:
    """Runs a @hydra.main app with Hydra's composition errors as one line and exit status 2
    (Hydra prints them in 7-15 lines with status 1). HYDRA_FULL_ERROR=1 keeps Hydra's report."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        return app()
    old = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra then raises instead of printing and exiting 1
    try:
        return app()
    except Exception as exc:  # noqa: BLE001 - config errors become one line; others propagate
        line = hydra_error_line(exc, argv)  # first: Hydra's MissingConfigException is an OSError too
        if line is not None:
            print(f"config error: {line}", file=sys.stderr)
            sys.exit(2)
        if isinstance(exc, OSError):  # e.g. Hydra cannot create the run directory or its log
            where = f" {exc.filename}" if exc.filename else ""
            print(f"error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
            sys.exit(1)
        raise
    finally:
        if old is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = old
