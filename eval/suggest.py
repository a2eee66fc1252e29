"""Where the next expert demonstration helps most: score candidate starts, pick a diverse few.

A *candidate* is a ``(trial, reset seed)`` pair not yet in the sessions: the task's trials
(``trials``) times ``seeds_per_trial`` new reset seeds each. Trial ``t``'s ``k``-th candidate
seed is ``SUGGEST_SEED_BASE + 100003 * seed + k * n_trials + t`` (the recorder's own scheme,
:func:`recorders.config.episode_seed`, moved past the evaluation seeds,
:data:`eval.protocol.EVAL_SEED_BASE`), skipping any seed the sessions already hold, so a
suggestion never repeats a recorded episode nor an evaluated one.

For each candidate, from what the bundle already knows (no episode is run): reset the task to
the pair, plan from the observation (the plan is a function of the pair: the recorder, the
evaluator and this see the same one) and evaluate the failure map along it exactly as the
hybrid's guard does (:meth:`eval.learned.HybridModels.plan_failure`: every
:data:`eval.hybrid.PATH_STEP_M` along the planned path). Then

- ``p``: the largest predicted failure probability (GP mean) along the plan: how likely
  recording this pair yields a demonstration at all -- in patch mode the expert acts only
  after an unexpected transition (no plan: 1, the expert does the whole task);
- ``u``: the mean predictive standard deviation of the map over the states the episode would
  label -- the plan up to the end of the hand-over transition (below; in patch mode the plan
  stops there) -- as a fraction of the map's prior standard deviation (its value far from
  every training state, :func:`prior_sigma`): what the episode's labelled transitions teach
  the failure map, demonstration or not (1: it knows nothing there). The *largest* standard
  deviation would not do: every plan passes states as far from the data as the prior;
- ``c``: coverage gap of the hand-over state -- where the demonstration would start: the end
  of the first plan transition with a state whose mean reaches the map's threshold tau
  (Algorithm 1 stops the plan at the end of the first unexpected transition), else of the
  transition with the most likely failure (no plan: the start). Its distance ``d`` to the nearest
  demonstrated start (the initiation set's support, in its frame), as ``clip(d / r - 1, 0, 1)``
  with ``r`` the set's support radius: 0 within the demonstrated starts' reach, 1 from 2r on;
- ``e``: the hybrid's failure rate on that trial in the evaluation (``--eval``; failure 1,
  partial 0.5; 0 without one).

The score is ``w_u * u + p * (w_c * c + w_e * e)``: the failure map learns from every
episode, the skill only from a demonstration, which happens with probability ``p``, and it
learns most where it was never shown (``c``) or was seen to fail (``e``). Picks are greedy
with diversity: among the candidates with a positive score, the best one of the trials picked
the fewest times so far -- no trial is picked twice before every trial with a positive score
left is picked once. Ties go to the lower trial, then the lower seed: for a given ``seed`` the
result is the same every time.

Usage::

    inputs = open_inputs(Path("models/patch-21"), [Path("datasets/patch-21")])
    result = suggest(inputs, SuggestConfig(budget=5, seed=0))
    for c in result.picks:
        print(c.why())
    write_plan(Path("runs/next.json"), result.recording_plan(inputs))   # then: patchdata record --plan runs/next.json
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from eval.suggest_inputs import SuggestInputs
from patchdata.config import DictConfig
from patchdata.vocabulary import Frame

SUGGEST_SEED_BASE = 2_000_000
"""Candidate reset seeds start here: past the recorder's (``seed * 100003 + episode``) and the
evaluation's (:data:`eval.protocol.EVAL_SEED_BASE` + s) for any seeds in use."""
DEFAULT_RADIUS_M = 0.015
"""Coverage scale when the initiation set has no support radius (the trainer's default)."""


@dataclass(frozen=True)
class SuggestConfig(DictConfig):
    """What ``patchdata suggest`` scores and picks (the module docstring has the rule)."""

    budget: int = 5
    """How many pairs to pick."""
    seed: int = 0
    """Chooses the candidate reset seeds; the same seed gives the same suggestions."""
    trials: tuple[int, ...] | None = None
    """Candidate trials; None: all of the task's."""
    seeds_per_trial: int = 2
    """Candidate reset seeds per trial (each costs one plan, ~0.5 s)."""
    w_uncertainty: float = 1.0
    w_coverage: float = 1.0
    w_eval: float = 1.0

    def __post_init__(self) -> None:
        if self.budget < 1:
            raise ValueError(f"--budget must be at least 1, got {self.budget}")
        if self.seeds_per_trial < 1:
            raise ValueError(f"--seeds-per-trial must be at least 1, got {self.seeds_per_trial}")
        if min(self.w_uncertainty, self.w_coverage, self.w_eval) < 0:
            raise ValueError("the score's weights must be >= 0")


@dataclass(frozen=True)
class Candidate:
    """One scored ``(trial, seed)`` pair."""

    trial: int
    seed: int
    description: str
    planned: bool
    p_fail: float
    """Largest predicted failure probability along the plan (1 without a plan)."""
    sigma: float
    """Mean predictive standard deviation over the states the episode would label (0 without a plan)."""
    uncertainty: float
    """``sigma`` as a fraction of the map's prior standard deviation, at most 1."""
    handover_phase: str
    """Phase of the plan transition the hand-over state belongs to (``start`` without a plan)."""
    predicted: bool
    """Whether the map predicts a failure (mean >= tau) along the plan."""
    distance_m: float
    """Hand-over state to the nearest demonstrated start, metres (NaN if the set kept none)."""
    coverage: float
    eval_failure: float
    eval_episodes: int
    score: float

    def why(self) -> str:
        """One line with the numbers behind the score."""
        where = (
            "no plan: the expert would do the whole task"
            if not self.planned
            else (f"{'predicted failure' if self.predicted else 'most likely failure'} in {self.handover_phase}")
        )
        dist = "n/a" if np.isnan(self.distance_m) else f"{1000 * self.distance_m:.0f} mm"
        ev = f"hybrid failed {self.eval_failure:.2f} of {self.eval_episodes} evaluated" if self.eval_episodes else "not evaluated"
        return (
            f"trial {self.trial:>2} seed {self.seed}: score {self.score:.2f} = uncertainty {self.uncertainty:.2f} (sigma {self.sigma:.3f}) "
            f"+ p_fail {self.p_fail:.2f} x (coverage {self.coverage:.2f} + eval {self.eval_failure:.2f}); {where}, "
            f"hand-over {dist} from the nearest demonstrated start; {ev}; {self.description}"
        )

    def to_dict(self) -> dict:
        """JSON-ready form (the plan file's per-episode details)."""
        out = asdict(self)
        out["distance_m"] = None if np.isnan(self.distance_m) else round(self.distance_m, 5)
        for k in ("p_fail", "sigma", "uncertainty", "coverage", "eval_failure", "score"):
            out[k] = round(float(out[k]), 4)
        return out


@dataclass(frozen=True)
class Suggestion:
    """Every scored candidate and the picks, in order."""

    config: SuggestConfig
    candidates: tuple[Candidate, ...]
    picks: tuple[Candidate, ...]
    sigma_prior: float = float("nan")
    """The failure map's prior standard deviation ``u`` is a fraction of (:func:`prior_sigma`)."""

    def recording_plan(self, inputs: SuggestInputs):
        """The picks as a :class:`recorders.plan_file.RecordingPlan` for ``patchdata record --plan``."""
        from recorders.plan_file import RecordingPlan

        extra = {
            "written_by": "patchdata suggest",
            "bundle": str(inputs.bundle),
            "sessions": [{"root": str(r.root), "fingerprint": r.fingerprint} for r in inputs.sessions],
            "eval": None if inputs.eval_dir is None else str(inputs.eval_dir),
            "suggest": self.config.to_dict(),
            "score": "w_u * u + p * (w_c * c + w_e * e) (docs/data-centric.md)",
            "candidates": len(self.candidates),
            "sigma_prior": round(self.sigma_prior, 5),
        }
        details = tuple({k: v for k, v in {**c.to_dict(), "why": c.why()}.items() if k not in ("trial", "seed")} for c in self.picks)
        return RecordingPlan(inputs.task, inputs.obstacle, tuple((c.trial, c.seed) for c in self.picks), details, extra)


def candidate_seeds(trial: int, n_trials: int, config: SuggestConfig, used: frozenset[int]) -> list[int]:
    """The ``seeds_per_trial`` candidate reset seeds of ``trial`` (module docstring), skipping ``used``."""
    out, k = [], 0
    while len(out) < config.seeds_per_trial:
        seed = SUGGEST_SEED_BASE + 100_003 * config.seed + k * n_trials + trial
        if seed not in used:
            out.append(seed)
        k += 1
    return out


def score(uncertainty: float, p_fail: float, coverage: float, eval_failure: float, config: SuggestConfig) -> float:
    """``w_u * u + p * (w_c * c + w_e * e)`` (module docstring)."""
    return config.w_uncertainty * uncertainty + p_fail * (config.w_coverage * coverage + config.w_eval * eval_failure)


def prior_sigma(failure_map) -> float:
    """The map's predictive standard deviation far from every training state (its prior's,
    with the label noise): the input's mean plus 1000 of its scales in every feature."""
    mean, scale = getattr(failure_map, "x_mean_", None), getattr(failure_map, "x_scale_", None)
    if mean is None or scale is None:
        return 0.5  # a Bernoulli label's largest standard deviation
    _, std = failure_map.predict((np.asarray(mean) + 1e3 * np.asarray(scale))[None], return_std=True)
    return max(float(std[0]), 1e-9)


def _initiation_frame(models, pos: np.ndarray, target_pos: np.ndarray, target_yaw: float) -> np.ndarray:
    from patchdata.models.features import to_target_frame

    if models.init_frame == Frame.RELATIVE:
        return to_target_frame((np.asarray(pos, dtype=float) - np.asarray(target_pos, dtype=float))[None], np.array([target_yaw]))[0]
    return np.asarray(pos, dtype=float)


def score_candidate(
    task, models, trial: int, seed: int, config: SuggestConfig, eval_failure: float = 0.0, eval_episodes: int = 0, sigma_prior: float | None = None
) -> Candidate:
    """Reset ``task`` to ``(trial, seed)``, plan, and score the pair (module docstring);
    ``sigma_prior`` is :func:`prior_sigma` of the map (computed when not given)."""
    from patchdata.planning.plan import NoPlanError
    from patchdata.episode import planner_seed

    obs = task.reset(trial=trial, seed=seed)
    key = task.target_key()
    target = obs.objects[key]
    planner = task.spec.make_planner(planner_seed(seed, trial))
    try:
        plan = planner.plan(obs)
    except NoPlanError:
        plan = None
    if plan is None:
        planned, p_fail, sigma, phase, predicted, pos = False, 1.0, 0.0, "start", False, np.asarray(obs.eef_pos)
    else:
        mean, std, transition = models.plan_failure(plan, obs, key)
        over = np.flatnonzero(mean >= models.threshold)
        i = int(over[0]) if over.size else int(np.argmax(mean))
        pos = plan.waypoints[int(transition[i])].expected.position
        labelled = transition <= transition[i] if over.size else np.ones(len(std), dtype=bool)
        planned, p_fail, sigma, predicted = True, float(mean.max()), float(std[labelled].mean()), bool(over.size)
        phase = plan.waypoints[int(transition[i])].phase
    distance = float(models.initiation.support_distance(_initiation_frame(models, pos, target.position, target.yaw)[None])[0])
    radius = getattr(models.initiation, "support_radius", None) or DEFAULT_RADIUS_M
    coverage = 0.0 if np.isnan(distance) else float(np.clip(distance / radius - 1.0, 0.0, 1.0))
    sigma_prior = prior_sigma(models.failure_map) if sigma_prior is None else sigma_prior
    uncertainty = float(min(1.0, sigma / sigma_prior))
    return Candidate(
        trial,
        seed,
        task.describe_trial(trial),
        planned,
        p_fail,
        sigma,
        uncertainty,
        phase,
        predicted,
        distance,
        coverage,
        float(eval_failure),
        int(eval_episodes),
        score(uncertainty, p_fail, coverage, eval_failure, config),
    )


def pick(candidates: list[Candidate], budget: int) -> list[Candidate]:
    """Greedy with diversity: the best positive-score candidate among the trials picked the
    fewest times so far, until ``budget`` picks or none with a positive score is left."""
    remaining = sorted(candidates, key=lambda c: (-c.score, c.trial, c.seed))
    remaining = [c for c in remaining if c.score > 0]
    counts: Counter[int] = Counter()
    picks: list[Candidate] = []
    while remaining and len(picks) < budget:
        fewest = min(counts[c.trial] for c in remaining)
        choice = next(c for c in remaining if counts[c.trial] == fewest)
        picks.append(choice)
        counts[choice.trial] += 1
        remaining.remove(choice)
    return picks


def suggest(inputs: SuggestInputs, config: SuggestConfig, task=None, models=None, on_candidate: Callable[[Candidate], None] | None = None) -> Suggestion:
    """Score every candidate of ``inputs`` and pick ``config.budget`` of them.

    ``task`` reuses a built task (of ``inputs.task`` and ``inputs.obstacle``); ``models``
    (:func:`eval.suggest_inputs.load_scoring_models`) a loaded bundle; ``on_candidate`` is
    called after each candidate is scored (a progress bar, say).
    """
    from eval.suggest_inputs import SuggestError, load_scoring_models
    from patchdata.tasks import make_task, spec

    task_spec = spec(inputs.task)
    trials = list(config.trials) if config.trials is not None else list(range(task_spec.n_trials))
    bad = [t for t in trials if not 0 <= t < task_spec.n_trials]
    if bad:
        raise SuggestError(f"trial {bad[0]} out of range; {task_spec.id} has trials 0..{task_spec.n_trials - 1}")
    models = models if models is not None else load_scoring_models(inputs.bundle)
    own = task is None
    if own:
        task = make_task(task_spec.id, obstacle=inputs.obstacle)
    sigma_prior = prior_sigma(models.failure_map)
    scored: list[Candidate] = []
    try:
        for trial in trials:
            for seed in candidate_seeds(trial, task_spec.n_trials, config, inputs.used_seeds):
                c = score_candidate(task, models, trial, seed, config, inputs.eval_failures.get(trial, 0.0), inputs.eval_episodes.get(trial, 0), sigma_prior)
                scored.append(c)
                if on_candidate is not None:
                    on_candidate(c)
    finally:
        if own:
            task.close()
    return Suggestion(config, tuple(scored), tuple(pick(scored, config.budget)), sigma_prior)
