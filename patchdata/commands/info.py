"""Summarise and validate a recorded session.

Prints episodes, outcomes, frames, transitions (unexpected ones), demonstrations and size
on disk, and checks that the counts agree across the MCAP files, the LeRobot dataset, the
transition table and the manifest. Exit code 1 when they do not.

Example:
    patchdata info datasets/patch-21
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata info``."""
    parser.add_argument("dir", type=Path, metavar="DIR", help="session directory")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def print_info(info: dict) -> None:
    """Print a session summary for people."""
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(info["outcomes"].items())) or "none"
    print(f"session   {info['root']}  ({info['task']}, schema {info['schema_version']})")
    print(f"episodes  {info['episodes']}  outcomes: {outcomes}")
    print(f"frames    {info['frames']}  (LeRobot: {info['lerobot_frames']} frames in {info['lerobot_episodes']} episodes)")
    print(f"transitions {info['transitions']}, unexpected {info['unexpected']}  (table rows: {info['table_rows']})")
    print(f"demos     {info['demos']}")
    print(f"size      {info['size_bytes'] / 1e6:.1f} MB")
    if info["valid"]:
        print("valid     counts agree across MCAP, LeRobot, table and manifest")
    else:
        for problem in info["problems"]:
            print(f"problem   {problem}")


def run(args: argparse.Namespace) -> int:
    """Print the summary; exit 1 if validation finds problems."""
    from patchdata.dataset.validate import session_info
    from patchdata.dataset.mcap_episode import DamagedEpisodeError
    from patchdata.dataset.session import SessionError

    try:
        info = session_info(args.dir)
    except (SessionError, DamagedEpisodeError) as exc:
        raise CliError(str(exc)) from None
    if args.json:
        import json

        print(json.dumps(info, indent=2))
    else:
        print_info(info)
    return 0 if info["valid"] else 1
