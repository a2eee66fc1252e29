"""Argument helpers shared by subcommands: task ids, trial selections, output folders."""

from __future__ import annotations

import argparse
import functools
from typing import Any

from patchdata.cli import CliError


def config_default(config: object, field: str) -> Any:
    """The value of ``field`` (dotted for a nested config: ``teleop.step_m``) on ``config``."""
    return functools.reduce(getattr, field.split("."), config)


def add_config_option(parser: argparse._ActionsContainer, flag: str, config: object, field: str, help: str, note: str = "", **kwargs: Any) -> None:
    """``flag`` whose default is ``config``'s ``field`` and whose help ends "(default: VALUE``note``)".

    The option's default and the help's figure both come from the config dataclass, so neither
    can drift from it. For an option resolved later (``default=None``), :func:`default_note`
    gives the help's figure alone."""
    value = config_default(config, field)
    parser.add_argument(flag, default=value, help=f"{help} (default: {value}{note})", **kwargs)


def default_note(config: object, field: str, note: str = "") -> str:
    """ "(default: VALUE``note``)" of a config field, for an option whose default is filled in later."""
    return f"(default: {config_default(config, field)}{note})"


def add_task_argument(parser: argparse.ArgumentParser, default: str | None = "shape-insertion") -> None:
    """``--task ID`` (validated lazily against the registry, see :func:`resolve_task`)."""
    parser.add_argument("--task", default=default, metavar="ID", help=f"task id, versioned or not (default: {default}); see `patchdata tasks`")


def resolve_task(task_id: str):
    """The registry spec of ``task_id``, or a CliError naming the valid ids."""
    from patchdata.tasks import UnknownTaskError, spec

    try:
        return spec(task_id)
    except UnknownTaskError as exc:
        raise CliError(str(exc)) from None


def parse_trials(text: str, n_trials: int, task_id: str) -> list[int]:
    """``all``, ``N``, ``A,B,C`` or ``A-B`` -> sorted trial indices, checked against ``n_trials``."""
    text = text.strip()
    if text == "all":
        return list(range(n_trials))
    out: set[int] = set()
    try:
        for part in text.split(","):
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if lo > hi:
                    raise CliError(f"invalid trial range {part!r}: it runs backwards; write the smaller index first, e.g. {hi}-{lo}")
                out.update(range(lo, hi + 1))
            else:
                out.add(int(part))
    except ValueError:
        raise CliError(f"invalid trials {text!r}; use 'all', a number, a list like 0,3,7 or a range like 0-6") from None
    bad = sorted(i for i in out if not 0 <= i < n_trials)
    if bad:
        raise CliError(f"trial {bad[0]} out of range; {task_id} has trials 0..{n_trials - 1}")
    return sorted(out)


def check_obstacle(task_spec, obstacle: bool) -> None:
    """Refuse ``--obstacle`` for tasks that have none."""
    if obstacle and not task_spec.supports_obstacle:
        from patchdata.tasks import registered

        valid = ", ".join(s.id for s in registered() if s.supports_obstacle)
        raise CliError(f"--obstacle is not an option of {task_spec.id}; tasks with an obstacle: {valid}")


def add_parallel_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers K`` and ``--ray [ADDRESS]`` (record and eval share them)."""
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="K",
        help="episodes in K parallel processes (default: 1), or K Ray actors with --ray (default: one per CPU of the cluster)",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run the episodes on Ray: a local instance, or the cluster at ADDRESS (HEAD:6379, auto; also RAY_ADDRESS)",
    )


def connect_ray(stack, ray_arg: str | None):
    """With ``--ray``, connect to Ray inside ``stack`` (a contextlib.ExitStack) and return the
    RayOptions; None without ``--ray``. An unreachable cluster is one CliError, before any
    output is written. Ray itself is imported only with ``--ray``."""
    if ray_arg is None:
        return None
    from recorders.ray_pool import RayOptions, RayUnavailable, ray_connection

    options = RayOptions(address=ray_arg or None)
    try:
        stack.enter_context(ray_connection(options))
    except RayUnavailable as exc:
        raise CliError(str(exc)) from None
    return options
