"""A full disk (or an I/O error): the episode in flight is dropped, finished ones stay valid, and the
recorder stops with one line saying how much space it needs and how to continue."""

from __future__ import annotations

import builtins
import errno
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from patchdata.cli import main
from patchdata.dataset import mcap_episode
from patchdata.dataset.session import Session, resume_command
from patchdata.dataset.validate import session_info


class FillingFile:
    """A file that accepts ``budget`` bytes, then fails every write with ``code``, as a full disk does."""

    def __init__(self, file, budget: int, code: int) -> None:
        self._file, self._left, self._code = file, budget, code

    def write(self, data) -> int:
        if len(data) > self._left:
            self._file.write(bytes(data[: self._left]))
            self._left = 0
            raise OSError(self._code, os.strerror(self._code), self._file.name)
        self._left -= len(data)
        return self._file.write(data)

    def __getattr__(self, name):
        return getattr(self._file, name)


def _hashes(root: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in Session(root).episode_paths()}


def _error_line(err: str) -> list[str]:
    return [line for line in err.replace("\r", "\n").splitlines() if line.startswith("patchdata record: error:")]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EIO], ids=["ENOSPC", "EIO"])
def test_a_failed_write_drops_the_episode_in_flight_and_says_what_to_do(session_copy, monkeypatch, capsys, code):
    def failing_open(path, mode="r", *args, **kwargs):
        f = builtins.open(path, mode, *args, **kwargs)
        return FillingFile(f, 2000, code) if str(path).endswith(".partial") else f

    monkeypatch.setattr(mcap_episode, "open", failing_open, raising=False)
    kept = _hashes(session_copy)
    assert main(["record", "--episodes", "3", "--out", str(session_copy), "--resume"]) == 2
    lines = _error_line(capsys.readouterr().err)
    assert len(lines) == 1, lines
    line = lines[0]
    assert os.strerror(code) in line and "episode in flight was dropped" in line and "2 finished episodes kept" in line, line
    assert "for 1 more episode" in line, line
    assert "MB more are needed" in line and "MB are free" in line, line
    session = Session(session_copy)
    assert f"`{resume_command(session_copy, session.config())}`" in line and "--episodes 3 --resume" in line, line
    assert not session.partial_files() and not list(session_copy.glob("*.tmp"))
    assert _hashes(session_copy) == kept
    monkeypatch.undo()
    info = session_info(session_copy)
    assert info["valid"] and info["episodes"] == 2, info["problems"]
    assert not (session_copy / "patchdata.lock").exists()


def _can_mount_tmpfs(where: Path) -> bool:
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    where.mkdir()
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(where)], capture_output=True).returncode == 0
    if ok:
        subprocess.run(["umount", str(where)], check=True)
    return ok


@pytest.mark.slow
def test_a_real_full_disk_stops_parallel_workers_cleanly(recorded_session, tmp_path):
    disk = tmp_path / "disk"
    if not _can_mount_tmpfs(disk):
        pytest.skip("needs root to mount a small tmpfs")
    used = sum(p.stat().st_size for p in recorded_session.rglob("*") if p.is_file())
    size_kb = (used + 600_000) // 1024  # room for the manifest and the episodes' headers, not for a chunk of frames
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(disk)], check=True)
    try:
        out = disk / "session"
        shutil.copytree(recorded_session, out)
        kept = _hashes(out)
        patchdata = str(Path(sys.executable).parent / "patchdata")
        proc = subprocess.run(
            [patchdata, "record", "--episodes", "4", "--out", str(out), "--resume", "--workers", "2"], capture_output=True, text=True, timeout=1200
        )
        assert proc.returncode == 2, proc.stderr[-3000:]
        lines = _error_line(proc.stderr)
        assert len(lines) == 1, proc.stderr[-3000:]
        assert "No space left on device" in lines[0] and "2 finished episodes kept" in lines[0], lines[0]
        assert "about" in lines[0] and "MB more are needed" in lines[0] and "--episodes 4 --resume" in lines[0], lines[0]
        session = Session(out)
        assert not session.partial_files()
        assert _hashes(out) == kept
        info = session_info(out)
        assert info["valid"] and info["episodes"] == 2, info["problems"]
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_disk_filling_while_the_derived_views_are_built_keeps_every_episode(session_copy, monkeypatch):
    from patchdata.dataset import session as session_module
    from patchdata.dataset.errors import DiskFullError
    from recorders.config import RecorderConfig
    from recorders.record import record_session
    from recorders.recover import recover_session

    real_build = session_module.build_transitions

    def build_then_fill(*args, **kwargs):
        real_build(*args, **kwargs)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(session_copy / "transitions.parquet"))

    monkeypatch.setattr(session_module, "build_transitions", build_then_fill)
    kept = _hashes(session_copy)
    config = RecorderConfig.from_dict(Session(session_copy).config())
    with pytest.raises(DiskFullError) as exc:
        record_session(session_copy, config, resume=True)  # nothing left to record: only the rebuild writes
    message = str(exc.value)
    assert "while building the derived views, 2 finished episodes kept" in message and "--resume" in message, message
    assert len(message.splitlines()) == 1
    monkeypatch.undo()
    assert _hashes(session_copy) == kept
    recover_session(session_copy)
    info = session_info(session_copy)
    assert info["valid"] and info["episodes"] == 2, info["problems"]
