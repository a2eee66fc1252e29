"""Evaluate the hybrid controller (Algorithm 2) against the planner, DMP and imitation baselines.

Every condition runs the same (trial, seed) pairs -- the same start, the same perception
error, the same plan where a planner plans -- so the comparison is paired; the conditions
(eval/conditions.py) are listed below. Evaluation seed s resets each trial with seed
1000000 + s, never a recorded training episode's.

Every evaluated episode is recorded as a session in the recorder's format under
OUT/<task>[-obstacle]/<condition>/ (`patchdata view` shows it with the plan, the predicted
failure and the hand-over marked); an interrupted evaluation resumes with exactly the
missing episodes when run again with the same options. OUT gets results.md (ours beside
the paper's real-robot counts, with 95 % Wilson intervals), results.csv, results.json and
plots/. Only what a controller reads is rendered (the planner and the DMP need no camera;
the skill reads one camera while it acts); --images logs every camera.

--protocol paper runs the paper's whole set: every condition on the 21 shape-insertion
trials with and without the obstacle, the hybrid trained on 1 / 5 / 10 / 20 demonstrations,
and the planner on the 10 door trials.

Examples:
    patchdata eval --models models/demo --conditions planner,hybrid --trials 0-6 --out runs/demo
    patchdata eval --models models/demo --obstacle --conditions planner,hybrid,dmp --seeds 0-4 --out runs/obstacle
    patchdata eval --models models/patch-21 --protocol paper --workers 2 --out runs/paper
    patchdata eval --models models/patch-21 --protocol paper --ray HEAD:6379 --out runs/paper

--ray runs the episodes on Ray actors (each keeps its simulators and loaded models for many
episodes): with no address on a new local Ray instance (or the cluster RAY_ADDRESS names),
with one on that cluster; the episode files stream back to this process, and the model
bundle is sent to nodes that do not see --models. --workers K then sets the number of
actors (default: one per CPU of the cluster). A worker lost mid-episode costs that episode
only: it runs again on a new actor, and a line says so. docs/scaling.md has the cluster set-up.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import time
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import add_parallel_arguments, add_task_argument, check_obstacle, connect_ray, parse_trials, resolve_task


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata eval``; the conditions are listed from their registry."""
    from eval.conditions import condition_names, describe_conditions
    from eval.evaluator import EvalConfig

    parser.epilog = f"conditions (--conditions):\n{describe_conditions()}"
    add_task_argument(parser)
    parser.add_argument(
        "--models", type=Path, default=None, metavar="DIR", help="bundle written by `patchdata train all` (needed by every condition but planner)"
    )
    parser.add_argument("--obstacle", action="store_true", help="place the obstacle (shape-insertion)")
    parser.add_argument("--conditions", default="planner,hybrid", help=f"comma-separated: {', '.join(condition_names())} (default: planner,hybrid)")
    parser.add_argument("--trials", default="all", help="'all' (default), an index, a list 0,3,7 or a range 0-6")
    parser.add_argument("--seeds", default="0", help="evaluation seeds: a number, a list 0,1,2 or a range 0-4 (default: 0)")
    parser.add_argument(
        "--protocol", choices=("paper",), default=None, help="run the paper's whole protocol (see above); --task/--obstacle/--trials are then fixed"
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory (resumed when it holds the same evaluation)")
    add_parallel_arguments(parser)
    parser.add_argument("--images", action="store_true", help="log every camera with every frame (slower; default: only what controllers read)")
    defaults = EvalConfig()
    parser.add_argument(
        "--camera-size", type=int, default=defaults.camera_size, metavar="PX", help=f"camera height and width (default: {defaults.camera_size})"
    )
    parser.add_argument(
        "--max-steps", type=int, default=defaults.max_steps, metavar="N", help=f"step budget of the skill, DMP or policy (default: {defaults.max_steps})"
    )


def parse_seeds(text: str) -> tuple[int, ...]:
    """``N``, ``A,B`` or ``A-B`` -> seeds, or a CliError."""
    try:
        out: list[int] = []
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                lo, hi = (int(v) for v in part.split("-", 1))
                if lo > hi:
                    raise CliError(f"invalid seed range {part!r}: it runs backwards; write e.g. {hi}-{lo}")
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise CliError(f"invalid seeds {text!r}; use a number, a list like 0,1,2 or a range like 0-4") from None
    if any(s < 0 for s in out):
        raise CliError(f"invalid seeds {text!r}: seeds are non-negative")
    return tuple(dict.fromkeys(out))


def build_cells(args: argparse.Namespace):
    """The cells and the EvalConfig the options ask for, or a CliError."""
    from eval.conditions import ConditionError, condition_names, parse_condition
    from eval.protocol import EvalConfig, cells_for, paper_cells

    names = [n.strip() for n in args.conditions.split(",") if n.strip()]
    try:
        for name in names:
            parse_condition(name)
    except ConditionError as exc:
        raise CliError(str(exc)) from None
    if not names:
        raise CliError(f"--conditions is empty; name at least one of {', '.join(condition_names())}")
    seeds = parse_seeds(args.seeds)
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers} is invalid; use 1 or more")
    if not 16 <= args.camera_size <= 512:
        raise CliError(f"--camera-size {args.camera_size} out of range; use 16..512 pixels")
    if args.protocol == "paper":
        cells = paper_cells(names)
        trials = None
    else:
        spec = resolve_task(args.task)
        check_obstacle(spec, args.obstacle)
        trials = tuple(parse_trials(args.trials, spec.n_trials, spec.id))
        cells = cells_for(spec.id, args.obstacle, names)
    config = EvalConfig(
        trials=trials, seeds=seeds, models=str(args.models) if args.models else None, images=args.images, camera_size=args.camera_size, max_steps=args.max_steps
    )
    return cells, config


def check_models(cells, config) -> None:
    """Every learned condition finds its models, or a CliError naming what is missing."""
    from eval.conditions import ConditionError

    needing = sorted({c.condition.name for c in cells if c.condition.needs_models})
    if needing and config.models is None:
        raise CliError(f"conditions {', '.join(needing)} need trained models: pass --models DIR (a bundle written by `patchdata train all`)")
    try:
        for cell in cells:
            if cell.condition.needs_models:
                cell.condition.check_models(Path(config.models), cell.task, camera_size=config.camera_size)
    except ConditionError as exc:
        raise CliError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """Run the evaluation with a progress bar, then write and print the results."""
    cells, config = build_cells(args)
    check_models(cells, config)
    from eval.protocol import write_config

    with contextlib.ExitStack() as stack:
        ray_options = connect_ray(stack, args.ray)  # a cluster that cannot be reached: nothing written yet
        try:
            write_config(args.out, cells, config)
        except ValueError as exc:
            raise CliError(str(exc)) from None
        return _evaluate(args, cells, config, ray_options)


def _evaluate(args: argparse.Namespace, cells, config, ray_options) -> int:
    """The evaluation itself, once --out is checked (and Ray connected, with --ray)."""
    from tqdm import tqdm

    from eval.protocol import collect, run_cells, work_items
    from eval.report import results_table, write_results
    from recorders.ray_pool import RayJobFailed, describe_loss

    todo = len(work_items(args.out, cells, config))
    bar = tqdm(total=todo, unit="episode", desc="eval")
    counts = {"success": 0, "episodes": 0}
    start = time.perf_counter()

    def on_episode(summary: dict) -> None:
        counts["episodes"] += 1
        counts["success"] += summary["outcome"] == "success"
        minutes = (time.perf_counter() - start) / 60
        bar.update(1)
        bar.set_postfix(
            last=f"{summary['condition']}:{summary['outcome']}",
            success=f"{counts['success']}/{counts['episodes']}",
            per_min=f"{counts['episodes'] / max(minutes, 1e-9):.1f}",
        )

    def on_ray_event(event: dict) -> None:
        if event["event"] == "lost":
            bar.write(describe_loss(event))

    if ray_options is not None:
        ray_options = dataclasses.replace(ray_options, on_event=on_ray_event)
    workers = args.workers if args.workers is not None else (0 if ray_options is not None else 1)
    try:
        run_cells(args.out, cells, config, workers=workers, on_episode=on_episode, ray=ray_options)
    except RayJobFailed as exc:
        bar.close()
        print(f"{exc}; the finished episodes are kept: run the same command again to resume", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted: finished episodes are kept in {args.out}; run the same command again to resume")
        return 130
    finally:
        bar.close()
    rows = collect(args.out, cells, config)
    paths = write_results(args.out, rows, config.to_dict())
    print(results_table(rows))
    print(f"{counts['episodes']} episodes in {time.perf_counter() - start:.0f} s; wrote {', '.join(str(p) for p in paths[:3])} and {len(paths) - 3} plot(s)")
    print(
        f"inspect an episode: patchdata view {args.out / rows[0]['key']} --episode {rows[0]['episodes'][0]['episode'] if rows[0]['episodes'] else 0} --save runs/episode.rrd"
    )
    return 0
