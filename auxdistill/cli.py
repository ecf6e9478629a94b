"""The command lines' one style (docs/architecture.md): options are key=value pairs. The Hydra apps
(auxdistill-train, auxdistill-bench) take them as overrides; every other command declares its
options as a dataclass and reads them with parse_command (help, parse_options, the one-line
error). Bad input is one line on stderr and exit status 2; -h/--help prints the usage and the
options and exits 0."""
from __future__ import annotations

import dataclasses
import functools
import os
import re
import sys
import typing
from typing import Callable, List, Optional, Sequence, Type, TypeVar, Union

from auxdistill.config import ConfigError
from auxdistill.config import store  # noqa: F401  (registers the schemas before Hydra composes)

CONFIG_PATH = str(store.CONF_DIR)


class UsageError(ValueError):
    """A bad key=value argument of a plain (non-Hydra) command line; its main() prints it in one
    line and exits with status 2."""


T = TypeVar("T")
HELP = ("-h", "--help", "help")


def wants_help(argv: Sequence[str]) -> bool:
    return any(a in HELP for a in argv)


def options_text(schema: Type, positional: Sequence[str] = ()) -> str:
    """The options of a schema, one a line: name=default (positional ones marked)."""
    lines = []
    for f in dataclasses.fields(schema):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = "<required>"
        if default == "???":  # omegaconf.MISSING
            default = "<required>"
        if isinstance(default, bool):
            default = str(default).lower()
        where = " (or positional)" if f.name in positional else ""
        lines.append(f"  {f.name}={'' if default is None else default}{where}")
    return "options (key=value; --key value is the same):\n" + "\n".join(lines)


def print_help(doc: Optional[str], schema: Optional[Type] = None, positional: Sequence[str] = ()) -> None:
    print((doc or "").strip())
    if schema is not None:
        print()
        print(options_text(schema, positional))


def _normalise(argv: Sequence[str], schema: Type, positional: Sequence[str]):
    """(key=value strings, {positional field: value}) from argv; `--key value`, `--key=value` and
    a bare `--flag` of a bool option are spellings of key=value."""
    hints = typing.get_type_hints(schema)
    names = [f.name for f in dataclasses.fields(schema)]
    pairs, loose, argv, i = [], [], list(argv), 0
    while i < len(argv):
        arg = argv[i]
        i += 1
        if arg.startswith("--") and len(arg) > 2:
            key, eq, value = arg[2:].partition("=")
            key = key.replace("-", "_")
            if not eq:
                if hints.get(key) in (bool, Optional[bool]):
                    value = "true"
                elif i < len(argv):
                    value, i = argv[i], i + 1
                else:
                    raise UsageError(f"--{arg[2:]} needs a value")
            pairs.append(f"{key}={value}")
        elif "=" in arg and not arg.startswith("-"):
            pairs.append(arg.lstrip("+"))  # `+key=value`, as Hydra spells an addition
        else:
            loose.append(arg)
    for k, pair in enumerate(pairs):
        key, _, value = pair.partition("=")
        if key not in names:
            raise UsageError(f"unknown argument {key!r}; known: {sorted(names)}")
        if not value and hints.get(key) is str:  # `key=` is the empty string, as a shell user means
            pairs[k] = f"{key}=''"
    given = {}
    if loose:
        if not positional:
            raise UsageError(f"arguments are key=value, got {loose[0]!r}")
        many = typing.get_origin(hints.get(positional[-1])) in (list, List)
        if len(loose) > len(positional) and not many:
            raise UsageError(f"unexpected argument {loose[len(positional)]!r}")
        given = dict(zip(positional, loose))
        if many:
            given[positional[-1]] = loose[len(positional) - 1:]
    return pairs, given, hints


def parse_options(schema: Type[T], argv: Sequence[str], positional: Sequence[str] = ()) -> T:
    """argv (key=value pairs; positional values for the fields named in `positional`, the last of
    which may be a list) as an instance of the dataclass `schema`, typed and checked by OmegaConf.
    UsageError names the first problem."""
    from omegaconf import OmegaConf
    from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

    pairs, given, hints = _normalise(argv, schema, positional)
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(schema), OmegaConf.from_dotlist(pairs))
        for key, value in given.items():
            cfg[key] = value
        return OmegaConf.to_object(cfg)
    except MissingMandatoryValue as exc:
        key = getattr(exc, "full_key", None) or ""
        raise UsageError(f"missing {key}=<value>" if key else str(exc).splitlines()[0]) from None
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        hint = ""
        if key and typing.get_origin(hints.get(key)) in (list, List):
            defaults = OmegaConf.structured(schema)
            example = (not OmegaConf.is_missing(defaults, key) and defaults[key]) or ["a", "b"]
            hint = f" (a list, e.g. {key}=[{','.join(map(str, example))}])"
        raise UsageError(f"{f'{key}: ' if key else ''}{str(exc).splitlines()[0]}{hint}") from None


def usage_error(prefix: str, problem: BaseException | str) -> int:
    """Prints one line `<prefix>: <problem>` on stderr; returns the exit status 2."""
    print(f"{prefix}: {problem}", file=sys.stderr)
    return 2


def parse_command(schema: Type[T], argv: Optional[Sequence[str]], doc: Optional[str], prefix: str,
                  positional: Sequence[str] = (), check: Optional[Callable[[T], object]] = None) -> Union[T, int]:
    """The start of a plain command's main(): its options from argv (sys.argv[1:] when None) as an
    instance of `schema`, read by parse_options and then given to `check`, the command's own checks
    that raise UsageError for values the schema cannot refuse. An int instead is the exit status
    for main() to return: 0 after -h/--help printed `doc` and the options, 2 after a UsageError
    printed the one line `<prefix>: <problem>` on stderr."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if wants_help(argv):
        print_help(doc, schema, positional)
        return 0
    try:
        options = parse_options(schema, argv, positional)
        if check is not None:
            check(options)
    except UsageError as exc:
        return usage_error(prefix, exc)
    return options


def parse_command_or_exit(schema: Type[T], argv: Optional[Sequence[str]], doc: Optional[str], prefix: str,
                          positional: Sequence[str] = ()) -> Optional[T]:
    """parse_command for a command whose later problems exit through SystemExit too: the options,
    or None after -h/--help (main() then returns); a bad option exits with status 2."""
    options = parse_command(schema, argv, doc, prefix, positional)
    if isinstance(options, int):
        if options:
            sys.exit(options)
        return None
    return options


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


def hydra_error_line(exc: BaseException, argv: Sequence[str], root: Optional[Type] = None) -> Optional[str]:
    """One line for a config error Hydra raised while composing (an unknown key, an unknown
    option of a group, a value of the wrong type, an override it cannot parse): the key, the value
    and what is allowed (the keys listed from `root`'s schema, the training config by default). None
    for other exceptions."""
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
            known = schema_keys(parent, root)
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


def schema_keys(dotted: str, root: Optional[Type] = None) -> List[str]:
    """The keys of the node at `dotted` ("" for the root) of the schema `root` (default: the
    training config)."""
    from auxdistill.config.schema import TrainConfig

    tp = root or TrainConfig
    for part in [p for p in dotted.split(".") if p]:
        hints = typing.get_type_hints(tp) if dataclasses.is_dataclass(tp) else {}
        tp = hints.get(part)
        if tp is None or not dataclasses.is_dataclass(tp):
            return []
    return sorted(typing.get_type_hints(tp))


def run_hydra_app(app: Callable, argv: Optional[Sequence[str]] = None, root: Optional[Type] = None) -> None:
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
        line = hydra_error_line(exc, argv, root)  # first: Hydra's MissingConfigException is an OSError too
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
