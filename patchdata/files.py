"""Writing files: atomically, and values as JSON.

:func:`atomic_write` is the one way a file is replaced (a session's manifest and table, a
recording plan, a streamed-back episode, the frame and mesh caches): a reader sees the old
file or the whole new one, never half of it. :func:`jsonable` is the one JSON-ready copy of
a value (numpy scalars and arrays, tuples, paths): the episode log rounds its floats
(``digits=6``) and keeps NaN as it is, a bundle's config writes NaN as null, a model's
parameters also write the infinities as text and refuse what JSON cannot hold (``strict``).

Usage::

    atomic_write(session.manifest_path, text)
    atomic_write(path, lambda f: table.to_parquet(f, index=False))
    json.dumps(jsonable({"gain": np.float32(0.5), "path": Path("x")}))
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np


def atomic_write(path: Path, content: bytes | str | Callable[[IO[bytes]], Any], *, temp: Path | None = None, fsync: bool = True) -> Path:
    """Write ``content`` to ``path`` through a temporary sibling, then rename it over ``path``.

    ``content`` is bytes, text (UTF-8), or a function that writes the file into the binary
    file object it is given (``DataFrame.to_parquet``, ``np.savez``). ``temp`` is the
    temporary file (default ``path`` + ``.tmp``); ``fsync`` flushes it to the disk before
    the rename. The parent directory is created; a failure or an interrupt removes the
    temporary file and leaves ``path`` as it was.
    """
    path = Path(path)
    temp = Path(temp) if temp is not None else path.with_name(path.name + ".tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(temp, "wb") as f:
            if callable(content):
                content(f)
            else:
                f.write(content.encode() if isinstance(content, str) else content)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)  # a full disk or an interrupt leaves no half-written file
        raise
    return path


NON_FINITE = ("text", "null", "keep")
"""How :func:`jsonable` writes a NaN or an infinity: ``text`` (NaN as null, infinities as
``"inf"`` / ``"-inf"``: a model's parameters), ``null`` (NaN as null, infinities as they are:
a bundle's config and metrics), ``keep`` (both as they are: the episode log)."""


def jsonable(value: Any, *, digits: int | None = None, non_finite: str = "text", strict: bool = False) -> Any:
    """A JSON-ready copy of ``value``: dict keys as strings, tuples and arrays as lists, numpy
    scalars as Python ones, paths as strings.

    ``digits`` rounds every float; ``non_finite`` (:data:`NON_FINITE`) says how NaN and the
    infinities are written; ``strict`` raises TypeError for a value JSON cannot hold (other
    than None, str, bool, int, float) instead of passing it on.
    """
    if non_finite not in NON_FINITE:
        raise ValueError(f"non_finite must be one of {', '.join(NON_FINITE)}, not {non_finite!r}")

    def copy(v: Any) -> Any:
        return jsonable(v, digits=digits, non_finite=non_finite, strict=strict)

    if isinstance(value, dict):
        return {str(k): copy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [copy(v) for v in value]
    if isinstance(value, np.ndarray):
        return copy(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float):
        if digits is not None:
            value = round(value, digits)
        if math.isnan(value) and non_finite != "keep":
            return None
        if math.isinf(value) and non_finite == "text":
            return "inf" if value > 0 else "-inf"
        return value
    if strict and not (value is None or isinstance(value, (str, bool, int))):
        raise TypeError(f"cannot write {type(value).__name__} as JSON: {value!r}")
    return value
