"""Evaluation speed: episodes per minute of each condition, and the paper protocol's time.

Runs a few trials of every condition (the same trials, seed 0) into a scratch directory with
1 worker, then with 2 workers on the same cells, and prints episodes per minute (wall) and CPU
seconds per episode for each, the speed-up of 2 workers, and the time the paper protocol
(`patchdata eval --protocol paper`: every condition on 21 trials with and without the
obstacle, the hybrid sweep over 1 / 5 / 10 / 20 demonstrations, 10 door trials) takes at
the measured rates with 2 workers. ``--full`` runs the paper protocol itself and times it.

Usage::

    uv run python benchmarks/eval_speed.py --models models/demo
    uv run python benchmarks/eval_speed.py --models models/demo --trials 0,8,15 --full
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from patchdata._runtime import prepare

prepare()


def _timed(out: Path, cells, config, workers: int) -> tuple[float, float, int]:
    from eval.protocol import run_cells

    started, cpu = time.perf_counter(), time.process_time()
    children = os.times()
    n = run_cells(out, cells, config, workers=workers)
    after = os.times()
    child_cpu = (after.children_user + after.children_system) - (children.children_user + children.children_system)
    return time.perf_counter() - started, time.process_time() - cpu + child_cpu, n


def main() -> None:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, default=None, help="a `patchdata train all` bundle (without: the planner only)")
    parser.add_argument("--conditions", default="planner,hybrid,dmp,imitation")
    parser.add_argument("--trials", default="1,8,15", help="trials per condition (default: one of each shape)")
    parser.add_argument("--full", action="store_true", help="also run the paper protocol itself with 2 workers and time it")
    args = parser.parse_args()

    from eval.conditions import ConditionError, parse_condition
    from eval.protocol import EvalConfig, cells_for, paper_cells

    names = [n for n in args.conditions.split(",") if n]
    usable = []
    for name in names:
        condition = parse_condition(name)
        if condition.needs_models:
            try:
                if args.models is None:
                    raise ConditionError("no --models")
                condition.check_models(args.models, "shape-insertion-v0")
            except ConditionError as exc:
                print(f"skipping {name}: {exc}")
                continue
        usable.append(name)
    trials = tuple(int(t) for t in args.trials.split(","))
    config = EvalConfig(trials=trials, seeds=(0,), models=str(args.models) if args.models else None)
    scratch = Path(tempfile.mkdtemp(prefix="eval-speed-"))
    rates: dict[str, float] = {}
    print(f"{'condition':<12} {'episodes':>8} {'1 worker ep/min':>16} {'CPU s/ep':>9} {'2 workers ep/min':>17} {'speed-up':>9}")
    try:
        for name in usable:
            cells = cells_for("shape-insertion-v0", False, [name])
            wall1, cpu1, n1 = _timed(scratch / "one", cells, config, 1)
            wall2, _cpu2, n2 = _timed(scratch / "two", cells, config, 2)
            rate1, rate2 = 60 * n1 / wall1, 60 * n2 / wall2
            rates[name] = rate2
            print(f"{name:<12} {n1:>8} {rate1:>16.1f} {cpu1 / n1:>9.1f} {rate2:>17.1f} {rate2 / rate1:>8.2f}x", flush=True)
        cells = paper_cells(usable)
        episodes = {c.key: (21 if c.task.startswith("shape") else 10) for c in cells}
        minutes = sum(episodes[c.key] / rates.get(c.condition.kind, rates.get("planner", 1.0)) for c in cells)
        print(
            f"paper protocol: {len(cells)} cells, {sum(episodes.values())} episodes; at the 2-worker rates above about {minutes:.1f} min "
            "(obstacle cells counted at the same rate; the hybrid sweep's training is not included)"
        )
        if args.full:
            full = EvalConfig(seeds=(0,), models=config.models)
            wall, cpu, n = _timed(scratch / "paper", cells, full, 2)
            print(f"paper protocol run: {n} episodes in {wall / 60:.1f} min with 2 workers ({cpu:.0f} CPU s)")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
