"""One writer at a time: the lock file refuses a second writer, and stale locks are taken over safely."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from patchdata.cli import main
from patchdata.dataset.errors import SessionLockedError
from patchdata.dataset.lock import ALIVE, FOREIGN, LOCK_FILE, STALE, LockInfo, SessionLock, read_lock

HOLD = """
import sys, time
from pathlib import Path
from patchdata.dataset.lock import SessionLock
with SessionLock(Path(sys.argv[1]), command="patchdata record --out X (test holder)"):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
"""

RACE = """
import sys, time
from pathlib import Path
from patchdata.dataset.errors import SessionLockedError
from patchdata.dataset.lock import SessionLock
time.sleep(max(0.0, float(sys.argv[2]) - time.time()))
try:
    with SessionLock(Path(sys.argv[1]), command="racer") as lock:
        print("won" if lock.took_over else "created", flush=True)
        time.sleep(10)  # longer than any racer takes to try
except SessionLockedError:
    print("refused", flush=True)
"""


def _holder(root: Path, seconds: float = 60) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(root), str(seconds)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(root: Path, info: LockInfo) -> None:
    (root / LOCK_FILE).write_text(json.dumps(info.to_dict()))


def test_the_lock_file_says_who_holds_it(tmp_path):
    with SessionLock(tmp_path, command="patchdata record --out here") as lock:
        info = read_lock(tmp_path)
        assert info == lock.info and info.pid == os.getpid() and info.command == "patchdata record --out here"
        assert info.host and info.started and info.state() == ALIVE
    assert not (tmp_path / LOCK_FILE).exists()


def test_a_second_writer_refuses_naming_the_running_one(session_copy, capsys):
    holder = _holder(session_copy)
    try:
        with pytest.raises(SessionLockedError) as exc:
            SessionLock(session_copy).acquire()
        assert f"pid {holder.pid}" in str(exc.value) and "test holder" in str(exc.value)
        before = sorted((p.name, p.stat().st_mtime_ns) for p in session_copy.rglob("*") if p.is_file())
        for argv in (["recover", str(session_copy)], ["record", "--episodes", "2", "--out", str(session_copy), "--resume"]):
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1, err
            assert "is being written by `patchdata record --out X (test holder)`" in err and f"pid {holder.pid}" in err, err
        assert sorted((p.name, p.stat().st_mtime_ns) for p in session_copy.rglob("*") if p.is_file()) == before
        # a reader is not refused; it says that a writer is at work
        assert main(["info", str(session_copy)]) == 0
        assert "being written by" in capsys.readouterr().out
    finally:
        holder.kill()
        holder.wait()


def test_a_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    stale = LockInfo.for_this_process("patchdata record (killed)")
    stale = LockInfo(**{**stale.to_dict(), "pid": _dead_pid(), "process_start": ""})
    _write_lock(tmp_path, stale)
    assert read_lock(tmp_path).state() == STALE
    with SessionLock(tmp_path, command="patchdata recover") as lock:
        assert lock.took_over == stale
        assert read_lock(tmp_path).pid == os.getpid()
    assert not (tmp_path / LOCK_FILE).exists()


def test_a_reused_pid_does_not_keep_a_lock_alive(tmp_path):
    # the pid runs (it is ours) but the process that wrote the lock started at another time
    info = LockInfo.for_this_process("old")
    if not info.process_start:
        pytest.skip("no /proc process start times here")
    _write_lock(tmp_path, LockInfo(**{**info.to_dict(), "process_start": str(int(info.process_start) - 1), "token": "old"}))
    assert read_lock(tmp_path).state() == STALE


def test_a_lock_from_another_host_is_never_taken_over(tmp_path, capsys):
    foreign = LockInfo(pid=1, host="other-machine", command="patchdata record --out there", started="2026-01-01T00:00:00")
    _write_lock(tmp_path, foreign)
    assert foreign.state() == FOREIGN
    with pytest.raises(SessionLockedError) as exc:
        SessionLock(tmp_path).acquire()
    message = str(exc.value)
    assert "other-machine" in message and f"delete {tmp_path / LOCK_FILE}" in message
    assert read_lock(tmp_path) == foreign


def test_an_unreadable_lock_file_is_left_for_a_person(tmp_path):
    (tmp_path / LOCK_FILE).write_text('{"pid": 12')  # its writer died while writing it
    with pytest.raises(SessionLockedError, match="unreadable"):
        SessionLock(tmp_path).acquire()


def test_racing_writers_over_a_stale_lock_one_wins(tmp_path):
    stale = LockInfo.for_this_process("patchdata record (killed)")
    _write_lock(tmp_path, LockInfo(**{**stale.to_dict(), "pid": _dead_pid(), "process_start": ""}))
    start = time.time() + 6  # all try together, after their imports
    procs = [subprocess.Popen([sys.executable, "-c", RACE, str(tmp_path), str(start)], stdout=subprocess.PIPE, text=True) for _ in range(6)]
    results = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert results.count("won") + results.count("created") == 1, results
    assert results.count("refused") == 5, results
