"""Summarise and validate a session: counts must agree across the MCAP files, the LeRobot
dataset, the transition table and the manifest (``patchdata info``).

Usage::

    summary = session_info(Path("datasets/demo"))
    summary["valid"], summary["problems"]
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from patchdata.dataset.session import Session, SessionError, read_episodes


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def session_info(root: Path) -> dict:
    """The session's summary and the problems found validating it."""
    session = Session(root)
    if not session.root.exists():
        raise SessionError(f"no session at {root}: the directory does not exist; record one with `patchdata record --out {root}` or give the directory a recorder wrote")
    if not session.exists():
        raise SessionError(f"no session at {root}: it has neither a manifest nor episode files; give the directory `patchdata record --out` wrote")
    manifest = session.read_manifest()
    episodes, _ = read_episodes(session, with_images=False)
    problems: list[str] = []
    recover = f"run `patchdata recover {root}`"
    frames = sum(ep.n_frames for ep in episodes)
    transitions = sum(len(ep.transitions) for ep in episodes)
    unexpected = sum(sum(t["transition"]["label"] == "unexpected" for t in ep.transitions) for ep in episodes)
    demos = sum(bool(ep.summary.get("demo")) for ep in episodes)
    outcomes = Counter(ep.summary["outcome"] for ep in episodes)
    listed = {e["episode"] for e in manifest.get("episodes", [])}
    on_disk = {int(ep.summary["episode"]) for ep in episodes}
    if listed != on_disk:
        problems.append(f"the manifest lists {len(listed)} episodes but {len(on_disk)} episode files are readable; {recover}")
    for ep in episodes:
        if ep.summary.get("frames") != ep.n_frames:
            problems.append(f"{ep.path.name}: summary says {ep.summary.get('frames')} frames, file holds {ep.n_frames}")
    if session.partial_files():
        problems.append(f"{len(session.partial_files())} unfinished episode file(s) from an interrupted recorder; {recover} or record with --resume")
    lerobot_frames = lerobot_episodes = None
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        dataset = LeRobotDataset(f"patchdata/{session.root.name}", root=session.lerobot_root)
        lerobot_frames, lerobot_episodes = dataset.num_frames, dataset.num_episodes
        if lerobot_frames != frames or lerobot_episodes != sum(ep.n_frames > 0 for ep in episodes):
            problems.append(f"the LeRobot dataset holds {lerobot_episodes} episodes / {lerobot_frames} frames, the MCAP files {len(episodes)} / {frames}; {recover}")
    except Exception as exc:  # any failure to load is a finding, reported in one line
        problems.append(f"the LeRobot dataset does not load ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); {recover}")
    table_rows = None
    try:
        import pandas as pd

        table = pd.read_parquet(session.transitions_path)
        table_rows = len(table)
        if table_rows != transitions or int((table["label"] == "unexpected").sum()) != unexpected:
            problems.append(f"{session.transitions_path.name} has {table_rows} rows, the MCAP files {transitions} transitions; {recover}")
    except Exception as exc:
        problems.append(f"{session.transitions_path.name} does not load ({type(exc).__name__}); {recover}")
    return {
        "root": str(root),
        "task": manifest.get("task"),
        "schema_version": manifest.get("schema_version"),
        "episodes": len(episodes),
        "outcomes": dict(outcomes),
        "frames": frames,
        "transitions": transitions,
        "unexpected": unexpected,
        "demos": demos,
        "lerobot_episodes": lerobot_episodes,
        "lerobot_frames": lerobot_frames,
        "table_rows": table_rows,
        "size_bytes": _size(session.root),
        "valid": not problems,
        "problems": problems,
    }
