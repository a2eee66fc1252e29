"""Helpers of the viewer tests that rebuild what the recorder wrote: its Frames, its call order,
and an episode file with decisions added (the evaluator's ``/decision`` messages)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from patchdata.dataset.mcap_episode import EpisodeData, EpisodeWriter, Frame


def frames_of(episode: EpisodeData) -> list[Frame]:
    """The recorder's Frames of a recorded episode (images decoded, as the recorder holds them)."""
    out = []
    for i in range(episode.n_frames):
        s = episode.state[i]
        out.append(
            Frame(
                index=i,
                images={c: episode.image(c, i) for c in episode.images},
                state=s,
                eef_pos=s[:3],
                eef_quat=s[3:7],
                gripper_width=float(s[7]),
                contact=bool(episode.contact[i]),
                force=episode.force[i],
                joint_pos=episode.joint_pos[i],
                intended=episode.intended[i],
                executed=episode.executed[i],
                phase=episode.phase[i],
                waypoint_index=int(episode.waypoint_index[i]),
                anomaly=bool(episode.anomaly[i]),
                sim_state=episode.sim_states[i],
                poses={k: (np.array(p), np.array(q)) for k, (p, q) in episode.transforms[i].items()},
            )
        )
    return out


def replay(writer, episode: EpisodeData, decisions: list[dict] = ()) -> None:
    """Call ``writer``'s ``write_*`` methods (an EpisodeWriter or a TeeWriter) in the recorder's order.

    The recorder writes a phase change, a plan, a transition or a decision at frame ``f``
    before frame ``f`` itself, and the summary last.
    """
    calls = [(r["frame_index"], 0, "write_phase", (r["frame_index"], r["phase"], r.get("note", ""))) for r in episode.phase_events]
    calls += [(r["frame_index"], 0, "write_plan", (r["frame_index"], r["plan"])) for r in episode.plans]
    calls += [(r["frame_index"], 0, "write_transition", (r["frame_index"], r["waypoint_index"], r["phase"], r["transition"])) for r in episode.transitions]
    calls += [(r["frame_index"], 0, "write_decision", (r["frame_index"], r["kind"], r["details"])) for r in decisions]
    calls += [(f.index, 1, "write_frame", (f,)) for f in frames_of(episode)]
    for _, _, name, args in sorted(calls, key=lambda c: (c[0], c[1])):
        getattr(writer, name)(*args)
    writer.write_summary(int(episode.summary["frames"]), episode.summary)


def evaluated_decisions(episode: EpisodeData) -> list[dict]:
    """Decisions an evaluator could have made in this episode: at the waypoint of its first
    unexpected transition (else the middle one), a predicted failure, an initiation sample
    where the expert's skill began, a hand-over to the skill and a re-plan."""
    unexpected = [r for r in episode.transitions if r["transition"]["label"] != "expected"]
    record = unexpected[0] if unexpected else episode.transitions[len(episode.transitions) // 2]
    waypoint = int(record["waypoint_index"])
    start = int(np.flatnonzero(episode.waypoint_index == waypoint)[0])
    skill = [e["frame_index"] for e in episode.phase_events if e["phase"] == "expert_skill"]
    at = min(skill[0] if skill else start, episode.n_frames - 1)
    pose = {"pos": [float(v) for v in episode.state[at, :3]], "quat": [float(v) for v in episode.state[at, 3:7]]}
    return [
        {"frame_index": start, "kind": "predicted_failure", "details": {"waypoint": waypoint, "probability": 0.83, "std": 0.07}},
        {"frame_index": start, "kind": "initiation_sample", "details": {"pose": pose}},
        {"frame_index": start, "kind": "handover", "details": {"to": "skill", "reason": "predicted_failure", "waypoint": waypoint}},
        {"frame_index": start + 1, "kind": "replan", "details": {"to": "initiation_sample", "reason": "reach the skill's start", "waypoint": waypoint}},
    ]


def write_with_decisions(episode: EpisodeData, path: Path, decisions: list[dict]) -> Path:
    """Write ``episode`` again to ``path``, with ``decisions`` added through ``EpisodeWriter.write_decision``."""
    from patchdata.viewer.episode_log import episode_fps

    with EpisodeWriter(path, fps=episode_fps(episode), metadata=episode.metadata, attachments=episode.attachments) as writer:
        replay(writer, episode, decisions)
    return path
