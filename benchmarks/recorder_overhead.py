"""The recorder against the bare simulation loop, and --workers 2 against one worker.

1. Records a short session (default 2 episodes) and times it.
2. Replays the very same executed actions, from the same start states, through the bare
   simulation loop with the same cameras rendered every step and nothing logged.
3. Records the same episodes with 1 and with 2 worker processes.

All in one run; prints the ratios. Planning (RRT) is part of recording but not of the bare
loop, so the overhead is printed with and without it.

    uv run python benchmarks/recorder_overhead.py [--episodes 2] [--workers-episodes 4]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def bare_loop(root: Path, camera_size: int) -> tuple[float, int]:
    """Seconds to replay every recorded episode's executed actions with both cameras rendered."""
    from patchdata.tasks import make
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.dataset.session import Session

    task = make("shape-insertion", camera_height=camera_size, camera_width=camera_size)
    episodes = [read_episode(p, with_images=False) for p in Session(root).episode_paths()]
    task.reset(trial=0, seed=0)
    task.render("angled")  # GL context outside the timing
    frames = 0
    start = time.perf_counter()
    for ep in episodes:
        task.reset(trial=int(ep.summary["trial"]), seed=int(ep.summary["seed"]))
        for action in ep.executed:
            task.render("overhead")
            task.render("angled")
            task.step(action)
            frames += 1
    elapsed = time.perf_counter() - start
    task.close()
    return elapsed, frames


def record(root: Path, episodes: int, camera_size: int, workers: int) -> dict:
    """Record and time a session; returns the timings."""
    from recorders.config import RecorderConfig
    from recorders.record import record_session

    marks = {}
    start = time.perf_counter()

    def on_episode(progress):
        marks["recorded"] = time.perf_counter()

    progress = record_session(root, RecorderConfig(episodes=episodes, camera_size=camera_size), workers=workers, on_episode=on_episode)
    end = time.perf_counter()
    planning = 0.0
    for path in sorted((root / "episodes").glob("*.mcap")):
        from patchdata.dataset.mcap_episode import read_episode

        ep = read_episode(path, with_images=False)
        planning += sum(p["plan"].get("planning_time_s", 0.0) for p in ep.plans)
    return {"total": end - start, "recording": marks["recorded"] - start, "dataset": end - marks["recorded"], "frames": progress.frames, "planning": planning}


def main() -> None:
    """Run the three measurements and print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--workers-episodes", type=int, default=4, help="episodes for the workers comparison (0 skips it)")
    parser.add_argument("--camera-size", type=int, default=128)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rec = record(tmp / "overhead", args.episodes, args.camera_size, workers=1)
        bare, frames = bare_loop(tmp / "overhead", args.camera_size)
        assert frames == rec["frames"], (frames, rec["frames"])
        print(f"{frames} frames, 2 cameras at {args.camera_size}x{args.camera_size}")
        print(f"bare simulation loop           {bare:7.1f} s   {frames / bare:6.1f} frames/s")
        print(f"recorder, episodes             {rec['recording']:7.1f} s   (of which planning {rec['planning']:.1f} s)")
        print(f"recorder, LeRobot dataset      {rec['dataset']:7.1f} s")
        print(f"recorder / bare, whole session {rec['total'] / bare:7.2f}")
        print(f"recorder / bare, episodes only {rec['recording'] / bare:7.2f}")
        print(f"recorder / bare, without planning {(rec['total'] - rec['planning']) / bare:4.2f}")
        if args.workers_episodes:
            one = record(tmp / "w1", args.workers_episodes, args.camera_size, workers=1)
            two = record(tmp / "w2", args.workers_episodes, args.camera_size, workers=2)
            print(
                f"{args.workers_episodes} episodes: 1 worker {one['total']:.1f} s, 2 workers {two['total']:.1f} s, speed-up {one['total'] / two['total']:.2f}x"
            )
        print(json.dumps({"bare_s": bare, **{f"recorder_{k}": v for k, v in rec.items()}}))


if __name__ == "__main__":
    main()
