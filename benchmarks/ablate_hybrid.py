"""The hybrid's levers one at a time, on the same paired trials: the bundle's hybrid (Algorithm 2
with the observation skill) as evaluated, then with one thing switched back or replaced.

Every variant runs the same (trial, evaluation seed) pairs as ``patchdata eval`` (reset seed
1000000 + seed: the same start, perception error and plan), so the differences are paired.
Variants (``--variants``, comma-separated; default all):

    default         the bundle as ``patchdata eval --conditions hybrid`` runs it
    paper-skill     the paper's skill formulation (VAE z + pose -> forest; the bundle's skill_paper)
    no-support      the initiation set sampled as the paper's Gaussian, without its support
                    (samples anywhere in N(mean, Sigma), not only within 15 mm of a demonstrated start)
    no-close-range  no close-range reading from the hand camera: the skill sees the overhead
                    camera's estimate (about 1 cm) all the way in, as it did before this round
    exact-perception the oracle: every perceived pose exact (what the skill could do with perfect
                    information; not deployable)
    expert-observed the demonstrator in the skill's place (scripted, reads what the skill reads)
    expert-raster   the same demonstrator searching by feel instead of sliding: strokes 1.5 mm
                    apart over +-4 mm around the held piece's perceived centre (:data:`RASTER`;
                    not in the default set)
    expert-spiral   the same demonstrator sliding in and then spiralling inwards around the
                    perceived slot (``SearchConfig(strategy="spiral")``; not in the default set).
                    Since stop 26 the spiral is the demonstrator's default, so expert-observed
                    runs it too; stop 25's straight slide is ``--variants expert-observed
                    --demonstrator strategy=slide --demonstrator seated_drop_m=0.010``

Prints a line per episode, then the table (success / partial / failure, successes gained or lost
against ``default`` on the same trials) with wall and CPU seconds:

    uv run python benchmarks/ablate_hybrid.py --models runs/models-final --trials 0-20 --workers 2
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
from collections import Counter
from pathlib import Path

from patchdata._runtime import limit_threads, prepare

prepare()

VARIANTS = ("default", "paper-skill", "no-support", "no-close-range", "exact-perception", "expert-observed")
"""The default set."""
EXTRA_VARIANTS = ("expert-raster", "expert-spiral")
"""Chosen by name only."""


def _task(variant: str, camera_size: int, obstacle: bool):
    from dataclasses import replace

    from patchdata.perception import ErrorModel, PerceptionConfig
    from patchdata.tasks import make

    perception = PerceptionConfig()
    if variant == "no-close-range":
        perception = replace(perception, close=replace(perception.close, enabled=False))
    elif variant == "exact-perception":
        exact = ErrorModel(0.0, 0.0, 0.0)
        perception = replace(
            perception, slot=exact, piece=exact, obstacle=exact, handle=exact, jitter_std_m=0.0, close=replace(perception.close, enabled=False)
        )
    return make("shape-insertion", camera_height=camera_size, camera_width=camera_size, obstacle=obstacle, perception=perception)


class _Gaussian:
    """The bundle's initiation set sampled as the paper's Gaussian (no support)."""

    def __init__(self, initiation) -> None:
        self.initiation = initiation

    def sample(self, n, rng):
        return self.initiation.sample(n, rng)


RASTER = {"strategy": "raster", "half_box_m": 0.004, "lane_spacing_m": 0.0015, "raster_on_piece": True}
"""``expert-raster``: the demonstrator searching a +-4 mm box around the close-range reading by feel."""


def _models(variant: str, bundle: Path, search: dict | None = None):
    from eval.learned import HybridModels

    if variant == "paper-skill":
        return HybridModels.load(bundle, skill_part="skill_paper")
    if variant in ("expert-observed", "expert-raster", "expert-spiral"):
        from patchdata.experts.observed import SearchConfig

        models = HybridModels.load(bundle, expert="observed")
        base = RASTER if variant == "expert-raster" else {"strategy": "spiral"} if variant == "expert-spiral" else {}
        models.expert_search = SearchConfig(**{**base, **(search or {})})
        return models
    models = HybridModels.load(bundle)
    if variant == "no-support":
        models.initiation = _Gaussian(models.initiation)
    return models


def _run(index: int, job: tuple[str, list[int], int, str, int, bool, dict], queue) -> None:
    """Run one job's trials in this (spawned) process; a line per episode on ``queue``."""
    variant, trials, seed, bundle, camera_size, obstacle, search = job
    limit_threads(1)
    from eval.conditions import parse_condition
    from eval.protocol import EVAL_SEED_BASE
    from patchdata.anomaly import AnomalyDetector
    from patchdata.episode import run_episode
    from patchdata.rollout import Rollout

    task, models = _task(variant, camera_size, obstacle), _models(variant, Path(bundle), search)
    condition = parse_condition("hybrid")
    for trial in trials:
        t0, c0 = time.perf_counter(), time.process_time()
        hooks = condition.episode_hooks(task, models, EVAL_SEED_BASE + seed, trial)
        result = run_episode(Rollout(task, AnomalyDetector(), cameras=()), trial, EVAL_SEED_BASE + seed, **hooks.run_kwargs())
        queue.put((index, variant, trial, result.outcome.outcome, result.outcome.reason, time.perf_counter() - t0, time.process_time() - c0))
    queue.put((index, variant, None, None, None, 0.0, 0.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", type=Path, required=True, help="a `patchdata train all` bundle (with skill_paper for paper-skill)")
    parser.add_argument("--trials", default="0-20")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (reset seed 1000000 + seed)")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--obstacle", action="store_true")
    parser.add_argument("--camera-size", type=int, default=64)
    parser.add_argument("--workers", type=int, default=2, help="processes (one simulator and one thread each)")
    parser.add_argument(
        "--demonstrator",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a SearchConfig setting for the expert-* variants (repeatable), as `patchdata record --demonstrator`, e.g. spiral_arc_m=0.0005",
    )
    args = parser.parse_args()
    from patchdata.experts.observed import parse_search_settings

    try:
        search = parse_search_settings(args.demonstrator)
    except ValueError as err:
        parser.error(f"--demonstrator {err}")
    from patchdata.commands.common import parse_trials

    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS + EXTRA_VARIANTS]
    if unknown:
        parser.error(f"unknown variant(s) {', '.join(unknown)}; choose from {', '.join(VARIANTS + EXTRA_VARIANTS)}")
    if args.workers < 1:
        parser.error(f"--workers {args.workers} is invalid; use 1 or more")
    if not (args.models / "failure_map").is_dir():
        parser.error(f"{args.models} is not a `patchdata train all` bundle (no failure_map/)")
    trials = parse_trials(args.trials, 21, "shape-insertion-v0")
    # one job per (variant, slice of the trials), spread over the workers
    slices = max(1, args.workers // len(variants)) if len(variants) < args.workers else 1
    jobs = [(v, trials[i::slices], args.seed, str(args.models), args.camera_size, args.obstacle, search) for v in variants for i in range(slices)]
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    outcomes: dict[str, dict[int, str]] = {v: {} for v in variants}
    cpu = Counter()
    started = time.perf_counter()
    pending, running = list(enumerate(jobs)), {}
    total = len(variants) * len(trials)
    while pending or running:
        while pending and len(running) < args.workers:
            index, job = pending.pop(0)
            running[index] = ctx.Process(target=_run, args=(index, job, queue))
            running[index].start()
        index, variant, trial, outcome, reason, wall, cpu_s = queue.get()
        if trial is None:  # that job is done
            running.pop(index).join()
            continue
        outcomes[variant][trial] = outcome
        cpu[variant] += cpu_s
        n = sum(len(o) for o in outcomes.values())
        elapsed = time.perf_counter() - started
        print(
            f"[{n}/{total}, {elapsed:.0f} s, ~{elapsed / n * (total - n):.0f} s left] {variant:<16} trial {trial:2d}: {outcome} "
            f"({reason}; {wall:.1f} s wall, {cpu_s:.1f} CPU s)",
            flush=True,
        )
    wall = time.perf_counter() - started
    base = outcomes.get("default", {})
    print(
        f"\n{len(trials)} trials, evaluation seed {args.seed}{', obstacle' if args.obstacle else ''}; {wall:.0f} s wall, "
        f"{sum(cpu.values()):.0f} CPU s in the workers ({os.cpu_count()} CPUs)"
    )
    print("| variant | success | partial | failure | vs default: gained / lost | CPU s an episode |")
    print("|---|---|---|---|---|---|")
    for v in variants:
        counts = Counter(outcomes[v].values())
        if base and v != "default":
            gained = sum(outcomes[v][t] == "success" and base.get(t) != "success" for t in trials)
            lost = sum(outcomes[v][t] != "success" and base.get(t) == "success" for t in trials)
            paired = f"+{gained} / -{lost}"
        else:
            paired = "-"
        print(f"| {v} | {counts['success']}/{len(trials)} | {counts['partial']} | {counts['failure']} | {paired} | {cpu[v] / max(len(trials), 1):.1f} |")


if __name__ == "__main__":
    main()
