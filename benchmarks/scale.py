"""Scaling of recording: episodes per minute with 1 and 2 local workers and with 2 Ray workers.

Records the same episodes (same config and seed) three times in one run: in this process (1
worker), with 2 spawned local workers, and with 2 Ray actors on a local Ray instance started
here (or the cluster at --address). Prints for each the episodes per minute of the recording
phase (first call to last finished episode: worker start-up included, Ray's own start-up not)
and end to end (with the derived views, which the driver builds alone at the end), the
speed-up over 1 worker, CPU seconds per episode, and how loaded the machine was meanwhile
(the CPU other processes used, in cores). Then Ray's start-up cost (seconds, memory of its
processes, memory of one worker), the driver's cost per episode (check, write, hash,
manifest) and the manifest rewrite at 100, 1k and 10k episodes, the write-fsync-rename of one file alone: the inputs of the scaling model
in docs/scaling.md.

Usage::

    uv run python benchmarks/scale.py                          # 4 episodes at 48 px
    uv run python benchmarks/scale.py --episodes 8 --camera-size 128
    uv run python benchmarks/scale.py --address HEAD:6379 --ray-workers 32 --skip-local
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from patchdata._runtime import limit_threads, prepare

prepare()


class Load:
    """CPU used by the whole machine between start() and stop(), minus what we account for."""

    def __init__(self) -> None:
        import psutil

        self._psutil = psutil
        self.cores = psutil.cpu_count()

    def start(self) -> None:
        """Start the window."""
        times = self._psutil.cpu_times()
        self._busy = sum(times) - times.idle - getattr(times, "iowait", 0.0)
        self._wall = time.perf_counter()

    def others(self, ours_cpu_s: float) -> float:
        """Cores other processes kept busy on average since start(), given our CPU seconds."""
        times = self._psutil.cpu_times()
        busy = sum(times) - times.idle - getattr(times, "iowait", 0.0) - self._busy
        return max(0.0, busy - ours_cpu_s) / max(time.perf_counter() - self._wall, 1e-9)


def _descendants_memory(pid: int) -> dict[str, tuple[int, int, int]]:
    """Per process name among a process's descendants (not the process itself): (count, RSS
    bytes, USS bytes). USS is the memory only that process holds; RSS counts shared pages again."""
    import psutil

    by_name: dict[str, tuple[int, int, int]] = {}
    for child in psutil.Process(pid).children(recursive=True):
        try:
            name = child.name()
            if name == "python":  # Ray's helper daemons run as python scripts: name them by their script
                script = next((a for a in child.cmdline() if a.endswith(".py")), "python")
                name = Path(script).stem
            mem = child.memory_full_info()
        except psutil.Error:
            continue
        count, rss, uss = by_name.get(name, (0, 0, 0))
        by_name[name] = (count + 1, rss + mem.rss, uss + mem.uss)
    return by_name


def _record(root: Path, config, workers: int, ray=None) -> dict:
    from recorders.record import record_session

    stamps: list[float] = []
    before, cpu = os.times(), time.process_time()
    started = time.perf_counter()
    record_session(root, config, workers=workers, ray=ray, on_episode=lambda _p: stamps.append(time.perf_counter()))
    ended = time.perf_counter()
    after = os.times()
    children = (after.children_user + after.children_system) - (before.children_user + before.children_system)
    return {
        "recording_s": stamps[-1] - started,
        "total_s": ended - started,
        "derived_s": ended - stamps[-1],
        "driver_cpu_s": time.process_time() - cpu,
        "children_cpu_s": children,
        "episodes": len(stamps),
    }


def _manifest_write_s(entries: int, scratch: Path) -> float:
    """Seconds to rewrite a manifest listing ``entries`` episodes (what the driver does after each one)."""
    from patchdata.dataset.session import Session

    session = Session(scratch / f"manifest-{entries}")
    episode = {
        "episode": 0,
        "trial": 0,
        "seed": 0,
        "frames": 300,
        "outcome": "success",
        "reason": "in slot",
        "transitions": 12,
        "unexpected": 1,
        "demo": True,
        "status": "complete",
        "file": "episodes/episode_000000.mcap",
        "size": 2_000_000,
        "sha256": "0" * 64,
    }
    listed = [{**episode, "episode": i, "file": f"episodes/episode_{i:06d}.mcap"} for i in range(entries)]
    times = []
    for _ in range(3):
        t = time.perf_counter()
        session.write_manifest({"task": "shape-insertion-v0", "seed": 0}, listed)
        times.append(time.perf_counter() - t)
    return min(times)


def _write_fsync_s(size: int, scratch: Path, n: int = 40) -> float:
    """Median seconds to write ``size`` bytes as ``.partial``, fsync and rename them into place:
    the file-system part of the driver's work per episode, without the rest."""
    from recorders.ray_pool import write_atomically

    data = os.urandom(size)
    times = []
    for i in range(n):
        t = time.perf_counter()
        write_atomically(scratch / "fsync" / f"episode_{i:06d}.mcap", data)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4, help="episodes per run (default: 4)")
    parser.add_argument("--camera-size", type=int, default=48, metavar="PX", help="camera size (default: 48)")
    parser.add_argument("--address", default=None, help="a Ray cluster for the Ray run (default: a local instance with --ray-workers CPUs)")
    parser.add_argument("--ray-workers", type=int, default=2, help="Ray actors (default: 2)")
    parser.add_argument("--skip-local", action="store_true", help="only the Ray run (on a cluster)")
    args = parser.parse_args()
    limit_threads(1)

    import psutil

    from recorders.config import RecorderConfig
    from recorders.ray_pool import RayOptions, ray_connection

    config = RecorderConfig(episodes=args.episodes, camera_size=args.camera_size, seed=0, use_videos=False)
    scratch = Path(tempfile.mkdtemp(prefix="scale-"))
    load = Load()
    print(
        f"scale: {args.episodes} episodes of {config.task} at {args.camera_size} px, seed 0; this machine: {load.cores} cores, "
        f"load average {os.getloadavg()[0]:.1f} at the start",
        flush=True,
    )
    print(
        f"{'run':<16} {'episodes':>8} {'record s':>9} {'ep/min':>7} {'speed-up':>9} {'+derived s':>11} {'ep/min e2e':>11} {'CPU s/ep':>9} {'others (cores)':>15}",
        flush=True,
    )
    rows: dict[str, dict] = {}

    def show(name: str, r: dict, ours_cpu: float, others: float) -> None:
        r["rate"] = 60 * r["episodes"] / r["recording_s"]
        base = rows.get("1 local worker", r)["rate"]
        rows[name] = r
        print(
            f"{name:<16} {r['episodes']:>8} {r['recording_s']:>9.1f} {r['rate']:>7.2f} {r['rate'] / base:>8.2f}x {r['derived_s']:>11.1f} "
            f"{60 * r['episodes'] / r['total_s']:>11.2f} {ours_cpu / r['episodes']:>9.1f} {others:>15.2f}",
            flush=True,
        )

    try:
        if not args.skip_local:
            load.start()
            r = _record(scratch / "one", config, 1)
            show("1 local worker", r, r["driver_cpu_s"], load.others(r["driver_cpu_s"]))
            load.start()
            r = _record(scratch / "two", config, 2)
            ours = r["driver_cpu_s"] + r["children_cpu_s"]
            show("2 local workers", r, ours, load.others(ours))

        events: list[dict] = []
        rss: dict[int, int] = {}

        def on_event(event: dict) -> None:
            events.append(event)
            if event["event"] == "done":
                try:
                    rss[event["worker"]["pid"]] = psutil.Process(event["worker"]["pid"]).memory_info().rss
                except (psutil.Error, TypeError):
                    pass  # on another node

        options = RayOptions(address=args.address, local_cpus=None if args.address else args.ray_workers, on_event=on_event)
        before = set(_descendants_memory(os.getpid()))
        import_started = time.perf_counter()
        import ray  # noqa: F401  (timed: the driver pays it once)

        import_s = time.perf_counter() - import_started
        with ray_connection(options) as cluster:
            time.sleep(2.0)  # let Ray's prestarted idle workers come up before measuring its memory
            ray_memory = {k: v for k, v in _descendants_memory(os.getpid()).items() if k not in before}
            load.start()
            r = _record(scratch / "ray", config, args.ray_workers, ray=options)
            worker_cpu = sum(e["cpu_s"] for e in events if e["event"] == "done")
            show(f"{args.ray_workers} Ray workers", r, r["driver_cpu_s"] + worker_cpu, load.others(r["driver_cpu_s"] + worker_cpu))
        done = [e for e in events if e["event"] == "done"]
        where = f"the cluster at {cluster.address}" if not cluster.started else f"a local instance ({args.ray_workers} CPUs, no dashboard)"
        total_rss, total_uss = sum(v[1] for v in ray_memory.values()), sum(v[2] for v in ray_memory.values())
        print(
            f"Ray start-up: import ray {import_s:.1f} s, then {cluster.startup_s:.1f} s to {'start' if cluster.started else 'connect to'} {where}; "
            f"its processes before any actor: {total_rss / 2**20:.0f} MiB RSS, {total_uss / 2**20:.0f} MiB USS"
            + (" (local processes only)" if not cluster.started else "")
        )
        print(
            "  "
            + ", ".join(
                f"{name}{f' x{n}' if n > 1 else ''} {res / 2**20:.0f}/{uniq / 2**20:.0f}"
                for name, (n, res, uniq) in sorted(ray_memory.items(), key=lambda kv: -kv[1][1])
            )
            + " MiB RSS/USS"
        )
        if rss:
            print(f"one Ray worker (simulator + renderer) after its episodes: {statistics.median(rss.values()) / 2**20:.0f} MiB resident")
        driver = sorted(e["driver_s"] for e in done)
        size = statistics.median(e["bytes"] for e in done)
        print(
            f"driver per episode (Ray): median {1e3 * statistics.median(driver):.0f} ms, max {1e3 * driver[-1]:.0f} ms to check, write, fsync, hash and "
            f"list a {size / 1e6:.1f} MB file; worker per episode: median {statistics.median(e['seconds'] for e in done):.1f} s wall, "
            f"{statistics.median(e['cpu_s'] for e in done):.1f} s CPU; derived views (driver, at the end): {r['derived_s'] / r['episodes']:.2f} s per episode"
        )
        write_s = _write_fsync_s(int(size), scratch)
        print(f"write, fsync and rename of a {size / 1e6:.1f} MB episode file alone: median {1e3 * write_s:.1f} ms ({size / 1e6 / write_s:.0f} MB/s)")
        print(
            "manifest rewrite after each episode: " + ", ".join(f"{n} episodes listed {1e3 * _manifest_write_s(n, scratch):.0f} ms" for n in (100, 1000, 10000))
        )
        if "2 local workers" in rows and f"{args.ray_workers} Ray workers" in rows:
            one = rows["1 local worker"]["rate"]
            print(
                f"speed-up over 1 worker: 2 local workers {rows['2 local workers']['rate'] / one:.2f}x, "
                f"{args.ray_workers} Ray workers {rows[f'{args.ray_workers} Ray workers']['rate'] / one:.2f}x; load average now {os.getloadavg()[0]:.1f}"
            )
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
