"""The data-centric loop as one command: train, evaluate, suggest or correct, record, repeat.

Each strategy draws one line of hybrid success against the number of expert demonstrations,
every point evaluated on the same (trial, seed) pairs (default: the paper's 21 trials, two
evaluation seeds). All lines start from one bundle, trained on the first N0 demonstrations
of --session (a patch session: the paper's collection, the expert demonstrating wherever the
planner failed, in trial order). Then, for each later total in --demos:

  random       the first N demonstrations of --session (the paper's collection)
  suggest      `patchdata suggest` with the last bundle and its evaluation picks the (trial,
               seed) pairs for the missing demonstrations; they are recorded (patch mode) and
               join the training data
  corrections  the first N demonstrations of --session plus a corrections session (DAgger:
               the last bundle's hybrid drives, the observation-only demonstrator labels
               every state its skill visits) on the trials the last evaluation missed

Every round trains `train all --demos N` without the baselines and evaluates the `hybrid`
condition. OUT/improve.md has a row per round (demonstrations, corrections, success with its
95 % interval, partial, failure, the paper's count, wall and CPU seconds), OUT/improve.png
the lines with the paper's 7 / 15 / 16 / 19 of 21; OUT/round-0 and OUT/<strategy>/round-K
hold each round's plan, session, bundle and evaluation. Run again with the same options to
resume; add a strategy to an existing OUT to draw its line beside the others.

Examples:
    patchdata improve --session datasets/patch-24 --out runs/improve
    patchdata improve --session datasets/patch-24 --strategy random,suggest,corrections --demos 1,5,10 --out runs/improve
    patchdata improve --session datasets/patch-24 --strategy suggest --demos 1,3 --eval-trials 0-6 --seeds 0 --out runs/improve-small
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import parse_trials


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata improve``."""
    parser.add_argument(
        "--session", type=Path, required=True, metavar="DIR", help="the base patch session (its demonstrations in order are the paper's collection)"
    )
    parser.add_argument(
        "--strategy", default="suggest", metavar="S[,S...]", help="random, suggest, corrections, comma-separated: one line each (default: suggest)"
    )
    parser.add_argument("--demos", default="1,5,10", metavar="N,N,...", help="demonstration totals of the rounds, increasing (default: 1,5,10)")
    parser.add_argument("--corrections", type=int, default=7, metavar="K", help="corrections episodes per corrections round (default: 7)")
    parser.add_argument("--eval-trials", default="all", metavar="TRIALS", help="evaluated trials: all, 3, 0,3,7 or 0-6 (default: all)")
    parser.add_argument("--seeds", default="0-1", help="evaluation seeds (default: 0-1)")
    parser.add_argument("--camera-size", type=int, default=64, metavar="PX", help="camera height and width of recording and evaluation (default: 64)")
    parser.add_argument("--workers", type=int, default=2, metavar="K", help="parallel processes for recording and evaluation (default: 2)")
    parser.add_argument("--seed", type=int, default=0, help="training seed and suggest's candidate seed (default: 0)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (resumed when it holds the same loop)")


def run(args: argparse.Namespace) -> int:
    """Run the lines, printing a line per step and a progress bar per recording or evaluation."""
    from patchdata.commands.eval import parse_seeds

    try:
        demos = tuple(int(d) for d in args.demos.split(",") if d.strip())
    except ValueError:
        raise CliError(f"--demos {args.demos!r} is invalid; give increasing totals such as 1,5,10") from None
    if not (args.session / "manifest.json").exists():
        raise CliError(f"{args.session} is not a recorded session (no manifest.json); record one with `patchdata record --out {args.session}`")
    from eval.corrections import CorrectionsError
    from eval.improve import ImproveConfig, ImproveError, improve
    from eval.suggest_inputs import SuggestError
    from patchdata.dataset.errors import SessionError
    from trainers.sessions import DataError, open_sessions

    try:
        ref = open_sessions([args.session])[0]
    except (SessionError, DataError) as exc:
        raise CliError(str(exc)) from None
    if ref.mode != "patch":
        raise CliError(f"{args.session} is a {ref.mode} session; the loop starts from a patch session (`patchdata record --mode patch`)")
    if ref.obstacle:
        raise CliError(f"{args.session} was recorded with the obstacle; the loop evaluates the paper's sweep setting, without it")
    from patchdata.tasks import spec

    n_trials = spec(ref.task).n_trials
    try:
        config = ImproveConfig(
            strategies=tuple(s.strip() for s in args.strategy.split(",") if s.strip()),
            demos=demos,
            corrections=args.corrections,
            eval_trials=tuple(parse_trials(args.eval_trials, n_trials, ref.task)),
            eval_seeds=tuple(parse_seeds(args.seeds)),
            camera_size=args.camera_size,
            seed=args.seed,
            workers=args.workers,
            task=ref.task,
        )
    except ImproveError as exc:
        raise CliError(str(exc)) from None
    if ref.camera_size != config.camera_size:
        raise CliError(f"{args.session} was recorded at {ref.camera_size} px and --camera-size is {config.camera_size}; pass --camera-size {ref.camera_size}")
    held = len(ref.demo_episodes)
    if held < demos[0]:
        raise CliError(f"{args.session} holds {held} demonstrations, fewer than the start's {demos[0]}; lower --demos or record more episodes")
    from tqdm import tqdm

    bar: list = []

    def on_episode(item) -> None:
        if not bar:
            bar.append(tqdm(unit="episode", desc="episodes"))
        bar[0].update(1)

    def log(line: str) -> None:
        if bar:
            bar.pop().close()
        print(line, flush=True)

    try:
        rows = improve(args.session, args.out, config, log=log, on_episode=on_episode)
    except (ImproveError, DataError, SessionError, SuggestError, CorrectionsError) as exc:
        raise CliError(str(exc)) from None
    finally:
        if bar:
            bar.pop().close()
    print()
    print((args.out / "improve.md").read_text())
    print(f"rows in {args.out / 'improve.md'}, the plot in {args.out / 'improve.png'}")
    best = max(rows, key=lambda r: (r.success, -r.demos))
    print(f"best: {best.strategy} with {best.demos} demonstrations, {best.success}/{best.episodes}")
    return 0
