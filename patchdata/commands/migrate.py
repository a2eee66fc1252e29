"""Migrate a session of an older schema (1.x) to this patchdata's schema.

Says what it will do, then rebuilds the LeRobot dataset, the transition table and the
manifest from the session's MCAP files in the current schema. The episode files are kept as
they are; the old derived views and manifest are moved to DIR/migrated-from-VERSION/ (delete it
once satisfied). The new views are built beside the old ones first, so a migration stopped
half way leaves the session readable in its old schema. Nothing is rewritten unless you run
this command: every reader reads 1.x sessions as they are. --dry-run only prints the plan.

Examples:
    patchdata migrate datasets/old-session --dry-run
    patchdata migrate datasets/old-session
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata migrate``."""
    parser.add_argument("dir", type=Path, metavar="DIR", help="session directory")
    parser.add_argument("--dry-run", action="store_true", help="print what would be done and change nothing")


def run(args: argparse.Namespace) -> int:
    """Print the plan, migrate (unless --dry-run), then print the verified summary."""
    from recorders.migrate import migrate_session, migration_plan
    from patchdata.dataset.session import SessionError

    try:
        plan = migration_plan(args.dir)
    except SessionError as exc:
        raise CliError(str(exc)) from None
    for line in plan.lines():
        print(line)
    if args.dry_run or not plan.needed:
        return 0
    try:
        report = migrate_session(args.dir)
    except SessionError as exc:
        raise CliError(str(exc)) from None
    print(f"migrated {args.dir} to schema {plan.to_version}: {report['episodes']} episodes, {report['frames']} frames; old views in {plan.backup}")
    from patchdata.commands.info import print_info
    from patchdata.dataset.validate import session_info

    info = session_info(args.dir)
    print_info(info)
    return 0 if info["valid"] else 1
