"""Which schema versions this patchdata reads, and the one check every reader calls.

A session declares its schema in ``manifest.json`` (``schema_version``, major.minor) and every
episode file written since 2.0 declares it too (the MCAP metadata record ``schema``). A higher
major than :data:`~patchdata.dataset.schema.READABLE_MAJORS` allows means a newer patchdata
wrote it: every reader refuses it with one line (:class:`NewerSchemaError`). Older majors
are read as they are, or migrated on request by ``patchdata migrate DIR``.

:meth:`patchdata.dataset.session.Session.read_manifest` and
:func:`patchdata.dataset.mcap_episode.read_episode` call these checks, so every reader built
on them (info, recover, view, record --resume, the trainers' readers) refuses alike.

Usage::

    require_readable_session(Path("datasets/demo"))   # NewerSchemaError if too new
    check_readable("3.0", "datasets/demo")            # raises: written by a newer patchdata
"""

from __future__ import annotations

import json
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.errors import NewerSchemaError

EPISODE_SCHEMA_METADATA = "schema"
"""Name of the MCAP metadata record holding ``{"version": SCHEMA_VERSION}`` in each episode file."""


def _patchdata_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("patchdata")
    except metadata.PackageNotFoundError:
        return "unknown"


def readable_majors_text() -> str:
    """``'1.x and 2.x'``: the schema majors this patchdata reads, for messages."""
    names = [f"{m}.x" for m in schema.READABLE_MAJORS]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def check_readable(version: str | None, source: str | Path) -> int:
    """The schema major of ``version``; NewerSchemaError (one line) if this patchdata cannot read it.

    ``None`` (no version recorded) is schema 1, the first one.
    """
    try:
        major = schema.schema_major(version)
    except ValueError:
        raise NewerSchemaError(
            f"{source} declares schema version {version!r}, which this patchdata does not know; it reads schema {readable_majors_text()}"
        ) from None
    if major not in schema.READABLE_MAJORS:
        if major > max(schema.READABLE_MAJORS):
            raise NewerSchemaError(
                f"{source} was written by a newer patchdata (schema {version}); patchdata {_patchdata_version()} reads schema "
                f"{readable_majors_text()}: upgrade patchdata to read it"
            )
        raise NewerSchemaError(f"{source} has schema {version}, older than this patchdata reads ({readable_majors_text()})")
    return major


def manifest_schema_version(root: Path) -> str | None:
    """The ``schema_version`` a session's manifest declares, without verifying anything else.

    ``None`` when there is no manifest or it does not parse (damage is the integrity check's job).
    """
    path = Path(root) / schema.MANIFEST_FILE
    try:
        payload = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None
    version = payload.get("schema_version") if isinstance(payload, dict) else None
    return str(version) if version is not None else None


def require_readable_session(root: Path) -> int | None:
    """The session's schema major (``None`` without a readable manifest); NewerSchemaError if too new."""
    root = Path(root)
    version = manifest_schema_version(root)
    if version is None:
        return None
    return check_readable(version, root)
