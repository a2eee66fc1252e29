"""Which demonstrator can finish the task from Algorithm 1's failure states -- one lever at a time.

Every configuration runs the same patch-mode episodes (the recorder's Algorithm 1, seed s of
trial t is the recorder's ``s * 100003 + t``, no files written, nothing rendered): the planner
plans and executes, and at the first unexpected transition the demonstrator finishes. A row
changes one thing against the default (the observation-only demonstrator with its defaults --
sliding in and spiralling around the hand camera's close-range reading, released 8 mm down --
the Panda's grasp force and MuJoCo's no-slip solver):

    uv run python benchmarks/demonstrators.py                     # 21 trials, seed 0, 2 processes
    uv run python benchmarks/demonstrators.py --trials 0,3,6 --configs default,overhead-only

Prints one row per configuration: success / partial / failure over the episodes where the
demonstrator took over, its mean steps, CPU seconds, and the ratio of successes to the default's.
A demonstrator that does not finish from these states cannot teach a skill to; one whose
choices need information the skill lacks (the true state) cannot be imitated either
(docs/evaluation.md).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from dataclasses import replace

CONFIGS = {
    "default": {"expert": "observed"},
    "slide": {"expert": "observed", "search": {"strategy": "slide", "seated_drop_m": 0.010}},
    "overhead-only": {"expert": "observed", "close": False},
    "raster-overhead-only": {"expert": "observed", "close": False, "search": {"strategy": "raster"}},
    "robosuite-grasp": {"expert": "observed", "physics": "robosuite"},
    "true-state-expert": {"expert": "scripted"},
    "true-state-expert-robosuite-grasp": {"expert": "scripted", "physics": "robosuite"},
}
"""name -> what differs from the default (``slide``: stop 25's straight slide, released 10 mm
down; ``close``: the hand camera's close-range reading;
``physics: robosuite``: robosuite's gripper servo (about 6 N a finger) and no no-slip solver)."""


def _task_config(spec: dict):
    from patchdata.perception import PerceptionConfig
    from patchdata.tasks.base import TaskConfig

    config = TaskConfig(obstacle=spec.get("obstacle", False))
    if not spec.get("close", True):
        perception = PerceptionConfig()
        config = replace(config, perception=replace(perception, close=replace(perception.close, enabled=False)))
    if spec.get("physics") == "robosuite":
        config = replace(config, gripper_kp=1000.0, gripper_force_limit_n=20.0, noslip_iterations=0)
    return config


def run_config(name: str, spec: dict, trials: list[int], seed: int, noise: float) -> dict:
    """Run one configuration; returns its counts and per-episode rows."""
    from patchdata._runtime import limit_threads
    from patchdata.anomaly import AnomalyDetector
    from patchdata.control import GeneratorController
    from patchdata.experts.observed import ObservedInsertionExpert, SearchConfig
    from patchdata.episode import run_episode
    from patchdata.rollout import Rollout
    from patchdata.tasks import spec as task_spec
    from patchdata.vocabulary import FinishReason

    limit_threads(1)
    task_id = "shape-insertion-v0"
    task = task_spec(task_id).task_class()(_task_config(spec), task_spec(task_id))
    search = SearchConfig(**spec.get("search", {}))
    rows, cpu = [], time.process_time()
    try:
        for trial in trials:
            rollout = Rollout(task, AnomalyDetector(), noise=noise)

            def finisher(reason: str):
                if reason not in (FinishReason.HANDOVER, FinishReason.NO_PLAN):
                    return None
                expert = ObservedInsertionExpert(task, search=search) if spec["expert"] == "observed" else task.spec.make_expert(task)
                return GeneratorController(expert.actions)

            result = run_episode(
                rollout, trial, seed * 100_003 + trial, task.spec.make_planner, handover=lambda t: t.unexpected, finisher=finisher, finisher_max_steps=600
            )
            rows.append(
                {
                    "trial": trial,
                    "demonstrated": result.finisher is not None,
                    "outcome": result.outcome.outcome,
                    "steps": result.finisher_steps,
                    "hit": bool(getattr(task, "hit_obstacle", False)),
                }
            )
    finally:
        task.close()
    return {"name": name, "rows": rows, "cpu_s": time.process_time() - cpu}


def _run(args: tuple) -> dict:
    return run_config(*args)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", default="0-20", help="trials: 0-20, or a list 0,3,6 (default: all 21)")
    parser.add_argument("--seed", type=int, default=0, help="the recorder's seed (default: 0)")
    parser.add_argument("--noise", type=float, default=0.005, help="DART noise beta, metres (default: 0.005)")
    parser.add_argument("--obstacle", action="store_true", help="with the obstacle")
    parser.add_argument("--configs", default=",".join(CONFIGS), help=f"comma-separated, of: {', '.join(CONFIGS)}")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None, metavar="FILE", help="also write every episode's row to FILE")
    args = parser.parse_args()
    a, _, b = args.trials.partition("-")
    trials = list(range(int(a), int(b) + 1)) if b else [int(t) for t in args.trials.split(",")]
    names = [n.strip() for n in args.configs.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        raise SystemExit(f"unknown configuration {unknown[0]!r}; one of {', '.join(CONFIGS)}")
    jobs = [(n, {**CONFIGS[n], "obstacle": args.obstacle}, trials, args.seed, args.noise) for n in names]
    started = time.perf_counter()
    with mp.get_context("spawn").Pool(max(1, args.workers)) as pool:
        results = pool.map(_run, jobs)
    wall = time.perf_counter() - started
    base = None
    print(
        f"{len(trials)} trials, seed {args.seed}, DART noise {args.noise * 1000:.0f} mm{', obstacle' if args.obstacle else ''}; "
        f"{wall:.0f} s wall, {sum(r['cpu_s'] for r in results):.0f} CPU s"
    )
    print("| configuration | demonstrated | success | partial | failure | hit obstacle | mean steps | CPU s | successes / default |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        demo = [row for row in r["rows"] if row["demonstrated"]]
        count = {k: sum(row["outcome"] == k for row in demo) for k in ("success", "partial", "failure")}
        if r["name"] == "default" or base is None:
            base = base or max(count["success"], 1)
        steps = sum(row["steps"] for row in demo) / max(len(demo), 1)
        print(
            f"| {r['name']} | {len(demo)} | {count['success']} | {count['partial']} | {count['failure']} | "
            f"{sum(row['hit'] for row in demo)} | {steps:.0f} | {r['cpu_s']:.0f} | {count['success'] / base:.2f} |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
