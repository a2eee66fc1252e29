"""The data layer's user-facing errors: each message is one line naming the problem and the fix.

Usage::

    from patchdata.dataset.errors import SessionError
    try:
        Session(root).read_manifest()
    except SessionError as exc:
        print(exc)        # e.g. "... run `patchdata recover DIR` to rebuild it"
"""

from __future__ import annotations


class IntegrityError(Exception):
    """A file's bytes fail a check (:mod:`patchdata.dataset.integrity`); the message says which."""


class SessionError(Exception):
    """A session cannot be used as asked; the message says why and what to do."""


class NewerSchemaError(SessionError):
    """The session (or episode file) was written by a newer patchdata than this one reads."""


class SessionLockedError(SessionError):
    """Another process is writing the session (its lock file names it)."""


class DiskFullError(SessionError):
    """A write failed for lack of space (or an I/O error); finished episodes are kept."""
