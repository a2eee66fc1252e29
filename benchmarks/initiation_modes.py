"""Does the skill insert when it starts where the demonstrations started? The hybrid on a few
trials with the bundle's Gaussian initiation set, then with one Gaussian per side of the slot
the demonstrations started from (the same estimator, refitted on each side's start states); prints the outcomes of both and the ratio of successes.

The demonstrations of a patch session start on two sides of the slot (docs/evaluation.md); a
single Gaussian puts much of its mass between them. This measures whether sampling the skill's
start from the modes changes the outcome, everything else equal (same trials, seeds, plans).

    uv run python benchmarks/initiation_modes.py --models runs/paper/models/hybrid --session runs/paper/patch-24 --trials 0-20
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import numpy as np

from patchdata._runtime import limit_threads, prepare

prepare()


class _Sides:
    """One initiation set (the bundle's own estimator, refitted) per side of the slot the
    demonstrations started from (relative y > 0 or < 0), sampled in proportion to their counts."""

    def __init__(self, template, states: np.ndarray) -> None:
        from sklearn.base import clone

        self.parts = [clone(template).fit(states[m]) for m in (states[:, 1] > 0, states[:, 1] <= 0)]
        counts = np.array([(states[:, 1] > 0).sum(), (states[:, 1] <= 0).sum()], dtype=float)
        self.weights = counts / counts.sum()

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        k = rng.choice(2, size=n, p=self.weights)
        return np.array([self.parts[i].sample(1, rng)[0] for i in k])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", type=Path, required=True)
    parser.add_argument("--session", type=Path, required=True, help="the patch session the bundle was trained on")
    parser.add_argument("--trials", default="0-20")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (reset seed 1000000 + seed)")
    args = parser.parse_args()
    limit_threads(1)
    from eval.hybrid import HybridHooks
    from eval.learned import HybridModels
    from eval.protocol import EVAL_SEED_BASE
    from patchdata.commands.common import parse_trials
    from patchdata.episode import run_episode
    from patchdata.rollout import Rollout
    from patchdata.tasks import make
    from trainers.data import demonstrations, load
    from trainers.skill import initiation_states

    task = make("shape-insertion")
    trials = parse_trials(args.trials, task.spec.n_trials, task.spec.id)
    states = initiation_states(demonstrations(load([args.session])), "relative")
    models = HybridModels.load(args.models)
    sides = _Sides(models.initiation, states)
    print(
        f"{len(states)} demonstrations' start states; sides weights {np.round(sides.weights, 2)}, "
        f"means y {[round(float(p.mean_[1]), 3) for p in sides.parts]} m; the one Gaussian's mean y {models.initiation.mean_[1]:.3f} m"
    )
    results: dict[str, Counter] = {}
    for name, initiation in (("gaussian", models.initiation), ("sides", sides)):
        models.initiation = initiation
        counts: Counter = Counter()
        started = time.perf_counter()
        for trial in trials:
            seed = EVAL_SEED_BASE + args.seed
            hooks = HybridHooks(task, models, seed=seed, trial=trial)
            result = run_episode(
                Rollout(task, cameras=()), trial, seed, task.spec.make_planner, guard=hooks.guard, handover=hooks.handover, finisher=hooks.finisher
            )
            counts[result.outcome.outcome] += 1
            print(f"  {name:<9} trial {trial:2d}: {result.outcome.outcome}", flush=True)
        results[name] = counts
        print(f"{name}: {dict(counts)} ({time.perf_counter() - started:.0f} s)")
    g, m = results["gaussian"]["success"], results["sides"]["success"]
    print(f"successes: one Gaussian {g}/{len(trials)}, one per side {m}/{len(trials)}; ratio {m / max(g, 1):.2f}")


if __name__ == "__main__":
    main()
