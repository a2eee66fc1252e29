"""Exclusive CPU accounting by category, for the profiling benchmarks (not used by the product).

:class:`CpuAccount` wraps named functions and methods so that every call charges the process
CPU time (``time.process_time``: all threads, so llvmpipe's and torch's worker threads count)
spent inside it, minus what nested wrapped calls charge to their own categories, to one
category. What no wrapped call claims lands in the category of the outermost frame
(``other``). Two clock reads per call: about a microsecond, measured by :meth:`overhead`.

Usage::

    account = CpuAccount()
    account.wrap(mujoco, "mj_step2", "MuJoCo physics")
    account.wrap(CameraRig, "render", lambda self, camera: f"render {camera}")
    with account.measure():
        run_the_episode()
    account.table()        # [(category, cpu_s, calls)] largest first
    account.restore()      # put the originals back
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from typing import Any

Category = str | Callable[..., str]


class CpuAccount:
    """Exclusive process-CPU seconds per category over wrapped calls (module docstring)."""

    def __init__(self, root: str = "other") -> None:
        self.root = root
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: Counter[str] = Counter()
        self._stack: list[str] = [root]
        self._mark = time.process_time()
        self._originals: list[tuple[Any, str, Any]] = []
        self.total_cpu = 0.0
        self.total_wall = 0.0

    def _enter(self, category: str) -> None:
        now = time.process_time()
        self.seconds[self._stack[-1]] += now - self._mark
        self._mark = now
        self._stack.append(category)
        self.calls[category] += 1

    def _exit(self) -> None:
        now = time.process_time()
        self.seconds[self._stack.pop()] += now - self._mark
        self._mark = now

    def wrap(self, owner: Any, name: str, category: Category) -> None:
        """Charge calls of ``owner.name`` to ``category`` (a name, or a function of the call's
        arguments returning one)."""
        original = owner.__dict__[name] if isinstance(owner, type) and name in owner.__dict__ else getattr(owner, name)
        if isinstance(original, (staticmethod, classmethod)):
            raise TypeError(f"{name}: wrap the function behind a static or class method instead")
        func = original

        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            self._enter(category(*args, **kwargs) if callable(category) else category)
            try:
                return func(*args, **kwargs)
            finally:
                self._exit()

        self._originals.append((owner, name, original))
        setattr(owner, name, wrapper)

    def restore(self) -> None:
        """Put every wrapped function back."""
        for owner, name, original in reversed(self._originals):
            setattr(owner, name, original)
        self._originals.clear()

    @contextlib.contextmanager
    def measure(self) -> Iterator[None]:
        """Account the CPU of the block (adds to totals across blocks)."""
        self._stack = [self.root]
        wall, cpu = time.perf_counter(), time.process_time()
        self._mark = cpu
        try:
            yield
        finally:
            now = time.process_time()
            self.seconds[self._stack[0]] += now - self._mark
            self._mark = now
            self.total_cpu += now - cpu
            self.total_wall += time.perf_counter() - wall

    def table(self) -> list[tuple[str, float, int]]:
        """``(category, cpu seconds, calls)``, largest first."""
        rows = [(name, secs, self.calls.get(name, 0)) for name, secs in self.seconds.items() if secs > 0 or self.calls.get(name)]
        return sorted(rows, key=lambda r: -r[1])

    def category_seconds(self, prefix: str) -> float:
        """Seconds of every category starting with ``prefix``."""
        return sum(s for name, s in self.seconds.items() if name.startswith(prefix))

    @staticmethod
    def overhead(n: int = 20000) -> float:
        """CPU seconds one wrapped call adds (two clock reads and the bookkeeping)."""
        account = CpuAccount()

        class Probe:
            def f(self) -> None:
                return None

        probe = Probe()
        t0 = time.process_time()
        for _ in range(n):
            probe.f()
        bare = time.process_time() - t0
        account.wrap(Probe, "f", "probe")
        with account.measure():
            t0 = time.process_time()
            for _ in range(n):
                probe.f()
            wrapped = time.process_time() - t0
        account.restore()
        return max(0.0, (wrapped - bare) / n)
