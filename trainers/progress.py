"""Progress for fits: a running clock while a library fit runs, and the CPU its process tree used.

Library fits (a GP's L-BFGS-B, a grid search) do not report progress; :func:`working`
shows a tqdm bar of elapsed seconds, refreshed from a thread, until the block ends, so
every fit longer than a second shows that it is alive and how long it has taken.

Usage::

    with working("fit failure map (exact GP)", enabled=True):
        model.fit(X, y)
    cpu = tree_cpu_seconds()        # this process and its workers
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def working(desc: str, enabled: bool = True, interval: float = 0.5) -> Iterator[None]:
    """A bar of elapsed seconds while the block runs (nothing when not ``enabled``)."""
    if not enabled:
        yield
        return
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit="s", bar_format="{desc}: {elapsed} elapsed{postfix}", leave=True)
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(interval):
            bar.refresh()

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    started = time.perf_counter()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        bar.set_postfix_str(f"done in {time.perf_counter() - started:.1f} s")
        bar.close()


def tree_cpu_seconds() -> float:
    """CPU seconds (user + system) of this process and all its children, live or finished.

    Grid searches and cross-validation folds run in joblib worker processes that stay alive
    between calls; ``time.process_time`` misses them and ``os.times`` counts only children
    already waited for, so the live ones are read through psutil (when it is installed).
    """
    t = os.times()
    total = t.user + t.system + t.children_user + t.children_system
    try:
        import psutil
    except ImportError:
        return total
    for child in psutil.Process().children(recursive=True):
        try:
            c = child.cpu_times()
            total += c.user + c.system
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return total
