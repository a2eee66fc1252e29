"""Open-loop insertion at the perceived slot against the true slot, over the 21 trials.

This is the starting point of the whole study: with the default perception error (about
1 cm on the slot) the open-loop insertion mostly ends partial or failed, while the same
motion with the true poses succeeds.

    uv run python benchmarks/failure_probe.py [--obstacle] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter


def main() -> None:
    """Run both probes over every trial and print the counts side by side."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--obstacle", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from patchdata.probes import open_loop_insertion
    from patchdata.tasks import make

    task = make("shape-insertion", obstacle=args.obstacle)
    counts = {"perceived": Counter(), "true": Counter()}
    reasons = {"perceived": Counter(), "true": Counter()}
    start = time.perf_counter()
    for trial in range(task.n_trials):
        for poses in ("perceived", "true"):
            task.reset(trial=trial, seed=args.seed)
            result = open_loop_insertion(task, poses=poses)
            counts[poses][result.outcome.outcome] += 1
            reasons[poses][result.outcome.reason] += 1
        print(f"\rtrial {trial + 1}/{task.n_trials}  {time.perf_counter() - start:5.0f} s", end="", flush=True)
    print()
    print(f"open-loop insertion over {task.n_trials} trials (seed {args.seed}{', obstacle' if args.obstacle else ''})")
    print(f"{'poses':<10} {'success':>8} {'partial':>8} {'failure':>8}   reasons")
    for poses in ("perceived", "true"):
        c = counts[poses]
        why = ", ".join(f"{k} {v}" for k, v in reasons[poses].most_common())
        print(f"{poses:<10} {c['success']:>8} {c['partial']:>8} {c['failure']:>8}   {why}")
    print("paper, real robot, pure planner: success 1, partial 15, failure 5")


if __name__ == "__main__":
    main()
