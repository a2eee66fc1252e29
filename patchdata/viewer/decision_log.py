"""An evaluated episode's decisions (``/decision`` messages) on the timeline and in the 3D scene.

The hybrid controller logs what it decides: ``predicted_failure`` (details: ``waypoint``,
``probability``, ``std``) when the failure map predicts that a waypoint fails,
``initiation_sample`` (``pose`` with ``pos`` and ``quat``, x y z w) when it samples the
skill's start state, and ``handover`` or ``replan`` (``to``, ``reason``, ``waypoint``) when
control passes on. Each becomes a line of the event log (``events/decisions``; a predicted
failure is a WARN) and a marker in the scene under ``world/decisions/<kind>``: a predicted
failure at the waypoint's target, labelled with its probability; a hand-over or a re-plan at
the end effector; an initiation sample as a point with its axes. Predicted probabilities are
also a time series (``timeseries/decision/failure_probability``). Other kinds get a line and
a marker at the end effector.

Usage::

    log_decisions(rec, episode, fps)                          # a recorded episode, as columns
    log_decision(rec, record, plan, eef_pos)                  # one, at the current time (live)
"""

from __future__ import annotations

import json

import numpy as np
import rerun as rr

from patchdata.dataset.mcap_episode import EpisodeData
from patchdata.viewer import entities as E
from patchdata.viewer.robot_log import current_plan
from patchdata.vocabulary import DecisionKind

AXIS_LENGTH = 0.04
MARKER_RADIUS = 0.007


def decision_text(record: dict) -> tuple[str, str]:
    """The event-log line of a decision, and its level."""
    kind, d = record["kind"], record.get("details") or {}
    if kind == DecisionKind.PREDICTED_FAILURE:
        return (
            f"predicted failure at waypoint {d.get('waypoint')}: probability {float(d.get('probability', float('nan'))):.2f} (std {float(d.get('std', float('nan'))):.2f})",
            "WARN",
        )
    if kind == DecisionKind.INITIATION_SAMPLE:
        x, y, z = (float(v) for v in d["pose"]["pos"][:3])
        return f"initiation sample: skill starts at ({x:.3f}, {y:.3f}, {z:.3f}) m", "INFO"
    if kind in (DecisionKind.HANDOVER, DecisionKind.REPLAN):
        verb = "hand-over" if kind == DecisionKind.HANDOVER else "re-plan"
        return f"{verb} to {d.get('to')} at waypoint {d.get('waypoint')}: {d.get('reason', '')}", "INFO"
    return f"{kind}: {json.dumps(d, sort_keys=True)}", "INFO"


def _waypoint_target(plan: dict | None, waypoint) -> list[float] | None:
    for wp in (plan or {}).get("waypoints", []):
        if wp["index"] == waypoint:
            return list(wp["target"]["pos"])
    return None


def decision_marker(record: dict, plan: dict | None, eef_pos) -> tuple[list[float], str]:
    """Where a decision is drawn and its label: a predicted failure at its waypoint's target, else the end effector."""
    kind, d = record["kind"], record.get("details") or {}
    if kind == DecisionKind.PREDICTED_FAILURE:
        target = _waypoint_target(plan, d.get("waypoint"))
        return (target if target is not None else list(eef_pos)), f"failure p={float(d.get('probability', float('nan'))):.2f} at waypoint {d.get('waypoint')}"
    if kind == DecisionKind.INITIATION_SAMPLE:
        return list(d["pose"]["pos"][:3]), "initiation sample"
    if kind == DecisionKind.HANDOVER:
        return list(eef_pos), f"hand-over to {d.get('to')}"
    if kind == DecisionKind.REPLAN:
        return list(eef_pos), f"re-plan to {d.get('to')}"
    return list(eef_pos), kind


def sample_axes(pose: dict) -> tuple[np.ndarray, np.ndarray]:
    """Origins and vectors of a pose's x, y, z axes (``AXIS_LENGTH`` long), for Arrows3D."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat(np.asarray(pose["quat"], dtype=float)).as_matrix()
    return np.repeat(np.asarray(pose["pos"], dtype=float)[None, :3], 3, axis=0), AXIS_LENGTH * rot.T


AXIS_COLORS = np.array([(230, 60, 60), (60, 200, 60), (60, 90, 230)], dtype=np.uint8)


def _indexes(frames, fps: int) -> list[rr.TimeColumn]:
    frames = np.asarray(frames, dtype=np.int64)
    return [rr.TimeColumn(E.TIMELINE_FRAME, sequence=frames), rr.TimeColumn(E.TIMELINE_TIME, duration=frames / float(fps))]


def log_decisions(rec: rr.RecordingStream, episode: EpisodeData, fps: int) -> None:
    """Log every decision of a recorded episode, one column per entity."""
    records = sorted(episode.decisions, key=lambda r: r["frame_index"])
    if not records:
        return
    frames = np.array([int(r["frame_index"]) for r in records])
    texts = [decision_text(r) for r in records]
    rec.send_columns(E.EVENTS_DECISIONS, _indexes(frames, fps), rr.TextLog.columns(text=[t for t, _ in texts], level=[lvl for _, lvl in texts]))
    last = max(episode.n_frames - 1, 0)
    for kind in dict.fromkeys(r["kind"] for r in records):
        rows = [(f, r) for f, r in zip(frames, records) if r["kind"] == kind]
        marks = [decision_marker(r, current_plan(episode.plans, f), episode.state[min(f, last), :3] if episode.n_frames else np.zeros(3)) for f, r in rows]
        index = _indexes([f for f, _ in rows], fps)
        rec.send_columns(
            E.decision_entity(kind),
            index,
            rr.Points3D.columns(
                positions=np.array([m[0] for m in marks], dtype=np.float64),
                labels=[m[1] for m in marks],
                colors=np.array([E.decision_color(kind)] * len(rows), dtype=np.uint8),
                radii=np.full(len(rows), MARKER_RADIUS),
            ),
        )
        if kind == DecisionKind.INITIATION_SAMPLE:
            axes = [sample_axes(r["details"]["pose"]) for _, r in rows]
            columns = rr.Arrows3D.columns(
                origins=np.concatenate([a[0] for a in axes]),
                vectors=np.concatenate([a[1] for a in axes]),
                colors=np.tile(AXIS_COLORS, (len(rows), 1)),
            )
            rec.send_columns(f"{E.decision_entity(kind)}/axes", index, columns.partition([3] * len(rows)))
        if kind == DecisionKind.PREDICTED_FAILURE:
            probability = np.array([float(r["details"].get("probability", np.nan)) for _, r in rows])
            rec.send_columns(E.FAILURE_PROBABILITY, index, rr.Scalars.columns(scalars=probability))


def log_decision(rec: rr.RecordingStream, record: dict, plan: dict | None, eef_pos) -> None:
    """Log one decision at the recording's current time (the live logger's counterpart)."""
    kind = record["kind"]
    text, level = decision_text(record)
    rec.log(E.EVENTS_DECISIONS, rr.TextLog(text, level=level))
    position, label = decision_marker(record, plan, eef_pos)
    rec.log(E.decision_entity(kind), rr.Points3D([position], labels=[label], colors=[E.decision_color(kind)], radii=MARKER_RADIUS))
    if kind == DecisionKind.INITIATION_SAMPLE:
        origins, vectors = sample_axes(record["details"]["pose"])
        rec.log(f"{E.decision_entity(kind)}/axes", rr.Arrows3D(origins=origins, vectors=vectors, colors=AXIS_COLORS))
    if kind == DecisionKind.PREDICTED_FAILURE:
        rec.log(E.FAILURE_PROBABILITY, rr.Scalars(float(record["details"].get("probability", np.nan))))
