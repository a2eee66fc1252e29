"""Checksums of a session's files and the manifest's own seal.

Every file the manifest describes is recorded with its size and SHA-256 (:class:`FileDigest`,
:func:`hash_file`; :func:`read_hashed` returns the bytes with their digest from one read, so
the format checks of :mod:`patchdata.dataset.mcap_records` and
:mod:`patchdata.dataset.parquet_checks` run on the same bytes). The manifest carries a
SHA-256 of itself (:func:`seal_manifest`, :func:`manifest_seal`).

Usage::

    digest = hash_file(Path("DIR/transitions.parquet"))        # FileDigest(size, sha256)
    text = seal_manifest(payload)                               # JSON with its own SHA-256
    manifest_seal(Path("DIR/manifest.json").read_bytes())       # "ok", "damaged" or "unsealed"
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path

BLOCK_SIZE = 1 << 20
"""Files are read and hashed in 1 MiB blocks."""

MANIFEST_CHECKSUM_KEY = "manifest_sha256"
"""The manifest's own SHA-256: of the file's bytes with this value replaced by 64 zeros. Every
schema version keeps this key and this rule, so any patchdata can tell damage from a newer schema."""
MANIFEST_CHECKSUMS_KEY = "checksums"
"""Second marker of a sealed manifest (``"sha256"``): one flipped bit cannot remove both."""
_ZEROS = "0" * 64
_SEAL = re.compile(rb'"manifest_sha256": "([^"\n]*)"')
_MARKER = re.compile(rb'"checksums": "sha256"')


@dataclass(frozen=True)
class FileDigest:
    """Size in bytes and SHA-256 (hex) of one file."""

    size: int
    sha256: str

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "FileDigest":
        """Inverse of :meth:`to_dict`."""
        return cls(size=int(data["size"]), sha256=str(data["sha256"]))


def hash_file(path: Path) -> FileDigest:
    """Size and SHA-256 of ``path``, read once in 1 MiB blocks."""
    h = hashlib.sha256()
    buf = bytearray(BLOCK_SIZE)
    view = memoryview(buf)
    size = 0
    with open(path, "rb", buffering=0) as f:
        while n := f.readinto(buf):
            h.update(view[:n])
            size += n
    return FileDigest(size, h.hexdigest())


def read_hashed(path: Path) -> tuple[bytearray, FileDigest]:
    """The bytes of ``path`` and their digest, from one read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb", buffering=0) as f:
        expected = os.fstat(f.fileno()).st_size
        data = bytearray(expected)
        view = memoryview(data)
        pos = 0
        while pos < expected:
            n = f.readinto(view[pos : pos + BLOCK_SIZE])
            if not n:
                break
            h.update(view[pos : pos + n])
            pos += n
        view.release()
    if pos < expected:
        del data[pos:]
    return data, FileDigest(pos, h.hexdigest())


def recorded_digests(manifest: dict | None) -> dict[str, FileDigest]:
    """The episode files' digests a (sealed, intact) manifest records."""
    out = {}
    for entry in (manifest or {}).get("episodes", []):
        if entry.get("file") and "sha256" in entry and "size" in entry:
            out[entry["file"]] = FileDigest(int(entry["size"]), str(entry["sha256"]))
    return out


# --- the manifest's own checksum -------------------------------------------------------------


def seal_manifest(payload: dict) -> str:
    """The manifest's JSON text with its own SHA-256 as the last key (see MANIFEST_CHECKSUM_KEY)."""
    body = {MANIFEST_CHECKSUMS_KEY: "sha256", **{k: v for k, v in payload.items() if k not in (MANIFEST_CHECKSUM_KEY, MANIFEST_CHECKSUMS_KEY)}}
    body[MANIFEST_CHECKSUM_KEY] = _ZEROS
    text = json.dumps(body, indent=2) + "\n"
    digest = hashlib.sha256(text.encode()).hexdigest()
    head, sep, tail = text.rpartition(f'"{MANIFEST_CHECKSUM_KEY}": "{_ZEROS}"')
    return head + f'"{MANIFEST_CHECKSUM_KEY}": "{digest}"' + tail


def manifest_seal(data: bytes) -> str:
    """``"ok"``, ``"damaged"`` (the checksum does not match or is missing) or ``"unsealed"``.

    Unsealed manifests were written before checksums existed: they carry neither marker.
    """
    matches = list(_SEAL.finditer(data))
    if not matches:
        return "damaged" if _MARKER.search(data) else "unsealed"
    m = matches[-1]
    recorded = m.group(1).decode("ascii", "replace")
    zeroed = data[: m.start(1)] + _ZEROS.encode() + data[m.end(1) :]
    return "ok" if hashlib.sha256(zeroed).hexdigest() == recorded else "damaged"
