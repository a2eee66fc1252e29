"""List the registered tasks: id, trial count, obstacle option and description."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    """Print one line per registered task."""
    from patchdata.tasks import registered

    specs = registered()
    width = max(len(s.id) for s in specs)
    print(f"{'id':<{width}}  trials  obstacle  description")
    for s in specs:
        print(f"{s.id:<{width}}  {s.n_trials:>6}  {'yes' if s.supports_obstacle else 'no':>8}  {s.description}")
    return 0
