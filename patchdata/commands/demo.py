"""The end-to-end main job: record, train, evaluate, and print one results table.

On its small default it records a patch session (Algorithm 1: the planner runs each trial and
the observation-only expert demonstrates, with DART noise, wherever the plan fails) over all 21
shape-insertion trials and a short full-demo session with the obstacle (for the DMP and
imitation baselines), trains everything offline from those sessions (`patchdata train
all`: failure map, VAE, skill, initiation set, DMP, imitation policy), then evaluates the
hybrid controller of Algorithm 2 against the pure planner, the DMP and pure imitation on a
few held-out (trial, seed) pairs -- the evaluation seeds are never a recording's -- and
prints the results table beside the paper's. Everything lands in one folder:

    OUT/sessions/patch, OUT/sessions/full-demo   recorded sessions
    OUT/models/                                   the trained bundle
    OUT/eval/                                     evaluated episodes (sessions), results.md/csv/json, plots

What the small run can show: whether the planner alone fails where the paper's did, and
whether patching it with the skill learned from these demonstrations helps on the same
trials, with intervals as wide as a few trials make them. What it cannot show: the paper's
rates to a few percent (use `patchdata eval --protocol paper` with several seeds).

Examples:
    patchdata demo                                   # the default, into runs/demo-<time>
    patchdata demo --out runs/demo --eval-trials 0-20 --seeds 0-1 --workers 2
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import parse_trials

DEFAULT_EVAL_TRIALS = "1,4,8,11,15,18"
"""Two trials of each shape, from different start cells."""


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata demo``."""
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default: runs/demo-<time>)")
    parser.add_argument("--episodes", type=int, default=21, help="patch-session episodes, cycling through the 21 trials (default: 21)")
    parser.add_argument(
        "--full-demo-episodes", type=int, default=2, metavar="N", help="full-demo episodes with the obstacle, for the DMP and imitation (default: 2)"
    )
    parser.add_argument("--eval-trials", default=DEFAULT_EVAL_TRIALS, metavar="TRIALS", help=f"trials to evaluate (default: {DEFAULT_EVAL_TRIALS})")
    parser.add_argument("--seeds", default="0", help="evaluation seeds (default: 0)")
    parser.add_argument("--conditions", default="planner,hybrid,dmp,imitation", help="conditions to evaluate (default: planner,hybrid,dmp,imitation)")
    parser.add_argument("--camera-size", type=int, default=64, metavar="PX", help="camera height and width (default: 64)")
    parser.add_argument("--workers", type=int, default=2, metavar="K", help="parallel processes for recording and evaluation (default: 2)")
    parser.add_argument("--seed", type=int, default=0, help="recording and training seed (default: 0)")


def _step(title: str) -> float:
    print(f"\n== {title}", flush=True)
    return time.perf_counter()


def run(args: argparse.Namespace) -> int:
    """Record, train, evaluate; print the results table."""
    from patchdata.commands.eval import parse_seeds
    from patchdata.tasks import spec

    task = spec("shape-insertion")
    trials = tuple(parse_trials(args.eval_trials, task.n_trials, task.id))
    seeds = parse_seeds(args.seeds)
    if args.episodes < 1 or args.full_demo_episodes < 0 or args.workers < 1:
        raise CliError("--episodes and --workers must be at least 1 and --full-demo-episodes at least 0")
    out = args.out or Path("runs") / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and any(out.iterdir()):
        raise CliError(f"{out} exists and is not empty; choose another --out (the demo never overwrites)")
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    if args.full_demo_episodes == 0:
        conditions = [c for c in conditions if c not in ("dmp", "imitation")]
    started = time.perf_counter()
    from tqdm import tqdm

    from recorders.config import RecorderConfig
    from recorders.record import record_session

    patch, full = out / "sessions" / "patch", out / "sessions" / "full-demo"
    t = _step(f"1/3 record: {args.episodes} patch episodes, {args.full_demo_episodes} full-demo episodes with the obstacle")
    for root, config in (
        (patch, RecorderConfig(task=task.id, episodes=args.episodes, camera_size=args.camera_size, seed=args.seed, expert=task.default_expert)),
        (
            full,
            RecorderConfig(
                task=task.id,
                episodes=args.full_demo_episodes,
                obstacle=True,
                mode="full-demo",
                camera_size=args.camera_size,
                seed=args.seed,
                expert=task.default_expert,
            ),
        ),
    ):
        if config.episodes == 0:
            continue
        bar = tqdm(total=config.episodes, unit="episode", desc=f"record {root.name}")

        def on_episode(progress, bar=bar) -> None:
            bar.update(1)
            bar.set_postfix(unexpected=progress.unexpected, demos=progress.demos, fps=f"{progress.fps:.1f}")

        try:
            progress = record_session(root, config, workers=args.workers, on_episode=on_episode)
        finally:
            bar.close()
        print(f"{root}: {progress.episodes} episodes, {progress.frames} frames, {progress.demos} demonstrations, {progress.unexpected} unexpected transitions")
    print(f"recorded in {time.perf_counter() - t:.0f} s")

    t = _step("2/3 train all (offline, from the recorded sessions only)")
    from patchdata._runtime import limit_threads
    from trainers.jobs import Jobs
    from trainers.sessions import open_sessions
    from trainers.train import train_all

    limit_threads(2)
    refs = open_sessions([patch])
    full_refs = open_sessions([full]) if args.full_demo_episodes else []
    models, timings = train_all(refs, full_refs, Jobs().with_seed(args.seed), out / "models", paper_skill="hybrid-paper" in conditions)
    print(f"trained {models} in {time.perf_counter() - t:.0f} s ({', '.join(f'{k} {v["wall_s"]:.0f} s' for k, v in timings.items() if k != 'total')})")

    t = _step(f"3/3 evaluate {', '.join(conditions)} on trials {','.join(map(str, trials))}, seeds {','.join(map(str, seeds))}")
    from eval.protocol import EvalConfig, cells_for, collect, run_cells, work_items
    from eval.report import results_table, write_results

    cells = cells_for(task.id, False, conditions)
    config = EvalConfig(trials=trials, seeds=seeds, models=str(models), camera_size=args.camera_size)
    bar = tqdm(total=len(work_items(out / "eval", cells, config)), unit="episode", desc="eval")
    try:
        run_cells(
            out / "eval", cells, config, workers=args.workers, on_episode=lambda s: (bar.update(1), bar.set_postfix(last=f"{s['condition']}:{s['outcome']}"))
        )
    finally:
        bar.close()
    rows = collect(out / "eval", cells, config)
    write_results(out / "eval", rows, config.to_dict())
    print(f"evaluated in {time.perf_counter() - t:.0f} s\n")
    print(results_table(rows))
    from eval.metrics import wilson

    n = len(trials) * len(seeds)
    lo, hi = wilson(n // 2, n)
    print(
        f"\n{n} episodes a cell: a 95 % interval is about {100 * (hi - lo) / 2:.0f} points either side of a rate near 50 % "
        f"({n // 2}/{n} is {100 * lo:.0f}-{100 * hi:.0f} %); cells whose intervals overlap are not told apart by this run."
    )
    print(
        f"\ndemo finished in {(time.perf_counter() - started) / 60:.1f} min: {out}/eval/results.md; inspect an episode with "
        f"`patchdata view {out / 'eval' / rows[0]['key']} --save runs/episode.rrd`"
    )
    return 0
