"""Opening recorded sessions for training: schema check, mode, fingerprint, episode order.

Training never runs the simulator: everything comes from a session directory that
``patchdata record`` wrote (docs/data-format.md). Schema 1.x and 2.x sessions are read.

Usage::

    ref = open_session(Path("/work/sessions/patch-21"))
    ref.mode, ref.schema_version, ref.fingerprint, ref.demo_episodes
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.session import Session, SessionError
from patchdata.experts.observed import SearchConfig, search_config_of
from patchdata.tasks.config import TaskConfig


class DataError(Exception):
    """Training data cannot be built as asked; the message names the problem and the fix."""


@dataclass(frozen=True)
class SessionRef:
    """One session as a training input: where it is, what it holds, and its fingerprint."""

    root: Path
    name: str
    schema_version: str
    task: str
    mode: str
    obstacle: bool
    camera_size: int
    fps: int
    episodes: tuple[int, ...]
    """Finished episodes listed in the manifest, in episode order."""
    demo_episodes: tuple[int, ...]
    """Episodes with an expert demonstration, in episode order."""
    trials: dict[int, int]
    """Episode -> trial."""
    outcomes: dict[int, str]
    """Episode -> outcome (success, partial, failure)."""
    fingerprint: str
    demonstrator: SearchConfig = field(default_factory=SearchConfig)
    """The observation-only demonstrator's settings the session was recorded with (the legacy
    ones for a manifest without them: :func:`~patchdata.experts.observed.search_config_of`)."""

    @property
    def major(self) -> int:
        """Major number of the session's schema version."""
        return schema.schema_major(self.schema_version)

    def to_dict(self) -> dict:
        """JSON-ready record of the session (stored in every bundle's config)."""
        out = asdict(self)
        out["root"] = str(self.root)
        out["trials"] = {str(k): v for k, v in self.trials.items()}
        out["outcomes"] = {str(k): v for k, v in self.outcomes.items()}
        return out


def session_fingerprint(root: Path, manifest: dict) -> str:
    """Hash of the manifest's episode list and the sizes of the session's data files.

    Two sessions with the same fingerprint hold the same episodes with the same files; a
    re-recorded or rebuilt session changes it.
    """
    h = hashlib.sha256()
    h.update(json.dumps(manifest.get("episodes", []), sort_keys=True).encode())
    h.update(str(manifest.get("schema_version")).encode())
    files = sorted((root / schema.EPISODE_DIR).glob("episode_*.mcap"))
    files.append(root / schema.TRANSITIONS_FILE)
    lerobot = root / schema.LEROBOT_DIR
    if lerobot.exists():
        files.extend(sorted(p for p in lerobot.rglob("*") if p.is_file()))
    for path in files:
        if path.exists():
            h.update(f"{path.relative_to(root)}:{path.stat().st_size}\n".encode())
    return h.hexdigest()[:16]


def open_session(root: Path) -> SessionRef:
    """Check that ``root`` is a readable session and describe it; DataError if not."""
    root = Path(root)
    session = Session(root)
    if not root.exists():
        raise DataError(f"no session at {root}: the directory does not exist; record one with `patchdata record --out {root}`")
    if not session.exists():
        raise DataError(f"no session at {root}: it has neither a manifest nor episode files; give a directory `patchdata record --out` wrote")
    try:
        manifest = session.read_manifest()
    except SessionError as exc:
        raise DataError(str(exc)) from None
    version = manifest.get("schema_version")
    try:
        major = schema.schema_major(version)
    except ValueError as exc:
        raise DataError(f"{root}: {exc}") from None
    if major not in schema.READABLE_MAJORS:
        raise DataError(f"{root} has data schema {version}, this patchdata reads {', '.join(f'{m}.x' for m in schema.READABLE_MAJORS)}; upgrade patchdata")
    if not session.transitions_path.exists() or not session.lerobot_root.exists():
        raise DataError(f"{root} lacks its derived data (transitions.parquet or lerobot/); run `patchdata recover {root}`")
    config = manifest.get("config", {})
    entries = sorted(manifest.get("episodes", []), key=lambda e: e["episode"])
    entries = [e for e in entries if e.get("status", "complete") == "complete"]
    return SessionRef(
        root=root,
        name=root.name,
        schema_version=str(version or "1.0"),
        task=str(manifest.get("task") or config.get("task", "")),
        mode=str(config.get("mode", "patch")),
        obstacle=bool(config.get("obstacle", False)),
        camera_size=int(config.get("camera_size", 0)),
        fps=int((manifest.get("task_config") or {}).get("control_freq", TaskConfig().control_freq)),
        episodes=tuple(int(e["episode"]) for e in entries),
        demo_episodes=tuple(int(e["episode"]) for e in entries if e.get("demo")),
        trials={int(e["episode"]): int(e.get("trial", -1)) for e in entries},
        outcomes={int(e["episode"]): str(e.get("outcome", "")) for e in entries},
        fingerprint=session_fingerprint(root, manifest),
        demonstrator=search_config_of(config),
    )


def open_sessions(roots: list[Path]) -> list[SessionRef]:
    """Open several sessions (refusing none, or the same one twice)."""
    if not roots:
        raise DataError("no session given; pass --session DIR (a directory `patchdata record` wrote)")
    refs = [open_session(Path(r)) for r in roots]
    seen: dict[Path, Path] = {}
    for ref in refs:
        key = ref.root.resolve()
        if key in seen:
            raise DataError(f"session {ref.root} is given twice; pass each session once")
        seen[key] = ref.root
    tasks = {r.task for r in refs}
    if len(tasks) > 1:
        raise DataError(f"the sessions record different tasks ({', '.join(sorted(tasks))}); train on sessions of one task")
    return refs


SKILL_MODES = ("patch", "corrections")
"""Sessions the skill learns from: the demonstrations of patch sessions and the demonstrator's
labels of corrections sessions (the learned skill driving)."""


def require_mode(refs: list[SessionRef], mode: str | tuple[str, ...], what: str) -> None:
    """Refuse sessions of the wrong recording mode (e.g. a full-demo model from a patch session);
    ``mode`` may name several accepted modes."""
    modes = (mode,) if isinstance(mode, str) else tuple(mode)
    wrong = [r for r in refs if r.mode not in modes]
    if wrong:
        r = wrong[0]
        how = "patchdata record --mode full-demo" if modes[0] == "full-demo" else "patchdata record (patch mode)"
        also = f" (or a {' or '.join(modes[1:])} one)" if len(modes) > 1 else ""
        raise DataError(f"{what} needs a {modes[0]} session{also} but {r.root} was recorded in {r.mode} mode; record one with `{how}`")


def patch_only(refs: list[SessionRef], what: str) -> list[SessionRef]:
    """The patch sessions of ``refs`` (corrections sessions set aside), or DataError if none."""
    require_mode(refs, SKILL_MODES, what)
    patch = [r for r in refs if r.mode == "patch"]
    if not patch:
        raise DataError(
            f"{what} needs a patch session (Algorithm 1's demonstrations and plan transitions); {refs[0].root} holds corrections only: "
            f"pass the patch session too (--session PATCH --session {refs[0].root})"
        )
    return patch


def correction_episodes(refs: list[SessionRef]) -> list[tuple[int, int]]:
    """(session index, episode) of every episode of the corrections sessions of ``refs``."""
    return [(i, e) for i, ref in enumerate(refs) if ref.mode == "corrections" for e in ref.episodes]


def first_demos(refs: list[SessionRef], n: int | None) -> list[tuple[int, int]]:
    """(session index, episode) of the first ``n`` demonstrations in session and episode order."""
    out = [(i, e) for i, ref in enumerate(refs) for e in ref.demo_episodes]
    if n is None:
        return out
    if n < 1:
        raise DataError(f"--demos must be at least 1, got {n}")
    if n > len(out):
        raise DataError(f"--demos {n} asks for more demonstrations than the sessions hold ({len(out)}); record more episodes or lower --demos")
    return out[:n]
