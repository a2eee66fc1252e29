"""Argument helpers shared by subcommands: task ids, trial selections, output folders."""

from __future__ import annotations

import argparse

from patchdata.cli import CliError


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
