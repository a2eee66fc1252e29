"""Episodes on Ray actors that stream each finished episode file back to the driver.

A :class:`RayPool` starts one actor per worker (one CPU, one BLAS/OpenMP thread). Each actor
builds its *runner* (a simulator and its renderer, or an evaluator) once, on its first
episode, and keeps it for every episode it is given. An actor writes an episode into a
scratch directory of its own on its node, reads the finished file back, deletes it and returns
its bytes with their SHA-256; the driver checks the hash and writes the file into the session
as ``NAME.partial`` renamed into place (:func:`write_atomically`). So the driver alone writes
the session and the workers need no shared file system; a file appears in the session only
once its episode finished and every byte reached the driver (docs/scaling.md says why).

Episodes are handed out one at a time to whichever actor is free. An actor that dies (its
process killed, its node lost) costs the episode it was running: the driver starts a new
actor, wherever Ray places it, and gives the episode to it; an episode lost
``RayOptions.max_attempts`` times stops the session. An exception raised by the episode's
own code is not retried: it is a bug or a bad input and would fail again.

``ray`` is imported only here and only when a pool is used: ``--workers K`` without ``--ray``
never touches it. :func:`ray_connection` checks a ``HOST:PORT`` address with a TCP connect
first (:func:`check_reachable`): ``ray.init`` on an address nobody answers waits for minutes.

Usage::

    from recorders.ray_pool import RayOptions, RayPool, ray_connection
    options = RayOptions()                      # a local Ray instance (or the RAY_ADDRESS cluster)
    with ray_connection(options) as cluster:
        pool = RayPool(("recorders.ray_record:RecordRunner", {"config": cfg.to_dict()}), workers=cluster.cpus, options=options)
        pool.run([0, 1, 2], destination=session.episode_path, on_done=lambda ep, summary: print(ep, summary["outcome"]))
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import socket
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from patchdata.entry_points import load_entry_point

SCRATCH_DIR = "patchdata-ray"
"""Actors' scratch directories live under ``<tmp>/patchdata-ray/<pid>-*`` on each node."""


class RayUnavailable(RuntimeError):
    """Ray cannot be imported or its cluster cannot be reached; the message says how to fix it."""


class RayJobFailed(RuntimeError):
    """An episode's own code failed on a worker, or the episode was lost on too many workers."""


@dataclass(frozen=True)
class RayOptions:
    """Where the Ray workers run and how losses are handled."""

    address: str | None = None
    """A cluster (``HOST:6379``, ``auto``, ``ray://HOST:10001``); None: ``RAY_ADDRESS`` if set, else a new local instance."""
    max_attempts: int = 3
    """Workers an episode may be started on before the session stops (lost workers only)."""
    local_cpus: int | None = None
    """CPUs of a new local instance (default: all of this machine's)."""
    on_event: Callable[[dict], None] | None = field(default=None, compare=False)
    """Called in the driver with ``{"event": "running" | "lost" | "done", "job", "label", "worker", ...}``
    (``label`` names the job in messages; "lost" adds ``error``, "running" ``attempt``); "done"
    adds the episode's wall and CPU seconds on the worker, its file's bytes and ``driver_s``, the
    driver's time to check, write and report it."""

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be at least 1, got {self.max_attempts}")


@dataclass(frozen=True)
class Cluster:
    """What :func:`ray_connection` connected to."""

    address: str
    cpus: int
    started: bool
    """Whether this process started the instance (and shuts it down at the end)."""
    startup_s: float


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailable(f"--ray needs the ray package ({exc}); install the project's locked environment (`uv sync --locked`) or drop --ray") from None
    return ray


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Raise RayUnavailable at once when a ``HOST:PORT`` address takes no TCP connection
    (``ray.init`` would wait for minutes); ``auto`` and ``ray://`` addresses are left to Ray."""
    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise RayUnavailable(f"--ray {address} is not HOST:PORT; pass the head node's address, e.g. --ray 10.0.0.1:6379, or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise RayUnavailable(
            f"no Ray cluster answers at {address} ({exc.strerror or exc}); start a head node with `ray start --head --port=6379` and pass --ray HEAD:6379, or drop the address for a local instance"
        ) from None


@contextlib.contextmanager
def ray_connection(options: RayOptions) -> Iterator[Cluster]:
    """Connect to Ray for the duration of the block.

    Reuses a connection this process already holds (a test's local cluster), else connects to
    ``options.address`` or ``RAY_ADDRESS``, else starts a local instance without the dashboard;
    an instance started here is shut down at the end.
    """
    ray = _import_ray()
    started_at = time.perf_counter()
    started = False
    if not ray.is_initialized():
        address = options.address or os.environ.get("RAY_ADDRESS") or None
        if address:
            check_reachable(address)
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=options.local_cpus, include_dashboard=False, log_to_driver=False)
                started = True
        except (ConnectionError, ValueError, RuntimeError) as exc:
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RayUnavailable(
                f"cannot connect to {where}: {first}; start a head node with `ray start --head --port=6379` and pass --ray HEAD:6379, or drop --ray"
            ) from None
    try:
        context = ray.get_runtime_context()
        yield Cluster(address=context.gcs_address, cpus=int(ray.cluster_resources().get("CPU", 1)), started=started, startup_s=time.perf_counter() - started_at)
    finally:
        if started:
            ray.shutdown()


def describe_loss(event: dict) -> str:
    """One line for a ``"lost"`` event: which worker, which episode, why, and that it runs again."""
    worker = event.get("worker") or {}
    where = f"on {worker['host']} (pid {worker['pid']})" if worker else "before it started"
    return f"a Ray worker was lost {where} in episode {event['label']}: {event['error']}; the episode runs again on another worker"


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` as ``path.partial``, fsync, rename: a reader sees no file or all of it."""
    from patchdata.dataset.mcap_episode import PARTIAL_SUFFIX
    from patchdata.files import atomic_write

    path = Path(path)
    atomic_write(path, data, temp=path.with_name(path.name + PARTIAL_SUFFIX))


def _scratch_parent() -> Path:
    parent = Path(tempfile.gettempdir()) / SCRATCH_DIR
    parent.mkdir(parents=True, exist_ok=True)
    return parent


def _remove_stale_scratch(parent: Path) -> None:
    """Scratch directories of actors whose process is gone (killed before they cleaned up)."""
    for path in parent.iterdir():
        pid = path.name.split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except PermissionError:
            pass  # another user's live process


class EpisodeWorker:
    """The body of one Ray actor: runs episodes with one runner, returns their files' bytes.

    ``runner`` is ``("module:Class", kwargs)``; the class is built on the first episode as
    ``Class(scratch, **kwargs)`` and must have ``run(job) -> (payload, path)`` (the episode's
    finished file under ``scratch``) and ``close()``. Threads are limited to one before the
    runner's module (and numpy, torch) is imported.
    """

    def __init__(self, runner: tuple[str, dict]) -> None:
        from patchdata._runtime import limit_threads, prepare

        limit_threads(1)
        prepare()
        parent = _scratch_parent()
        _remove_stale_scratch(parent)
        self.scratch = Path(tempfile.mkdtemp(prefix=f"{os.getpid()}-", dir=parent))
        self._spec = runner
        self._runner = None

    def info(self) -> dict:
        """Who this worker is: pid, host, Ray node id, scratch directory."""
        import ray

        return {"pid": os.getpid(), "host": socket.gethostname(), "node": ray.get_runtime_context().get_node_id(), "scratch": str(self.scratch)}

    def run(self, job: Any) -> dict:
        """Run one episode; returns its payload, its file's bytes and their SHA-256, its wall and CPU seconds."""
        started, cpu = time.perf_counter(), time.process_time()
        if self._runner is None:
            cls, kwargs = self._spec
            self._runner = load_entry_point(cls)(self.scratch, **kwargs)
        payload, path = self._runner.run(job)
        data = Path(path).read_bytes()
        Path(path).unlink()
        return {
            "payload": payload,
            "data": data,
            "sha256": hashlib.sha256(data).hexdigest(),
            "seconds": time.perf_counter() - started,
            "cpu_s": time.process_time() - cpu,
        }

    def close(self) -> None:
        """Release the runner and remove the scratch directory."""
        if self._runner is not None:
            self._runner.close()
            self._runner = None
        shutil.rmtree(self.scratch, ignore_errors=True)


@dataclass
class _Slot:
    actor: Any
    generation: int
    info: dict | None = None
    job: int | None = None


class RayPool:
    """Runs jobs on ``workers`` Ray actors and writes each returned episode file into place.

    ``what`` names the work in error messages ("recording", "evaluation").
    """

    def __init__(self, runner: tuple[str, dict], workers: int, options: RayOptions, what: str = "recording") -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.runner = runner
        self.workers = workers
        self.options = options
        self.what = what
        self.attempts: list[int] = []
        """Per job: how many workers it was started on (after :meth:`run`)."""

    def _emit(self, event: dict) -> None:
        if self.options.on_event is not None:
            self.options.on_event({**event, "label": self._describe(event["job"])})

    def run(self, jobs: list, destination: Callable[[Any], Path], on_done: Callable[[Any, Any], None], describe: Callable[[Any], str] = str) -> None:
        """Run every job; for each finished one write its file to ``destination(job)``, then call
        ``on_done(job, payload)``. Raises RayJobFailed when a job's code fails or a job was lost
        ``max_attempts`` times; the actors are stopped on the way out."""
        ray = _import_ray()
        self._describe = describe
        from ray.exceptions import ObjectLostError, RayActorError, RayTaskError

        actor_class = ray.remote(num_cpus=1, max_restarts=0)(EpisodeWorker)
        pending = deque(range(len(jobs)))
        self.attempts = [0] * len(jobs)
        slots: list[_Slot] = []
        in_flight: dict[Any, tuple[str, int, int]] = {}  # ref -> (kind, slot, generation)
        generations = iter(range(1 << 62))

        def start(i: int) -> None:
            slot = _Slot(actor_class.remote(self.runner), next(generations))
            if i < len(slots):
                slots[i] = slot
            else:
                slots.append(slot)
            in_flight[slot.actor.info.remote()] = ("info", i, slot.generation)

        def dispatch(i: int) -> None:
            slot = slots[i]
            slot.job = None
            if not pending:
                return
            j = pending.popleft()
            self.attempts[j] += 1
            slot.job = j
            in_flight[slot.actor.run.remote(jobs[j])] = ("run", i, slot.generation)
            if slot.info is not None:
                self._emit({"event": "running", "job": jobs[j], "worker": slot.info, "attempt": self.attempts[j]})

        def lost(i: int, why: str) -> None:
            slot = slots[i]
            j = slot.job
            self._emit({"event": "lost", "job": jobs[j], "worker": slot.info, "error": why})
            if self.attempts[j] >= self.options.max_attempts:
                raise RayJobFailed(f"{self.what} of episode {describe(jobs[j])} was lost on {self.attempts[j]} workers; the last: {why}")
            pending.appendleft(j)
            ray.kill(slot.actor, no_restart=True)
            start(i)
            dispatch(i)

        try:
            for i in range(min(self.workers, len(jobs))):
                start(i)
                dispatch(i)
            while any(kind == "run" for kind, _, _ in in_flight.values()):
                [ref], _ = ray.wait(list(in_flight), num_returns=1)
                kind, i, generation = in_flight.pop(ref)
                if generation != slots[i].generation:
                    continue  # from an actor already replaced
                slot = slots[i]
                if kind == "info":
                    try:
                        slot.info = ray.get(ref)
                    except (RayActorError, ObjectLostError):
                        continue  # its run call reports the loss
                    if slot.job is not None:
                        self._emit({"event": "running", "job": jobs[slot.job], "worker": slot.info, "attempt": self.attempts[slot.job]})
                    continue
                try:
                    result = ray.get(ref)
                except RayTaskError as exc:
                    cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                    host = (slot.info or {}).get("host", "a worker")
                    raise RayJobFailed(
                        f"a {self.what} worker failed on {host} in episode {describe(jobs[slot.job])}: {type(cause).__name__}: {cause}"
                    ) from None
                except (RayActorError, ObjectLostError) as exc:
                    lost(i, str(exc).strip().splitlines()[0])
                    continue
                driver_started = time.perf_counter()
                if hashlib.sha256(result["data"]).hexdigest() != result["sha256"]:
                    lost(i, "the episode file arrived with another SHA-256 than the worker sent")
                    continue
                job = jobs[slot.job]
                write_atomically(destination(job), result["data"])
                on_done(job, result["payload"])
                self._emit(
                    {
                        "event": "done",
                        "job": job,
                        "worker": slot.info,
                        "seconds": result["seconds"],
                        "cpu_s": result["cpu_s"],
                        "bytes": len(result["data"]),
                        "driver_s": time.perf_counter() - driver_started,
                    }
                )
                dispatch(i)
            closing = [slot.actor.close.remote() for slot in slots]
            ray.wait(closing, num_returns=len(closing), timeout=30)
        finally:
            for slot in slots:
                ray.kill(slot.actor, no_restart=True)
