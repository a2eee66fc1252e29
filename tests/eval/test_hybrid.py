"""Algorithm 2 on real episodes: it replans and hands over exactly when the failure map says so.

The models are real estimators fitted to make the decision certain: a failure map fitted on
the plan's own states with every label 1 (or every label 0), an initiation set of start
states beside the slot, and a tiny skill (VAE + forest) that acts for a few steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from eval.hybrid import HybridHooks, plan_states
from eval.learned import HybridModels
from patchdata.models import FailureMap, ForestSkill, ImageVAE, InitiationSet
from patchdata.models.features import failure_map_features
from patchdata.models.specs import FailureMapSpec, InitiationSpec, SkillSpec
from patchdata.episode import planner_seed, run_episode
from patchdata.rollout import Rollout
from patchdata.tasks import board

TRIAL, SEED = 4, 1_000_000


class _Sink:
    def __init__(self):
        self.decisions, self.phases, self.frames = [], [], 0

    def write_frame(self, frame):
        self.frames += 1

    def write_phase(self, i, phase, note=""):
        self.phases.append(phase)

    def write_plan(self, i, plan):
        pass

    def write_transition(self, i, w, phase, t):
        pass

    def write_decision(self, i, kind, details):
        self.decisions.append((kind, details))

    def write_summary(self, i, s):
        pass


@pytest.fixture(scope="module")
def skill_parts():
    """A tiny VAE and forest on the wrist camera (a few steps: the skill need not succeed)."""
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (8, 32, 32, 3), dtype=np.uint8)
    vae = ImageVAE(latent_dim=5, image_size=32, epochs=1, batch_size=4, augment_factor=1, max_steps=2, progress=False).fit(images)
    X = rng.normal(size=(30, 11))
    y = np.tile(np.array([0.0, 0.0, 0.001, 1.0, 0.0, 0.0, 0.0, 1.0]), (30, 1)) + rng.normal(0, 1e-4, (30, 8))
    forest = ForestSkill(param_grid={"n_estimators": [5], "max_depth": [3]}, cv_folds=2).fit(X, y, groups=np.repeat([0, 1, 2], 10))
    return vae, forest


def _models(task, label: float, skill_parts) -> HybridModels:
    obs = task.reset(TRIAL, SEED)
    plan = task.spec.make_planner(planner_seed(SEED, TRIAL)).plan(obs)
    pos, quat, contact, action, _ = plan_states(plan)
    target = obs.objects[task.target_key()]
    n = len(pos)
    X = failure_map_features(
        "relative", pos=pos, quat=quat, contact=contact, action=action, target_pos=np.tile(target.position, (n, 1)), target_yaw=np.full(n, target.yaw)
    )
    fmap = FailureMap(method="exact", progress=False).fit(X, np.full(n, label))
    grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - 0.010
    starts = np.array([[0.0, 0.07 + 0.002 * k, grip_above_bottom + 0.004, 0.7071, 0.7071, 0.0, 0.0, 0.0] for k in range(4)])
    iset = InitiationSet(quaternion_columns=(3, 4, 5, 6)).fit(starts)
    vae, forest = skill_parts
    skill = SkillSpec(inputs="paper", columns=(), camera="wrist", image_size=32, frame="relative", action_encoding=None, max_steps=5)
    return HybridModels(fmap, FailureMapSpec("relative", ()), iset, InitiationSpec("relative", ()), forest, skill, vae)


@pytest.mark.parametrize("label", [1.0, 0.0])
def test_the_hybrid_redirects_only_when_the_map_predicts_failure(insertion_task, skill_parts, label):
    models = _models(insertion_task, label, skill_parts)
    hooks = HybridHooks(insertion_task, models, seed=SEED, trial=TRIAL)
    sink = _Sink()
    result = run_episode(
        Rollout(insertion_task, writer=sink, cameras=()),
        TRIAL,
        SEED,
        insertion_task.spec.make_planner,
        guard=hooks.guard,
        handover=hooks.handover,
        finisher=hooks.finisher,
    )
    kinds = [k for k, _ in sink.decisions]
    if label == 1.0:
        assert kinds[:3] == ["predicted_failure", "initiation_sample", "replan"], kinds
        assert sink.decisions[0][1]["probability"] >= 0.75 and sink.decisions[0][1]["state"] == 0
        assert result.executed_plan is not result.plan and result.executed_plan.phases()[-1] == "place"
        assert "replan" in sink.phases and sink.phases[-1] == "skill"
        assert result.finisher in ("redirected", "handover") and "handover" in kinds
        assert hooks.summary()["predicted_failure"]["waypoint"] == 0
    else:
        assert "predicted_failure" not in kinds and kinds[0] == "failure_map"
        assert result.executed_plan is result.plan and sink.phases[0] == "plan"
        # without a predicted failure the plan runs; an unexpected transition still hands
        # over (the recovery: replan from there to the initiation set, then the skill)
        if result.handover is not None:
            assert result.handover.unexpected and result.finisher == "handover"
            assert kinds.index("handover") < kinds.index("initiation_sample")
            assert sink.phases[:2] == ["plan", "replan"] and sink.phases[-1] == "skill"
        else:
            assert result.finisher is None and sink.phases == ["plan"]
