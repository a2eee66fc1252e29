"""Summarise and verify a recorded session.

Prints episodes, outcomes, frames, transitions (unexpected ones), demonstrations (for a
corrections session, the frames the learned skill drove under the demonstrator's labels, or
the frames a person drove after taking over from it) and
size on disk. Verifies every file against the manifest — sizes, SHA-256, MCAP chunk and summary CRCs,
Parquet page checksums, the manifest's own checksum — reading each file once, then checks
that the counts agree across the MCAP files, the LeRobot dataset, the transition table and
the manifest. Each damaged file is one line naming it and the command that repairs it.
Exit code 1 when anything is damaged or disagrees; 2 when the session cannot be read at all
(no session there, or written by a newer patchdata).

--quick skips the hash pass: sizes, MCAP footers and summaries, Parquet footers and counts
only (a few KiB per file), for a fast look at a large session. It finds truncated and missing
files, not flipped bits.

Examples:
    patchdata info datasets/patch-21
    patchdata info datasets/patch-21 --quick
    patchdata info datasets/patch-21 --json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata info``."""
    parser.add_argument("dir", type=Path, metavar="DIR", help="session directory")
    parser.add_argument("--quick", action="store_true", help="skip the hash pass: check sizes, file ends and counts only")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def print_info(info: dict) -> None:
    """Print a session summary for people."""
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(info["outcomes"].items())) or "none"
    print(f"session   {info['root']}  ({info['task']}, schema {info['schema_version']})")
    print(f"episodes  {info['episodes']}  outcomes: {outcomes}")
    print(f"frames    {info['frames']}  (LeRobot: {info['lerobot_frames']} frames in {info['lerobot_episodes']} episodes)")
    print(f"transitions {info['transitions']}, unexpected {info['unexpected']}  (table rows: {info['table_rows']})")
    print(f"demos     {info['demos']}")
    if info.get("mode") == "corrections":
        how = (
            "a person took over from the learned skill (HG-DAgger); phase expert_takeover, the skill's own frames skill"
            if info.get("expert") in ("keyboard", "spacemouse")
            else "the learned skill drove, the observation-only demonstrator labelled; phase skill_corrected"
        )
        print(f"corrected {info.get('corrected_frames', 0)} frames in {info.get('corrected_episodes', 0)} episodes  (corrections: {how})")
    print(f"size      {info['size_bytes'] / 1e6:.1f} MB")
    for note in info.get("notes", []):
        print(f"note      {note}")
    checked = {
        "sha256": f"every file matches its recorded size and SHA-256 ({info.get('files_checked', 0)} files, {info.get('bytes_checked', 0) / 1e6:.1f} MB read), CRCs and page checksums hold",
        "quick": "sizes and file ends match (--quick: bytes not hashed)",
        "structure": "CRCs and page checksums hold (no checksums recorded to compare with)",
    }[info.get("verified", "structure")]
    if info["valid"]:
        print(f"valid     {checked}; counts agree across MCAP, LeRobot, table and manifest")
    else:
        for problem in info["problems"]:
            print(f"problem   {problem}")


def run(args: argparse.Namespace) -> int:
    """Print the summary; exit 1 if verification or validation finds problems."""
    from patchdata.dataset.validate import session_info
    from patchdata.dataset.mcap_episode import DamagedEpisodeError
    from patchdata.dataset.session import SessionError

    try:
        info = session_info(args.dir, quick=args.quick)
    except (SessionError, DamagedEpisodeError) as exc:
        raise CliError(str(exc)) from None
    if args.json:
        import json

        print(json.dumps(info, indent=2))
    else:
        print_info(info)
    return 0 if info["valid"] else 1
