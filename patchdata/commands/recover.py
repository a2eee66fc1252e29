"""Rebuild a session's derived data from its MCAP files.

Removes unfinished episode files left by an interrupted recorder, moves unreadable episode
files to episodes/damaged/, and rewrites the LeRobot dataset, transitions.parquet and the
manifest from the remaining episodes. Every finished episode is kept.

Example:
    patchdata recover datasets/patch-21
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata recover``."""
    parser.add_argument("dir", type=Path, metavar="DIR", help="session directory")


def run(args: argparse.Namespace) -> int:
    """Recover, then print the validated summary."""
    from recorders.recover import recover_session
    from patchdata.dataset.session import SessionError

    try:
        report = recover_session(args.dir)
    except SessionError as exc:
        raise CliError(str(exc)) from None
    for name in report["partial_removed"]:
        print(f"removed unfinished episode file {name}")
    for name in report["damaged"]:
        print(f"moved damaged episode file {name} to episodes/damaged/")
    print(f"rebuilt {args.dir}: {report['episodes']} episodes, {report['frames']} frames, {report['transitions']} transitions")
    from patchdata.commands.info import print_info
    from patchdata.dataset.validate import session_info

    info = session_info(args.dir)
    print_info(info)
    return 0 if info["valid"] else 1
