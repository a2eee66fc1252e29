"""Planning time per query and collision checks per second on shape-insertion scenes.

For each trial (and each seed of ``--seeds``) the task is reset, the planner plans from the
observation (no execution), and the wall time of the query is recorded, with and without
the obstacle. Printed: the median and 95th percentile per query (queries that end without a
plan, the planner's "no plan" answer, listed apart), and the collision checks per second,
both raw (random configurations against one scene) and inside planning (checks over
planning time, which is mostly inverse kinematics of the 24 grasp candidates' key poses and
the model's compilation, so it reads far lower than the raw rate).

``--compare`` plans every query twice in the same run, first on the reference paths (every
exact speed-up off, :mod:`patchdata.speed`) and then as shipped, prints both medians and their
ratio, and checks that the two plans are the same waypoint for waypoint (CPU seconds, with the
load average).

    uv run python benchmarks/planning_speed.py [--seeds 1] [--trials all] [--compare]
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
    parser.add_argument("--compare", action="store_true", help="also plan each query on the reference paths (before/after, CPU s)")
    args = parser.parse_args()
    if args.compare:
        compare(args)
        return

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
    print(
        f"{'scene':<10} {'plans':>5} {'median s':>8} {'p95 s':>7}   {'no plan':>7} {'median s':>8} {'p95 s':>7}   {'checks/query':>12} {'checks per planning s':>21}"
    )
    for obstacle, planned, failed, cps, median_checks in rows:
        print(
            f"{'obstacle' if obstacle else 'free':<10} {len(planned):>5} {_percentiles(planned)}   {len(failed):>7} {_percentiles(failed)}   {median_checks:>12,} {cps:>21,.0f}"
        )
    print(f"raw collision checks per second (random configurations, one scene): {raw:,.0f}")


def _plan_cpu(task, trial: int, seed: int, settings):
    from patchdata import speed
    from patchdata.planning.plan import NoPlanError
    from patchdata.episode import planner_seed

    obs = task.reset(trial=trial, seed=seed)
    with speed.using(settings):
        t0 = time.process_time()
        try:
            plan = task.spec.make_planner(planner_seed(seed, trial)).plan(obs)
        except NoPlanError as exc:
            return time.process_time() - t0, exc.reason
    return time.process_time() - t0, [(wp.phase, tuple(np.asarray(wp.q).tolist()), wp.target.pos, wp.target.quat) for wp in plan.waypoints]


def compare(args) -> None:
    """Each query planned on the reference paths and as shipped, in one run."""
    import os

    from patchdata import speed
    from patchdata.tasks import make

    trials = list(range(21)) if args.trials == "all" else [int(t) for t in args.trials.split(",")]
    print(f"load average {os.getloadavg()[0]:.2f} at start; CPU seconds per query (planner seed as the evaluator's, evaluation seeds 1000000+)")
    print(f"{'scene':<10} {'queries':>7} {'reference median':>16} {'shipped median':>14} {'ratio':>6} {'shipped p95':>11} {'same plans':>10}")
    for obstacle in (False, True):
        task = make("shape-insertion", obstacle=obstacle, camera_height=16, camera_width=16)
        before, after, same = [], [], 0
        try:
            for seed in range(1_000_000, 1_000_000 + args.seeds):
                for trial in trials:
                    b, plan_b = _plan_cpu(task, trial, seed, speed.REFERENCE)
                    a, plan_a = _plan_cpu(task, trial, seed, speed.SHIPPED)
                    before.append(b)
                    after.append(a)
                    same += plan_a == plan_b
        finally:
            task.close()
        print(
            f"{'obstacle' if obstacle else 'free':<10} {len(after):>7} {np.median(before):16.3f} {np.median(after):14.3f} {np.median(before) / np.median(after):5.2f}x {np.percentile(after, 95):11.3f} {same:>6}/{len(after)}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
