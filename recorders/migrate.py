"""Migrate a session of an older schema to this patchdata's (``patchdata migrate DIR``).

The episode files stay as they are: they are the source of truth and read in every schema.
The derived views (LeRobot dataset, transition table) and the manifest are rebuilt from them
in the current schema, first in a staging directory inside the session; only then are the old
ones moved to ``DIR/migrated-from-<old version>/`` (kept: delete it once satisfied) and the new
ones moved into place, the manifest last. A migration stopped half way leaves the old
manifest, so the session reads as the old schema; run ``patchdata migrate`` (or ``recover``)
again. Takes the session's write lock.

Usage::

    plan = migration_plan(Path("datasets/old"))     # what it will do, as lines
    report = migrate_session(Path("datasets/old"))
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.integrity import check_episode_files, recorded_digests
from patchdata.dataset.lock import SessionLock
from patchdata.dataset.session import Session, SessionError, rebuild_derived
from patchdata.dataset.validate import load_manifest
from patchdata.dataset.versions import check_readable

STAGING_DIR = ".migrate-staging"


@dataclass(frozen=True)
class MigrationPlan:
    """What migrating one session does."""

    root: Path
    from_version: str
    to_version: str
    episodes: int
    backup: Path

    @property
    def needed(self) -> bool:
        """Whether the session is of an older schema major."""
        return schema.schema_major(self.from_version) < schema.schema_major(self.to_version)

    def lines(self) -> list[str]:
        """The plan, for people."""
        if not self.needed:
            return [f"{self.root} is already schema {self.from_version}: nothing to migrate"]
        return [
            f"{self.root} is schema {self.from_version}; migrating it to schema {self.to_version}:",
            f"  keeps the {self.episodes} episode files as they are (the source of truth, read in every schema)",
            f"  rewrites {schema.LEROBOT_DIR}/ from them: the executed action becomes the feature `{schema.EXECUTED_ACTION_FEATURE}` "
            f"(was `{schema.EXECUTED_ACTION_FEATURE_V1}`), every frame gets `{schema.EPISODE_FEATURE}`, every recorded camera is kept",
            f"  rewrites {schema.TRANSITIONS_FILE} and {schema.MANIFEST_FILE} (schema {self.to_version}, with SHA-256 checksums of every file)",
            f"  moves the old derived views and manifest to {self.backup} (delete it once satisfied)",
        ]


def _backup_dir(root: Path, version: str) -> Path:
    base = root / f"migrated-from-{version}"
    target, n = base, 1
    while target.exists():
        target = root / f"{base.name}.{n}"
        n += 1
    return target


def migration_plan(root: Path) -> MigrationPlan:
    """What ``migrate_session`` would do; SessionError if the session cannot be migrated as it is."""
    session = Session(root)
    if not session.root.exists() or not session.exists():
        raise SessionError(f"no session at {root}: give the directory `patchdata record --out` wrote")
    manifest, finding, _sealed = load_manifest(session)  # NewerSchemaError: refuse
    if manifest is None:
        raise SessionError(f"{finding.line()} (before migrating)")
    version = str(manifest.get("schema_version") or "1.0")
    check_readable(version, root)
    return MigrationPlan(root, version, schema.SCHEMA_VERSION, len(session.episode_paths()), _backup_dir(session.root, version))


def migrate_session(root: Path, on_episode=None, command: str | None = None) -> dict:
    """Rewrite the derived views and the manifest of an older session in the current schema."""
    plan = migration_plan(root)
    if not plan.needed:
        return {"migrated": False, "plan": plan}
    session = Session(root)
    with SessionLock(session.root, command):
        manifest, _finding, sealed = load_manifest(session)
        good, damaged = check_episode_files(session, recorded_digests(manifest) if sealed else {})
        if damaged or session.partial_files():
            what = damaged[0][0].name if damaged else "unfinished episode files"
            raise SessionError(f"{root} has damaged or unfinished episode files ({what}); run `patchdata recover {root}` first, then migrate")
        staging = session.root / STAGING_DIR / session.root.name
        if staging.parent.exists():
            shutil.rmtree(staging.parent)  # left by a migration that stopped
        staging.mkdir(parents=True)
        (staging / schema.EPISODE_DIR).symlink_to(session.episode_dir.resolve(), target_is_directory=True)
        staged = Session(staging)
        from patchdata.tasks.base import TaskConfig

        stats = rebuild_derived(
            staged, dict(manifest["config"]), TaskConfig().control_freq, task_config=manifest.get("task_config"), on_episode=on_episode, digests=good
        )
        new_manifest = staged.read_manifest()
        plan.backup.mkdir()
        for name in (schema.LEROBOT_DIR, schema.TRANSITIONS_FILE):
            if (session.root / name).exists():
                (session.root / name).rename(plan.backup / name)
        shutil.copy2(session.manifest_path, plan.backup / schema.MANIFEST_FILE)
        for name in (schema.LEROBOT_DIR, schema.TRANSITIONS_FILE):
            if (staging / name).exists():
                (staging / name).rename(session.root / name)
        session.write_manifest(new_manifest["config"], new_manifest["episodes"], new_manifest.get("task_config"), derived=new_manifest["derived"])
        shutil.rmtree(staging.parent)
    return {"migrated": True, "plan": plan, **stats}
