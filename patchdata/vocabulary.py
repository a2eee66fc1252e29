"""The named vocabularies the layers share: episode phases, finisher reasons, decision kinds,
review verdicts, the frames poses are expressed in.

Each is a :class:`enum.StrEnum` whose values are the strings sessions and bundles already
store, so a member *is* its string: ``Phase.PLAN == "plan"``, ``json.dumps(Phase.PLAN)`` is
``'"plan"'``, and a string read back from a file compares equal to the member (or becomes one
with ``Phase(text)``). Nothing stored changes; the names only say in one place which strings
exist and what each means.

Usage::

    from patchdata.vocabulary import DecisionKind, FinishReason, Phase, Verdict
    Command(action, Phase.SKILL)
    if reason == FinishReason.PLAN_DONE: ...
    Decision(DecisionKind.REVIEW, {"verdict": Verdict.ACCEPT})
    Phase("expert_skill") is Phase.EXPERT_SKILL
"""

from __future__ import annotations

from enum import StrEnum


class Phase(StrEnum):
    """What produced a frame's action: the phase of each logged frame and phase change.

    The order is the data format's: a frame stores its phase as the member's index here
    (:data:`patchdata.dataset.schema.PHASES`), so new phases are appended, never inserted.
    """

    PLAN = "plan"
    """The planner's plan is executing."""
    EXPERT_RESET = "expert_reset"
    """The expert takes the piece to where the demonstrated skill starts."""
    EXPERT_SKILL = "expert_skill"
    """The expert's demonstration of the skill itself."""
    SKILL = "skill"
    """The learned skill acting (the hybrid controller of Algorithm 2)."""
    DMP = "dmp"
    """The DMP baseline acting."""
    POLICY = "policy"
    """A whole-task imitation policy acting."""
    REPLAN = "replan"
    """The hybrid's plan to a sample of the skill's initiation set."""
    SKILL_CORRECTED = "skill_corrected"
    """The learned skill acting while the demonstrator labels (``patchdata record --mode
    corrections``, DAgger): the executed action is the skill's, the intended action the
    observation-only demonstrator's for the same observation (the training label)."""
    EXPERT_TAKEOVER = "expert_takeover"
    """A person driving after taking over from the learned skill (``patchdata record --mode
    corrections --expert keyboard|spacemouse``, HG-DAgger): the intended action is the person's
    (the training label), the executed one the same with DART noise on an operator step. The
    learned skill's own frames in such an episode are ``skill``: it drove, nobody labelled them."""


class FinishReason(StrEnum):
    """Why :func:`patchdata.episode.run_episode` asks the finisher for a controller
    (``finisher(reason)``; :attr:`patchdata.episode.EpisodeResult.finisher`)."""

    HANDOVER = "handover"
    """The ``handover`` hook stopped the plan after a labelled transition."""
    NO_PLAN = "no_plan"
    """The planner found no plan (it raised :class:`~patchdata.planning.plan.NoPlanError`)."""
    PLAN_DONE = "plan_done"
    """The planner's plan ran to its end."""
    REDIRECTED = "redirected"
    """The guard's other plan (a :class:`~patchdata.episode.Redirect`) ran to its end."""
    NO_PLANNER = "no_planner"
    """The episode has no planner: the finisher acts from the start."""


class DecisionKind(StrEnum):
    """The kind of a logged :class:`~patchdata.control.Decision` (``/decision`` in an episode file)."""

    NO_PLAN = "no_plan"
    """The planner found no plan; details: its ``reason`` and ``message``."""
    REVIEW = "review"
    """A reviewed controller's verdict on its take; details: ``verdict`` (a :class:`Verdict`), ..."""
    FAILURE_MAP = "failure_map"
    """The failure map predicts no failure at any of the plan's states (its highest probability)."""
    PREDICTED_FAILURE = "predicted_failure"
    """The failure map predicts that the plan fails at one of its states."""
    INITIATION_SAMPLE = "initiation_sample"
    """A start state drawn from the skill's initiation set to re-plan to."""
    REPLAN = "replan"
    """A plan to the drawn start state was found."""
    REPLAN_FAILED = "replan_failed"
    """No plan to the drawn start state was found."""
    HANDOVER = "handover"
    """Control passes to the learned skill."""
    TAKEOVER = "takeover"
    """A person watching the learned skill takes over (HG-DAgger); details: the skill's ``skill_steps`` so far, ``takeover`` (1, 2, ...)."""
    HAND_BACK = "hand_back"
    """The person hands control back to the learned skill; details: ``why`` (the key, or the time was up), the person's ``steps``."""


class Verdict(StrEnum):
    """A reviewed controller's verdict on its take (:mod:`patchdata.rollout`, reviewed takes)."""

    ACCEPT = "accept"
    """Keep the take: its buffered frames are written."""
    DISCARD = "discard"
    """Drop the take and put the task back where it started; the episode keeps what came before."""
    REDO = "redo"
    """Drop the take, put the task back and start the controller again."""


class ReviewOutcome(StrEnum):
    """How a reviewed take ended (:attr:`patchdata.rollout.SegmentResult.review`, the episode
    summary's ``review``)."""

    ACCEPTED = "accepted"
    DISCARDED = "discarded"


class Frame(StrEnum):
    """The frame a learned model's poses are expressed in (a bundle spec's ``frame``, the
    failure map's feature sets, ``patchdata train --frame``)."""

    WORLD = "world"
    """The robot base / world frame."""
    RELATIVE = "relative"
    """The perceived target's frame: position from the target, yaw about its axis."""


__all__ = ["DecisionKind", "FinishReason", "Frame", "Phase", "ReviewOutcome", "Verdict"]
