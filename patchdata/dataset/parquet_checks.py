"""The Parquet checks of the integrity check: page checksums (where written) and footers.

Both raise :class:`~patchdata.dataset.errors.IntegrityError` saying what failed.

Usage::

    table = check_parquet(Path("DIR/transitions.parquet").read_bytes())
    rows = parquet_rows(Path("DIR/transitions.parquet"))      # from the footer only
"""

from __future__ import annotations

from pathlib import Path

from patchdata.dataset.errors import IntegrityError


def check_parquet(data: bytes | bytearray, columns: list[str] | None = None):
    """Read a Parquet file's bytes verifying page checksums (where written); returns the table."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.ParquetFile(pa.py_buffer(data), page_checksum_verification=True).read(columns=columns)
    except Exception as exc:  # pyarrow reports damage as OSError, ArrowInvalid, ArrowNotImplementedError...
        raise IntegrityError(f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'unreadable'}") from None


def parquet_rows(path: Path) -> int:
    """Row count from a Parquet file's footer (the quick check)."""
    import pyarrow.parquet as pq

    try:
        return pq.ParquetFile(path).metadata.num_rows
    except Exception as exc:
        raise IntegrityError(f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'unreadable'}") from None
