"""Planning time per query and collision checks per second on shape-insertion scenes.

For each trial (and each seed of ``--seeds``) the task is reset, the planner plans from the
observation (no execution), and the wall time of the query is recorded, with and without
the obstacle. Printed: the median and 95th percentile per query (queries that end without a
plan, the planner's "no plan" answer, listed apart), and the collision checks per second,
both raw (random configurations against one scene) and inside planning (checks over
planning time, which is mostly inverse kinematics of the 24 grasp candidates' key poses and
the model's compilation, so it reads far lower than the raw rate).

    uv run python benchmarks/planning_speed.py [--seeds 1] [--trials all]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _percentiles(values: list[float]) -> str:
    if not values:
        return "   -        -   "
    return f"{np.median(values):7.3f} {np.percentile(values, 95):7.3f}"


def raw_checks_per_second(obs, n: int = 20000) -> float:
    """In-collision tests per second on random configurations of one scene."""
    from patchdata.planning.shape_insertion_planner import insertion_scene
    from patchdata.planning.world_model import WorldModel

    shape = next(k.split("/", 1)[1] for k in obs.objects if k.startswith("slot/"))
    world = WorldModel(insertion_scene(obs.objects, shape)[0])
    rng = np.random.default_rng(0)
    qs = rng.uniform(world.limits[:, 0], world.limits[:, 1], size=(n, world.limits.shape[0]))
    t0 = time.perf_counter()
    for q in qs:
        world.in_collision(q)
    return n / (time.perf_counter() - t0)


def main() -> None:
    """Plan every selected trial with and without the obstacle and print the statistics."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=1, help="seeds per trial (default: 1)")
    parser.add_argument("--trials", default="all", help="'all' or a list like 0,3,7")
    args = parser.parse_args()

    from patchdata.planning.plan import NoPlanError
    from patchdata.planning.shape_insertion_planner import InsertionPlanner
    from patchdata.tasks import make

    trials = list(range(21)) if args.trials == "all" else [int(t) for t in args.trials.split(",")]
    rows = []
    raw = None
    for obstacle in (False, True):
        task = make("shape-insertion", obstacle=True) if obstacle else make("shape-insertion")
        planned, failed = [], []
        checks = 0
        per_query: list[int] = []
        plan_time = 0.0
        try:
            for seed in range(args.seeds):
                for trial in trials:
                    obs = task.reset(trial=trial, seed=seed)
                    if raw is None:
                        raw = raw_checks_per_second(obs)
                    t0 = time.perf_counter()
                    try:
                        plan = InsertionPlanner(seed=seed).plan(obs)
                    except NoPlanError:
                        failed.append(time.perf_counter() - t0)
                        continue
                    dt = time.perf_counter() - t0
                    planned.append(dt)
                    checks += plan.stats["collision_checks"]
                    per_query.append(plan.stats["collision_checks"])
                    plan_time += dt
                    print(f"\r{'obstacle' if obstacle else 'free'}: {len(planned) + len(failed)}/{len(trials) * args.seeds}", end="", flush=True)
        finally:
            task.close()
        rows.append((obstacle, planned, failed, checks / plan_time if plan_time else 0.0, int(np.median(per_query)) if per_query else 0))
    print()
    print(f"planning time per query, shape-insertion, {len(trials)} trials x {args.seeds} seed(s)")
    print(f"{'scene':<10} {'plans':>5} {'median s':>8} {'p95 s':>7}   {'no plan':>7} {'median s':>8} {'p95 s':>7}   {'checks/query':>12} {'checks per planning s':>21}")
    for obstacle, planned, failed, cps, median_checks in rows:
        print(f"{'obstacle' if obstacle else 'free':<10} {len(planned):>5} {_percentiles(planned)}   {len(failed):>7} {_percentiles(failed)}   {median_checks:>12,} {cps:>21,.0f}")
    print(f"raw collision checks per second (random configurations, one scene): {raw:,.0f}")


if __name__ == "__main__":
    main()
