"""The named vocabularies keep the strings sessions and bundles store."""

from __future__ import annotations

import json

from patchdata.dataset import schema
from patchdata.vocabulary import DecisionKind, FinishReason, Frame, Phase, ReviewOutcome, Verdict


def test_the_stored_strings_are_the_old_literals():
    assert [p.value for p in Phase] == ["plan", "expert_reset", "expert_skill", "skill", "dmp", "policy", "replan", "skill_corrected", "expert_takeover"]
    assert [r.value for r in FinishReason] == ["handover", "no_plan", "plan_done", "redirected", "no_planner"]
    assert {k.value for k in DecisionKind} == {
        "no_plan",
        "review",
        "failure_map",
        "predicted_failure",
        "initiation_sample",
        "replan",
        "replan_failed",
        "handover",
        "takeover",
        "hand_back",
    }
    assert [v.value for v in Verdict] == ["accept", "discard", "redo"]
    assert [o.value for o in ReviewOutcome] == ["accepted", "discarded"]
    assert [f.value for f in Frame] == ["world", "relative"]


def test_phase_codes_are_unchanged_and_plain_strings():
    assert schema.PHASES == ("plan", "expert_reset", "expert_skill", "skill", "dmp", "policy", "replan", "skill_corrected", "expert_takeover")
    assert all(type(p) is str for p in schema.PHASES)
    assert schema.PHASES.index(Phase.EXPERT_SKILL) == 2
    assert schema.PHASES.index(Phase.SKILL_CORRECTED) == 7 and schema.PHASES.index(Phase.EXPERT_TAKEOVER) == 8  # appended, never inserted


def test_a_member_is_its_string_in_json_formatting_and_lookups():
    record = {"kind": DecisionKind.REVIEW, "details": {"verdict": Verdict.REDO}, "phase": Phase.REPLAN, Phase.PLAN: FinishReason.NO_PLAN}
    assert json.dumps(record) == json.dumps({"kind": "review", "details": {"verdict": "redo"}, "phase": "replan", "plan": "no_plan"})
    assert f"{Phase.EXPERT_RESET}" == str(Phase.EXPERT_RESET) == "expert_reset"
    assert {"handover": 1}[FinishReason.HANDOVER] == 1 and "accept" in Verdict and "keep" not in Verdict
    assert Phase("skill") is Phase.SKILL


def test_a_frame_stored_by_a_bundle_config_reads_back_as_before():
    from patchdata.models.features import FEATURE_SETS, FRAMES
    from trainers.config import SkillJob

    assert FRAMES == ("world", "relative") and all(type(f) is str for f in FRAMES)
    assert json.loads(json.dumps(SkillJob().to_dict()))["frame"] == "relative" == Frame.RELATIVE
    assert FEATURE_SETS["absolute"].frame == "world" and FEATURE_SETS["relative+action"].frame is Frame.RELATIVE
