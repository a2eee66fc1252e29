"""Run the pure-planner baseline: plan on the approximate model, execute, detect, judge.

For every trial the planner builds its model from the perceived poses only, plans (grasp
choice, bidirectional RRT, straight or SE(3) segments), and the plan runs on the true
simulation waypoint by waypoint while the anomaly detector labels every transition. The
table gives per trial the outcome, its reason, the number of unexpected transitions and the
planning time, then the totals. A trial without a plan counts as a failure (reason
``no_plan``) and the run goes on; the command fails only when no selected trial has a plan.

The wrist column is the external force at the wrist (hand load removed) over the executed
control steps: median, 95th percentile and maximum, in newtons; the JSON has it per trial
under ``force``. The detector's bound follows from --p (the paper's 0.98: 2.33 sigma) unless --z is given
(the authors' code: 1.96).

Example:
    patchdata plan --task shape-insertion --trials all --out runs/plan/results.json
    patchdata plan --task shape-insertion --obstacle --trials 0,3,7 --seed 1
    patchdata plan --task door-opening
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import add_task_argument, check_obstacle, parse_trials, resolve_task


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def _probability(text: str) -> float:
    value = _positive(text)
    if value >= 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {value}")
    return value


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata plan``."""
    add_task_argument(parser)
    parser.add_argument("--trials", default="all", help="'all' (default), an index, a list 0,3,7 or a range 0-6")
    parser.add_argument("--obstacle", action="store_true", help="place the obstacle (shape-insertion)")
    parser.add_argument("--seed", type=int, default=0, help="seed of start jitter and perception error (default: 0)")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE", help="write the results as JSON (a 'trials' list and 'totals')")
    parser.add_argument("--p", type=_probability, default=0.98, help="confidence of the detector's region (default: 0.98, the paper's)")
    parser.add_argument("--z", type=_positive, default=None, help="bound in sigmas instead of --p (the authors' code used 1.96)")
    parser.add_argument("--k0", type=_positive, default=0.35, help="k_0 for position and rotation (default: 0.35)")
    parser.add_argument("--no-transitions", action="store_true", help="leave the per-transition log out of --out")


def run(args: argparse.Namespace) -> int:
    """Run the baseline over the selected trials with a progress bar, then print the table."""
    spec = resolve_task(args.task)
    if spec.planner is None:
        from patchdata.tasks import registered

        raise CliError(f"{spec.id} has no planner; tasks with one: {', '.join(s.id for s in registered() if s.planner)}")
    check_obstacle(spec, args.obstacle)
    trials = parse_trials(args.trials, spec.n_trials, spec.id)
    if args.out is not None and args.out.exists() and args.out.is_dir():
        raise CliError(f"--out {args.out} is a directory; give a file name such as {args.out / 'results.json'}")
    from tqdm import tqdm

    from eval.planner_baseline import BaselineConfig, payload, run_baseline, totals
    from patchdata.anomaly import TransitionModel
    from patchdata.tasks import make_task

    model = TransitionModel(k0_pos=args.k0, k0_rot=args.k0, p=args.p, z=args.z)
    config = BaselineConfig(task=spec.id, obstacle=args.obstacle, seed=args.seed, trials=tuple(trials), transition_model=model)
    task = make_task(spec.id, obstacle=args.obstacle)
    bar = tqdm(total=len(trials), unit="trial", desc=f"plan {spec.name}{' +obstacle' if args.obstacle else ''}")
    start = time.perf_counter()

    def progress(result) -> None:
        bar.update(1)
        bar.set_postfix(last=result.outcome, unexpected=result.unexpected_transitions)

    try:
        results = run_baseline(config, task=task, on_trial=progress)
    finally:
        bar.close()
        task.close()
    wall = time.perf_counter() - start
    print(
        f"{'trial':>5}  {'outcome':<8} {'reason':<30} {'unexp':>5} {'first unexpected':<34} {'wrist N med/p95/max':>19} {'plan s':>7} {'exec s':>6}  description"
    )

    def newtons(force: dict) -> str:
        if not force or force.get("median_n") is None:
            return "-"
        return f"{force['median_n']:.1f}/{force['p95_n']:.1f}/{force['max_n']:.1f}"

    for r in results:
        reason = r.reason if r.planned else f"no_plan ({r.planner_reason})"
        first = "" if r.first_unexpected is None else f"#{r.first_unexpected['index']} {r.first_unexpected['phase']}: {r.first_unexpected['reason']}"
        print(
            f"{r.trial:>5}  {r.outcome:<8} {reason:<30} {r.unexpected_transitions:>5} {first[:34]:<34} {newtons(r.force):>19} {r.planning_time_s:>7.2f} {r.execution_time_s:>6.1f}  {r.description}"
        )
    t = totals(results)
    print(
        f"totals over {t['trials']} trials ({spec.id}{', obstacle' if args.obstacle else ''}, seed {args.seed}): "
        f"success {t['success']}, partial {t['partial']}, failure {t['failure']} "
        f"(no plan {t['no_plan']}, hit obstacle {t['hit_obstacle']}); "
        f"unexpected transitions {t['unexpected_transitions']} in {t['trials_with_unexpected']} trials; "
        f"detector bound {model.bound_z:.2f} sigma; {wall:.0f} s"
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(payload(config, results, with_transitions=not args.no_transitions), indent=1))
        print(f"wrote {args.out}")
    if results and not any(r.planned for r in results):
        first = results[0]
        raise CliError(f"no selected trial has a plan (trial {first.trial}: {first.planner_reason}: {first.message})")
    return 0
