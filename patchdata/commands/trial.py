"""Run the open-loop insertion probe on shape-insertion trials and report outcomes.

The probe grasps the knob where the piece is believed to be, carries it above the slot,
lowers and releases it, with no feedback. With --poses perceived (the default) it uses
the perceived poses, the planner's view; with --poses true, the true ones. This is the
failure that patchdata exists to patch (see docs/tasks.md). Tasks name their probe in the
registry; shape-insertion has one.

Example:
    patchdata trial --trials 0 --out runs/trial
    patchdata trial --trials all --poses true
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import add_task_argument, check_obstacle, parse_trials, resolve_task


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata trial``."""
    add_task_argument(parser)
    parser.add_argument("--trials", default="0", help="'all', an index, a list 0,3,7 or a range 0-6 (default: 0)")
    parser.add_argument("--obstacle", action="store_true", help="place the obstacle")
    parser.add_argument("--poses", default="perceived", choices=("perceived", "true"), help="poses the probe plans with (default: perceived)")
    parser.add_argument("--seed", type=int, default=0, help="seed of start jitter and perception error (default: 0)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="write results.json and before/after images of each trial here")


def run(args: argparse.Namespace) -> int:
    """Run the probe over the selected trials with a progress bar, then print the table."""
    spec = resolve_task(args.task)
    if spec.probe is None:
        from patchdata.tasks import registered

        with_probe = ", ".join(s.id for s in registered() if s.probe is not None)
        raise CliError(f"{spec.id} has no open-loop probe; tasks with one: {with_probe}")
    check_obstacle(spec, args.obstacle)
    trials = parse_trials(args.trials, spec.n_trials, spec.id)
    from PIL import Image
    from tqdm import tqdm

    from patchdata.tasks import load_entry_point, make_task

    task = make_task(spec.id, obstacle=args.obstacle)
    rows = []
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    frames = 0
    bar = tqdm(trials, unit="trial", desc=f"probe ({args.poses} poses)")
    try:
        for index in bar:
            task.reset(trial=index, seed=args.seed)
            if args.out is not None:
                Image.fromarray(task.render("angled")).save(args.out / f"trial{index:02d}_start.png")
            result = load_entry_point(spec.probe)(task, poses=args.poses)
            frames += result.steps
            bar.set_postfix(steps_per_s=f"{frames / (time.perf_counter() - start):.0f}", last=result.outcome.outcome)
            if args.out is not None:
                Image.fromarray(task.render("angled")).save(args.out / f"trial{index:02d}_end.png")
            t = task.trials[index]
            rows.append(
                {
                    "trial": index,
                    "shape": t.shape,
                    "start_cell": t.start_cell,
                    "outcome": result.outcome.outcome,
                    "reason": result.outcome.reason,
                    "steps": result.steps,
                    **result.outcome.details,
                }
            )
    finally:
        task.close()
    print(f"{'trial':>5}  {'shape':<9} {'start':<9} {'outcome':<8} {'reason':<16} {'in slot':>7} {'tilt':>6} {'offset':>7}")
    for r in rows:
        print(
            f"{r['trial']:>5}  {r['shape']:<9} {r['start_cell']:<9} {r['outcome']:<8} {r['reason']:<16} {r['fraction_in_slot']:>7.2f} {r['tilt_deg']:>5.1f}° {r['offset_from_slot_m'] * 1000:>5.1f}mm"
        )
    totals = {k: sum(r["outcome"] == k for r in rows) for k in ("success", "partial", "failure")}
    print(
        f"totals over {len(rows)} trials ({args.poses} poses{', obstacle' if args.obstacle else ''}): "
        f"success {totals['success']}, partial {totals['partial']}, failure {totals['failure']}"
    )
    if args.out is not None:
        payload = {"task": spec.id, "poses": args.poses, "obstacle": args.obstacle, "seed": args.seed, "trials": rows, "totals": totals}
        (args.out / "results.json").write_text(json.dumps(payload, indent=2))
        print(f"wrote {args.out / 'results.json'} and the start/end images")
    return 0
