"""Shared helpers for the Hydra entry points: compose-time registration and error reporting."""
from __future__ import annotations

import functools
import sys
from typing import Callable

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
