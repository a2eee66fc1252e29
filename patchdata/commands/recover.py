"""Rebuild a session's derived data from its intact MCAP files.

Removes unfinished episode files left by an interrupted recorder, moves damaged episode files
(their SHA-256 differs from the manifest's, or their CRCs fail) to episodes/damaged/, and
rewrites the LeRobot dataset, transitions.parquet and the manifest, with fresh checksums, from
the remaining episodes. Every intact episode is kept; `patchdata record --out DIR --resume`
records the set-aside ones again. The session keeps its schema version (see `patchdata
migrate`). Takes the session's write lock: it refuses while a recorder writes there.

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
    """Recover, then print the verified summary."""
    from recorders.recover import recover_session
    from patchdata.dataset.session import SessionError, resume_command

    try:
        report = recover_session(args.dir)
    except SessionError as exc:
        raise CliError(str(exc)) from None
    for name in report["partial_removed"]:
        print(f"removed unfinished episode file {name}")
    for name in report["damaged"]:
        print(f"moved damaged episode file {name} to episodes/damaged/ ({report['damaged_why'][name]})")
    if report["manifest_rebuilt"]:
        print("rebuilt manifest.json from the episode files")
    print(f"rebuilt {args.dir}: {report['episodes']} episodes, {report['frames']} frames, {report['transitions']} transitions")
    from patchdata.commands.info import print_info
    from patchdata.dataset.session import Session
    from patchdata.dataset.validate import session_info

    info = session_info(args.dir)
    print_info(info)
    if report["damaged"]:
        print(f"record the set-aside episodes again with `{resume_command(args.dir, Session(args.dir).config())}`")
    return 0 if info["valid"] else 1
