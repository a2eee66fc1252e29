"""Helpers of the viewer tests: the rerun CLI, a rerun server that saves what it receives,
and readers of .rrd files (entity paths, frame_index rows)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

RERUN = str(Path(sys.executable).parent / "rerun")


def rerun_env(home: Path) -> dict[str, str]:
    """Environment for the rerun CLI: no analytics, a private HOME, no display."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(HOME=str(home), RERUN_ANALYTICS="0")
    return env


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def rerun_server(save_to: Path, home: Path) -> Iterator[str]:
    """Run ``rerun --port P --save FILE`` and yield its URL; stop it once FILE stops growing."""
    port = free_port()
    # .venv/bin/rerun is a Python launcher that starts the binary as a child: give both their
    # own process group so that stopping the server stops the binary too.
    proc = subprocess.Popen(
        [RERUN, "--port", str(port), "--save", str(save_to)],
        env=rerun_env(home),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("the rerun server did not start") from None
                time.sleep(0.2)
        yield f"rerun+http://127.0.0.1:{port}/proxy"
        size, deadline = -1, time.monotonic() + 30
        while time.monotonic() < deadline:
            now = save_to.stat().st_size if save_to.exists() else 0
            if now == size and now > 0:
                break
            size = now
            time.sleep(1.0)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


def rrd_rows(path: Path) -> dict[str, list[int]]:
    """Entity path -> sorted frame_index values of its temporal rows, in the file's recording."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        (store,) = reader.recordings()
        rows: dict[str, list[int]] = defaultdict(list)
        for chunk in reader.stream(store=store):
            if not chunk.is_static and "frame_index" in chunk.timeline_names:
                rows[chunk.entity_path].extend(chunk.to_record_batch().column("frame_index").to_pylist())
    return {k: sorted(v) for k, v in rows.items()}


def rrd_static(path: Path) -> set[str]:
    """Entity paths with static data in the file's recording."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        (store,) = reader.recordings()
        return {chunk.entity_path for chunk in reader.stream(store=store) if chunk.is_static}


def rrd_verify(path: Path, home: Path, footers: bool = True) -> subprocess.CompletedProcess:
    """``rerun rrd verify`` on a file."""
    args = [RERUN, "rrd", "verify", str(path)] + ([] if footers else ["--check-footers", "false"])
    return subprocess.run(args, env=rerun_env(home), capture_output=True, text=True, timeout=120)


def rrd_column(path: Path, entity: str, component: str, static: bool = False) -> list[tuple[int | None, object]]:
    """(frame_index, value) of one component of one entity, in frame order; frame None when static."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        (store,) = reader.recordings()
        out: list[tuple[int | None, object]] = []
        for chunk in reader.stream(store=store):
            if chunk.entity_path != f"/{entity}" or chunk.is_static != static:
                continue
            batch = chunk.to_record_batch()
            if component not in batch.schema.names:
                continue
            values = batch.column(component).to_pylist()
            frames = batch.column("frame_index").to_pylist() if not static else [None] * len(values)
            out.extend((f, v) for f, v in zip(frames, values) if v is not None)
    return sorted(out, key=lambda fv: -1 if fv[0] is None else fv[0])
