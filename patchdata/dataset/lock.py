"""One writer at a time: a lock file in the session directory.

``record``, ``recover`` and ``migrate`` hold ``DIR/patchdata.lock`` while they write. The file
is created with ``O_CREAT | O_EXCL`` (atomic: of two processes exactly one creates it) and
holds who wrote it: pid, host, command, start time, and what tells a dead holder from a live
one on Linux (boot id, pid namespace, the process's start time). A second writer refuses with
one line naming the running one (:class:`~patchdata.dataset.errors.SessionLockedError`).

A lock is *stale* when its holder is gone: same host, same boot and pid namespace, and the pid
no longer runs (or now belongs to a process started at another time); or same machine id and
a different boot (the machine restarted). A stale lock is taken over under an exclusive
``flock`` on the session directory, after checking again that it is still the same stale lock,
so two processes taking over at once cannot both win. A lock from another host (or from a
process this one cannot see, such as another container) is never taken over: nothing here can
tell whether that process still runs; the message says how to release it by hand.

Usage::

    with SessionLock(Path("datasets/demo"), command="patchdata record ..."):
        ...                                   # this process is the only writer
    check_unlocked(Path("datasets/demo"))     # SessionLockedError if a live writer holds it
"""

from __future__ import annotations

import fcntl
import json
import os
import secrets
import socket
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from patchdata.dataset.errors import SessionLockedError

LOCK_FILE = "patchdata.lock"

ALIVE, STALE, FOREIGN = "alive", "stale", "foreign"


def _read_text(path: str) -> str:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return ""


def _boot_id() -> str:
    return _read_text("/proc/sys/kernel/random/boot_id")


def _machine_id() -> str:
    return _read_text("/etc/machine-id") or _read_text("/var/lib/dbus/machine-id")


def _pid_namespace() -> str:
    try:
        return str(os.stat("/proc/self/ns/pid").st_ino)
    except OSError:
        return ""


def _process_start(pid: int) -> str:
    """Start time of process ``pid`` in clock ticks since boot (Linux), '' where unknown."""
    text = _read_text(f"/proc/{pid}/stat")
    if not text:
        return ""
    # the command name (field 2) may hold spaces and parentheses: split after its last ')'
    fields = text.rsplit(")", 1)[-1].split()
    return fields[19] if len(fields) > 19 else ""


def _pid_runs(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def current_command() -> str:
    """This process's command line, as the lock file shows it."""
    argv = list(sys.argv)
    if argv and Path(argv[0]).name == "patchdata":
        argv[0] = "patchdata"
    return " ".join(argv) or "python"


@dataclass(frozen=True)
class LockInfo:
    """What a lock file says about its holder."""

    pid: int
    host: str
    command: str
    started: str
    boot_id: str = ""
    machine_id: str = ""
    pid_namespace: str = ""
    process_start: str = ""
    token: str = ""

    @classmethod
    def for_this_process(cls, command: str) -> "LockInfo":
        """The lock this process writes."""
        pid = os.getpid()
        return cls(
            pid=pid,
            host=socket.gethostname(),
            command=command,
            started=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            boot_id=_boot_id(),
            machine_id=_machine_id(),
            pid_namespace=_pid_namespace(),
            process_start=_process_start(pid),
            token=secrets.token_hex(8),
        )

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "LockInfo":
        """Inverse of :meth:`to_dict` (unknown keys ignored)."""
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in names})

    def describe(self) -> str:
        """``'`patchdata record ...` (pid 123 on host, since ...)'``."""
        return f"`{self.command}` (pid {self.pid} on {self.host}, since {self.started})"

    def state(self) -> str:
        """ALIVE, STALE (its holder is gone) or FOREIGN (another host or pid namespace: unknowable)."""
        if self.host != socket.gethostname():
            return FOREIGN
        if self.boot_id and _boot_id() and self.boot_id != _boot_id():
            # a different boot of the same installation: the holder died with the old boot
            return STALE if self.machine_id and self.machine_id == _machine_id() else FOREIGN
        if self.pid_namespace and _pid_namespace() and self.pid_namespace != _pid_namespace():
            return FOREIGN
        if not _pid_runs(self.pid):
            return STALE
        if self.process_start and _process_start(self.pid) and self.process_start != _process_start(self.pid):
            return STALE  # the pid was reused by a process started later
        return ALIVE


def lock_path(root: Path) -> Path:
    """The lock file of session ``root``."""
    return Path(root) / LOCK_FILE


def read_lock(root: Path) -> LockInfo | None:
    """The lock held on ``root``, or None. An unreadable lock file reads as a foreign holder."""
    path = lock_path(root)
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError:
        text = ""
    try:
        return LockInfo.from_dict(json.loads(text))
    except (ValueError, TypeError):
        # half-written (its writer died between create and write) or damaged: nobody can tell who
        # holds it; treated as held from an unknown host so that a person decides
        return LockInfo(pid=-1, host="an unknown host (the lock file is unreadable)", command="unknown", started="unknown")


def _refusal(root: Path, holder: LockInfo, state: str) -> SessionLockedError:
    path = lock_path(root)
    if state == FOREIGN:
        return SessionLockedError(
            f"{root} is locked by {holder.describe()}, which this machine cannot check; if it no longer runs, delete {path} and try again"
        )
    return SessionLockedError(f"{root} is being written by {holder.describe()}; wait for it to finish or stop it, then try again")


def check_unlocked(root: Path) -> LockInfo | None:
    """SessionLockedError if a live (or unknowable) writer holds ``root``; returns a stale lock's info."""
    holder = read_lock(root)
    if holder is None:
        return None
    state = holder.state()
    if state != STALE:
        raise _refusal(root, holder, state)
    return holder


class SessionLock:
    """The exclusive write lock on one session directory (a context manager)."""

    def __init__(self, root: Path, command: str | None = None) -> None:
        self.root = Path(root)
        self.command = command or current_command()
        self.info: LockInfo | None = None
        self.took_over: LockInfo | None = None
        """The stale lock this one replaced, if any."""

    @property
    def path(self) -> Path:
        """The lock file."""
        return lock_path(self.root)

    def _create(self, info: LockInfo) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        try:
            os.write(fd, (json.dumps(info.to_dict(), indent=2) + "\n").encode())
            os.fsync(fd)
        except OSError:
            os.close(fd)
            self.path.unlink(missing_ok=True)
            raise
        os.close(fd)
        return True

    def _take_over(self, stale: LockInfo) -> bool:
        """Replace ``stale`` by our lock if it is still the lock file's content (serialised by flock)."""
        dir_fd = os.open(self.root, os.O_RDONLY)
        try:
            fcntl.flock(dir_fd, fcntl.LOCK_EX)
            if read_lock(self.root) != stale:
                return False  # someone else took it over or released it meanwhile: look again
            self.path.unlink(missing_ok=True)
            return self._create(self.info)
        finally:
            os.close(dir_fd)  # closing releases the flock

    def acquire(self) -> "SessionLock":
        """Take the lock; SessionLockedError (one line) if another live writer holds it."""
        self.root.mkdir(parents=True, exist_ok=True)
        self.info = LockInfo.for_this_process(self.command)
        for _attempt in range(20):
            if self._create(self.info):
                return self
            holder = read_lock(self.root)
            if holder is None:
                continue  # released between our create and our read
            state = holder.state()
            if state != STALE:
                raise _refusal(self.root, holder, state)
            if self._take_over(holder):
                self.took_over = holder
                return self
        raise SessionLockedError(f"{self.root}: could not take {self.path} (it keeps changing); another writer is starting, try again")

    def release(self) -> None:
        """Remove the lock file if it is still ours."""
        if self.info is None:
            return
        holder = read_lock(self.root)
        if holder is not None and holder.token == self.info.token:
            self.path.unlink(missing_ok=True)
        self.info = None

    def __enter__(self) -> "SessionLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
