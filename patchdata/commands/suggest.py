"""Suggest where the next expert demonstrations should be recorded, as a plan `record --plan` follows.

Candidates are (trial, reset seed) pairs not yet in the sessions: every trial (--trials) with
--seeds-per-trial new reset seeds (chosen by --seed). For each, the task is reset and planned
(about 0.5 s; no episode runs) and scored from what the bundle already knows:

    score = u + p x (c + e)

  u  the failure map's predictive uncertainty over the plan's states the episode would label
     (up to the expected hand-over): their mean std as a fraction of the map's prior std
  p  the largest predicted failure probability along the plan (1 without a plan): the chance
     that recording the pair yields a demonstration at all (patch mode)
  c  how far the hand-over state (where the map expects the plan to fail) lies beyond the
     initiation set's demonstrated starts: 0 within its support radius r, 1 from 2r on
  e  the hybrid's failure rate on that trial in --eval DIR (failure 1, partial 0.5; 0 without)

Picks are greedy with diversity: no trial twice before every trial with a positive score is
picked once. One line per pick says why, with the numbers; docs/data-centric.md explains the
rule. The bundle must have been trained on exactly the given sessions (their fingerprints in
its config.json; `patchdata models info BUNDLE` lists them).

Examples:
    patchdata suggest --models models/patch-21 --session datasets/patch-21 --budget 5 --out runs/next.json
    patchdata suggest --models models/patch-21 --session datasets/patch-21 --eval runs/eval --budget 3 --out runs/next.json
    patchdata record --plan runs/next.json --out datasets/suggested-5      # record exactly those pairs
    patchdata train all --session datasets/patch-21 --session datasets/suggested-5 --out models/patch-26

--out is never overwritten without --force. Without --out the picks are printed only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata suggest``."""
    parser.add_argument("--models", type=Path, required=True, metavar="BUNDLE", help="a `patchdata train all` bundle")
    parser.add_argument(
        "--session",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="a session the bundle was trained on (repeat for each: every one of them is needed)",
    )
    parser.add_argument("--budget", type=int, default=5, metavar="N", help="how many (trial, seed) pairs to suggest (default: 5)")
    parser.add_argument("--seed", type=int, default=0, help="chooses the candidate reset seeds; the same seed gives the same plan (default: 0)")
    parser.add_argument("--trials", default="all", help="candidate trials: all, 3, 0,3,7 or 0-6 (default: all)")
    parser.add_argument("--seeds-per-trial", type=int, default=2, metavar="K", help="candidate reset seeds per trial; each costs one plan, ~0.5 s (default: 2)")
    parser.add_argument(
        "--eval", type=Path, default=None, metavar="DIR", help="an evaluation of this bundle (`patchdata eval --out DIR`): its hybrid failures count"
    )
    parser.add_argument("--out", type=Path, default=None, metavar="PLAN.json", help="write the plan here, for `patchdata record --plan PLAN.json`")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Score the candidates, print the picks with their reasons, write the plan."""
    if args.budget < 1:
        raise CliError(f"--budget {args.budget} is invalid; suggest at least 1 pair")
    if args.seeds_per_trial < 1:
        raise CliError(f"--seeds-per-trial {args.seeds_per_trial} is invalid; use 1 or more")
    if not args.session:
        raise CliError("no session given; pass --session DIR, the session the bundle was trained on (`patchdata models info BUNDLE` lists it)")
    if args.out is not None and args.out.exists() and not args.force:
        raise CliError(f"{args.out} exists already; pass --force to overwrite it or choose another --out")
    if args.out is not None and args.out.is_dir():
        raise CliError(f"{args.out} is a directory; --out names the plan file, e.g. {args.out / 'plan.json'}")
    from eval.suggest import SuggestConfig, suggest
    from eval.suggest_inputs import SuggestError, load_scoring_models, open_inputs
    from patchdata.commands.common import parse_trials, resolve_task

    try:
        inputs = open_inputs(args.models, args.session, args.eval)
        task_spec = resolve_task(inputs.task)
        trials = parse_trials(args.trials, task_spec.n_trials, task_spec.id)
        models = load_scoring_models(inputs.bundle)
    except SuggestError as exc:
        raise CliError(str(exc)) from None
    config = SuggestConfig(budget=args.budget, seed=args.seed, trials=tuple(trials), seeds_per_trial=args.seeds_per_trial)  # checked above
    from tqdm import tqdm

    n = len(trials) * config.seeds_per_trial
    bar = tqdm(total=n, unit="candidate", desc=f"plan and score {task_spec.id}", disable=args.quiet)

    def on_candidate(c) -> None:
        bar.update(1)
        bar.set_postfix(trial=c.trial, score=f"{c.score:.2f}")

    try:
        result = suggest(inputs, config, models=models, on_candidate=on_candidate)
    except SuggestError as exc:
        raise CliError(str(exc)) from None
    finally:
        bar.close()
    positive = sum(c.score > 0 for c in result.candidates)
    print(
        f"{len(result.candidates)} candidates ({len(trials)} trials x {config.seeds_per_trial} new seeds), {positive} with a positive score; "
        f"score = uncertainty + p_fail x (coverage + eval)"
    )
    for i, c in enumerate(result.picks, 1):
        print(f"{i:>2}. {c.why()}")
    if len(result.picks) < config.budget:
        print(f"only {len(result.picks)} of --budget {config.budget} picked: no other candidate scores above 0 (try more --seeds-per-trial or another --seed)")
    if not result.picks:
        return 1
    if args.out is None:
        print("nothing written: pass --out PLAN.json to write the plan for `patchdata record --plan`")
        return 0
    from recorders.plan_file import write_plan

    write_plan(args.out, result.recording_plan(inputs))
    obstacle = " --obstacle" if inputs.obstacle else ""
    task = "" if task_spec.id.startswith("shape-insertion") else f" --task {task_spec.id}"
    print(f"wrote {args.out}: record it with `patchdata record --plan {args.out}{task}{obstacle} --out DIR`")
    return 0
