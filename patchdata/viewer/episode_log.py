"""Log a whole recorded episode into Rerun as columns (``rr.send_columns``), not row by row.

An episode read from its MCAP file (:func:`patchdata.dataset.mcap_episode.read_episode`) is
known in advance, so every per-frame stream -- camera images (the PNG bytes as they are
stored, no decoding), transforms, the robot's link poses (:mod:`patchdata.viewer.robot_log`),
the end-effector trail, actions, contact, phase, driver -- goes to Rerun in one ``send_columns`` call
per entity, and the per-transition and per-decision streams in one call each. Only the static scene and a handful of phase events use ``log``. The entity layout is
in :mod:`patchdata.viewer.entities`; ``benchmarks/view_speed.py`` measures the gain over a
per-value logging loop.

Usage::

    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.viewer.episode_log import log_episode, new_recording, save_episode

    episode = read_episode("DIR/episodes/episode_000000.mcap")
    save_episode(episode, "episode_000000.rrd")      # a file with the default blueprint

    rec = new_recording(episode)                     # or any sink: spawn, connect_grpc ...
    rec.connect_grpc("rerun+http://127.0.0.1:9876/proxy")
    log_episode(rec, episode)
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from patchdata.dataset.mcap_episode import EpisodeData
from patchdata.viewer import entities as E
from patchdata.viewer.blueprint import episode_blueprint
from patchdata.viewer.decision_log import log_decisions
from patchdata.viewer.robot_log import log_robot
from patchdata.viewer.scene import log_frame_geometry, log_world

DEFAULT_FPS = 20
"""Control rate of the tasks (TaskConfig.control_freq) when a file does not say."""


def episode_fps(episode: EpisodeData) -> int:
    """The control rate the episode was recorded at (from its config attachment)."""
    try:
        config = json.loads(episode.attachments["config.json"])
        return int(config["task"]["control_freq"])
    except (KeyError, TypeError, ValueError):
        return DEFAULT_FPS


def recording_name(metadata: dict, summary: dict | None = None) -> str:
    """A recording's display name: episode, trial and (when known) outcome."""
    name = f"episode {int(metadata.get('episode', 0)):06d} · trial {metadata.get('trial', '?')}"
    if summary and summary.get("outcome"):
        name += f" · {summary['outcome']}"
    return name


def new_recording(episode: EpisodeData | None = None, metadata: dict | None = None) -> rr.RecordingStream:
    """A fresh recording for one episode (application ``patchdata``, a new recording id)."""
    rec = rr.RecordingStream(E.APPLICATION_ID, recording_id=uuid.uuid4())
    meta = metadata if metadata is not None else (episode.metadata if episode is not None else {})
    rec.send_recording_name(recording_name(meta, episode.summary if episode is not None else None))
    return rec


def episode_markdown(metadata: dict, summary: dict | None = None) -> str:
    """Markdown for the ``episode`` text document: metadata, then outcome and counts."""
    lines = [f"## Episode {metadata.get('episode', '?')}", "", str(metadata.get("description", "")), ""]
    if summary:
        outcome = summary.get("outcome", "?")
        lines += [f"**Outcome: {outcome}** ({summary.get('reason', '')})", ""]
    lines += ["| field | value |", "|---|---|"]
    for key in ("task", "trial", "seed", "mode"):
        if key in metadata:
            lines.append(f"| {key} | {metadata[key]} |")
    if summary:
        for key in ("frames", "transitions", "unexpected", "demo", "status", "no_plan"):
            if key in summary:
                lines.append(f"| {key} | {summary[key]} |")
        for key, value in (summary.get("details") or {}).items():
            lines.append(f"| {key} | {value} |")
    return "\n".join(lines) + "\n"


def _indexes(frames: np.ndarray, fps: int) -> list[rr.TimeColumn]:
    frames = np.asarray(frames, dtype=np.int64)
    return [rr.TimeColumn(E.TIMELINE_FRAME, sequence=frames), rr.TimeColumn(E.TIMELINE_TIME, duration=frames / float(fps))]


def set_frame_time(rec: rr.RecordingStream, frame_index: int, fps: int) -> None:
    """Point both timelines of ``rec`` at frame ``frame_index``."""
    rec.set_time(E.TIMELINE_FRAME, sequence=int(frame_index))
    rec.set_time(E.TIMELINE_TIME, duration=frame_index / float(fps))


def log_series_styles(rec: rr.RecordingStream) -> None:
    """Static names, colours and markers of the time series (shared with the live logger)."""
    shades = {
        "dx": ((220, 50, 50), (250, 160, 150)),
        "dy": ((40, 160, 60), (150, 220, 150)),
        "dz": ((50, 90, 220), (150, 180, 250)),
        "gripper": ((120, 60, 180), (200, 160, 230)),
    }
    for dim, _ in E.ACTION_DIMS:
        strong, light = shades[dim]
        rec.log(E.action_entity(dim), rr.SeriesLines(names=[f"{dim} intended", f"{dim} executed"], colors=[strong, light], widths=[2.0, 1.0]), static=True)
    rec.log(E.CONTACT, rr.SeriesLines(names="contact", colors=[(230, 120, 20)], widths=1.5), static=True)
    rec.log(E.PHASE, rr.SeriesLines(names=f"phase ({', '.join(f'{c} {p}' for p, c in E.PHASE_CODES.items())})", colors=[(90, 90, 90)], widths=1.5), static=True)
    rec.log(
        E.DRIVER,
        rr.SeriesLines(names=f"driver ({', '.join(f'{c} {d}' for c, d in enumerate(E.DRIVERS))})", colors=[E.phase_color("expert_takeover")], widths=2.5),
        static=True,
    )
    rec.log(
        E.FAILURE_PROBABILITY,
        rr.SeriesPoints(names="predicted failure probability", colors=[E.decision_color("predicted_failure")], markers="diamond", marker_sizes=6.0),
        static=True,
    )
    rec.log(
        f"{E.TRANSITION_SERIES}/error",
        rr.SeriesPoints(names="|error| / sigma (position)", colors=[(60, 160, 220)], markers="circle", marker_sizes=3.0),
        static=True,
    )
    rec.log(f"{E.TRANSITION_SERIES}/bound", rr.SeriesLines(names="bound", colors=[(120, 120, 120)], widths=1.0), static=True)
    rec.log(
        f"{E.TRANSITION_SERIES}/unexpected", rr.SeriesPoints(names="unexpected", colors=[E.UNEXPECTED_COLOR], markers="cross", marker_sizes=8.0), static=True
    )


def transition_text(record: dict) -> str:
    """One line describing a logged transition (``/transition`` message)."""
    t = record["transition"]
    return (
        f"waypoint {record['waypoint_index']} ({record['phase']}): {t['label']}, reason {t['reason']}; "
        f"position error {1000 * t['error_pos_m']:.1f} mm, sigma {1000 * t['sigma_pos_m']:.1f} mm, "
        f"rotation error {t['error_rot']:.4f} (sigma {t['sigma_rot']:.4f})"
    )


def log_episode(rec: rr.RecordingStream, episode: EpisodeData, fps: int | None = None, robot: bool = True) -> None:
    """Log a recorded episode into ``rec``, every per-frame stream as one column.

    ``robot=False`` leaves out the robot layer (``world/robot``, ``world/plan/grip_path``).
    """
    fps = fps or episode_fps(episode)
    n = episode.n_frames
    frames = np.arange(n)
    index = _indexes(frames, fps)
    meta = episode.metadata

    log_world(rec, meta.get("task", ""))
    rec.log(E.EPISODE_INFO, rr.TextDocument(episode_markdown(meta, episode.summary), media_type=rr.MediaType.MARKDOWN), static=True)
    log_series_styles(rec)

    for camera, blobs in episode.images.items():
        if blobs:
            rec.send_columns(E.camera_entity(camera), index, rr.EncodedImage.columns(blob=blobs, media_type=["image/png"] * len(blobs)))

    _log_transforms(rec, episode, fps)
    if n:
        _log_trajectory(rec, episode, index)
        for dim, k in E.ACTION_DIMS:
            pair = np.stack([episode.intended[:, k], episode.executed[:, k]], axis=1).astype(np.float64)
            rec.send_columns(E.action_entity(dim), index, rr.Scalars.columns(scalars=pair))
        rec.send_columns(E.CONTACT, index, rr.Scalars.columns(scalars=episode.contact.astype(np.float64)))
        codes = np.array([E.PHASE_CODES.get(p, -1) for p in episode.phase], dtype=np.float64)
        rec.send_columns(E.PHASE, index, rr.Scalars.columns(scalars=codes))
        drivers = np.array([E.driver_code(p) for p in episode.phase], dtype=np.float64)
        rec.send_columns(E.DRIVER, index, rr.Scalars.columns(scalars=drivers))

    _log_plans(rec, episode.plans, fps)
    _log_transitions(rec, episode.transitions, fps)
    _log_events(rec, episode, fps)
    if robot:
        log_robot(rec, episode, fps)
    log_decisions(rec, episode, fps)


def _log_transforms(rec: rr.RecordingStream, episode: EpisodeData, fps: int) -> None:
    names: dict[str, None] = {}
    for tfs in episode.transforms:
        names.update(dict.fromkeys(tfs))
    log_frame_geometry(rec, names)
    for name in names:
        rows = [i for i, tfs in enumerate(episode.transforms) if name in tfs]
        pos = np.array([episode.transforms[i][name][0] for i in rows], dtype=np.float64)
        quat = np.array([episode.transforms[i][name][1] for i in rows], dtype=np.float64)
        rec.send_columns(E.frame_entity(name), _indexes(np.array(rows), fps), rr.Transform3D.columns(translation=pos, quaternion=quat))


def trail_segment(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """The trail segment drawn at a frame: from the previous end-effector position to this one."""
    return np.stack([previous, current]).astype(np.float32)


def _log_trajectory(rec: rr.RecordingStream, episode: EpisodeData, index: list[rr.TimeColumn]) -> None:
    pos = episode.state[:, :3].astype(np.float32)
    previous = np.concatenate([pos[:1], pos[:-1]])
    strips = np.stack([previous, pos], axis=1)
    colors = np.array([E.phase_color(p) for p in episode.phase], dtype=np.uint8)
    rec.send_columns(E.TRAJECTORY, index, rr.LineStrips3D.columns(strips=strips, colors=colors, radii=np.full(len(pos), 0.0015, dtype=np.float32)))


def _plan_points(plan: dict) -> tuple[list, list[str]]:
    waypoints = plan.get("waypoints", [])
    return [wp["target"]["pos"] for wp in waypoints], [f"{wp['index']} {wp['phase']}" for wp in waypoints]


PLAN_COLOR = (180, 180, 255)


def _log_plans(rec: rr.RecordingStream, records: list[dict], fps: int) -> None:
    plans = [(r["frame_index"], *_plan_points(r["plan"])) for r in records]
    plans = [p for p in plans if p[1]]
    if not plans:
        return
    index = _indexes(np.array([p[0] for p in plans]), fps)
    lengths = [len(p[1]) for p in plans]
    points = np.array([xyz for p in plans for xyz in p[1]], dtype=np.float64)
    labels = [label for p in plans for label in p[2]]
    columns = rr.Points3D.columns(
        positions=points,
        labels=labels,
        show_labels=[False] * len(points),
        radii=np.full(len(points), 0.003),
        colors=np.array([PLAN_COLOR] * len(points), dtype=np.uint8),
    )
    rec.send_columns(E.PLAN_WAYPOINTS, index, columns.partition(lengths))
    rec.send_columns(
        f"{E.PLAN_WAYPOINTS}/path",
        index,
        rr.LineStrips3D.columns(strips=[p[1] for p in plans], radii=np.full(len(plans), 0.001), colors=np.array([PLAN_COLOR] * len(plans), dtype=np.uint8)),
    )


def _log_events(rec: rr.RecordingStream, episode: EpisodeData, fps: int) -> None:
    events = episode.phase_events
    if events:
        rec.send_columns(
            f"{E.EVENTS}/phases",
            _indexes(np.array([e["frame_index"] for e in events]), fps),
            rr.TextLog.columns(text=[phase_text(e["phase"], e.get("note", "")) for e in events], level=["INFO"] * len(events)),
        )
    if episode.summary:
        frame = np.array([int(episode.summary.get("frames", episode.n_frames))])
        text, level = outcome_text(episode.summary)
        rec.send_columns(f"{E.EVENTS}/outcome", _indexes(frame, fps), rr.TextLog.columns(text=[text], level=[level]))


def log_plan(rec: rr.RecordingStream, plan: dict) -> None:
    """Log a plan's waypoint targets (at the current time), labelled by index and phase."""
    targets, labels = _plan_points(plan)
    if not targets:
        return
    rec.log(E.PLAN_WAYPOINTS, rr.Points3D(targets, radii=0.003, colors=[PLAN_COLOR], labels=labels, show_labels=False))
    rec.log(f"{E.PLAN_WAYPOINTS}/path", rr.LineStrips3D([targets], radii=0.001, colors=[PLAN_COLOR]))


def _log_transitions(rec: rr.RecordingStream, records: list[dict], fps: int) -> None:
    if not records:
        return
    frames = np.array([r["frame_index"] for r in records])
    t = [r["transition"] for r in records]
    unexpected = np.array([x["label"] != "expected" for x in t])
    expected_pos = np.array([x["expected"]["pos"] for x in t], dtype=np.float64)
    observed_pos = np.array([x["observed"]["pos"] for x in t], dtype=np.float64)
    radius = np.array([x["bound_z"] * x["sigma_pos_m"] for x in t], dtype=np.float64)
    colors = np.array([E.UNEXPECTED_COLOR if u else E.EXPECTED_COLOR for u in unexpected], dtype=np.uint8)
    sphere_colors = np.array([E.UNEXPECTED_COLOR + (255,) if u else E.CONFIDENCE_COLOR for u in unexpected], dtype=np.uint8)
    index = _indexes(frames, fps)
    labels = [f"waypoint {r['waypoint_index']} ({r['phase']})" for r in records]
    rec.send_columns(
        E.TRANSITION_EXPECTED,
        index,
        rr.Ellipsoids3D.columns(
            centers=expected_pos,
            half_sizes=np.repeat(radius[:, None], 3, axis=1),
            colors=sphere_colors,
            line_radii=np.full(len(t), 0.0005, dtype=np.float32),
            labels=labels,
            show_labels=[False] * len(labels),
        ),
    )
    rec.send_columns(E.TRANSITION_OBSERVED, index, rr.Points3D.columns(positions=observed_pos, colors=colors, radii=np.full(len(t), 0.003)))
    rec.send_columns(f"{E.TRANSITION_OBSERVED}/error", index, rr.LineStrips3D.columns(strips=np.stack([expected_pos, observed_pos], axis=1), colors=colors))
    z = np.array([x["error_pos_m"] / max(x["sigma_pos_m"], 1e-12) for x in t], dtype=np.float64)
    rec.send_columns(f"{E.TRANSITION_SERIES}/error", index, rr.Scalars.columns(scalars=z))
    rec.send_columns(f"{E.TRANSITION_SERIES}/bound", index, rr.Scalars.columns(scalars=np.array([x["bound_z"] for x in t], dtype=np.float64)))
    texts = [transition_text(r) for r in records]
    ok = ~unexpected
    if ok.any():
        rec.send_columns(
            f"{E.EVENTS}/transitions", _indexes(frames[ok], fps), rr.TextLog.columns(text=[s for s, k in zip(texts, ok) if k], level=["INFO"] * int(ok.sum()))
        )
    if unexpected.any():
        u_index = _indexes(frames[unexpected], fps)
        rec.send_columns(
            E.EVENTS_UNEXPECTED, u_index, rr.TextLog.columns(text=[s for s, k in zip(texts, unexpected) if k], level=["WARN"] * int(unexpected.sum()))
        )
        reasons = [f"waypoint {r['waypoint_index']}: {x['reason']}" for r, x, k in zip(records, t, unexpected) if k]
        rec.send_columns(
            E.TRANSITION_UNEXPECTED,
            u_index,
            rr.Points3D.columns(
                positions=observed_pos[unexpected],
                labels=reasons,
                colors=np.array([E.UNEXPECTED_COLOR] * len(reasons), dtype=np.uint8),
                radii=np.full(len(reasons), 0.008),
            ),
        )
        rec.send_columns(f"{E.TRANSITION_SERIES}/unexpected", u_index, rr.Scalars.columns(scalars=z[unexpected]))


def log_transition(rec: rr.RecordingStream, record: dict) -> None:
    """Log one transition at the current time (the live logger's per-row counterpart)."""
    t = record["transition"]
    bad = t["label"] != "expected"
    color = E.UNEXPECTED_COLOR if bad else E.EXPECTED_COLOR
    exp, obs = t["expected"]["pos"], t["observed"]["pos"]
    r = t["bound_z"] * t["sigma_pos_m"]
    sphere = E.UNEXPECTED_COLOR + (255,) if bad else E.CONFIDENCE_COLOR
    rec.log(
        E.TRANSITION_EXPECTED,
        rr.Ellipsoids3D(
            centers=[exp],
            half_sizes=[[r, r, r]],
            colors=[sphere],
            line_radii=0.0005,
            labels=[f"waypoint {record['waypoint_index']} ({record['phase']})"],
            show_labels=False,
        ),
    )
    rec.log(E.TRANSITION_OBSERVED, rr.Points3D([obs], colors=[color], radii=0.003))
    rec.log(f"{E.TRANSITION_OBSERVED}/error", rr.LineStrips3D([[exp, obs]], colors=[color]))
    z = t["error_pos_m"] / max(t["sigma_pos_m"], 1e-12)
    rec.log(f"{E.TRANSITION_SERIES}/error", rr.Scalars(z))
    rec.log(f"{E.TRANSITION_SERIES}/bound", rr.Scalars(t["bound_z"]))
    if bad:
        rec.log(E.EVENTS_UNEXPECTED, rr.TextLog(transition_text(record), level="WARN"))
        rec.log(E.TRANSITION_UNEXPECTED, rr.Points3D([obs], labels=[f"waypoint {record['waypoint_index']}: {t['reason']}"], colors=[color], radii=0.008))
        rec.log(f"{E.TRANSITION_SERIES}/unexpected", rr.Scalars(z))
    else:
        rec.log(f"{E.EVENTS}/transitions", rr.TextLog(transition_text(record), level="INFO"))


def phase_text(phase: str, note: str = "") -> str:
    """The event-log line of a phase change."""
    return f"phase {phase}" + (f": {note}" if note else "")


def outcome_text(summary: dict) -> tuple[str, str]:
    """The event-log line of the outcome, and its level (WARN unless a success)."""
    outcome = summary.get("outcome", "?")
    text = f"outcome {outcome} ({summary.get('reason', '')}): {summary.get('transitions', 0)} transitions, {summary.get('unexpected', 0)} unexpected, demo {summary.get('demo')}"
    return text, "INFO" if outcome == "success" else "WARN"


def log_phase_event(rec: rr.RecordingStream, phase: str, note: str = "") -> None:
    """Log a phase change (at the current time) to the event log."""
    rec.log(f"{E.EVENTS}/phases", rr.TextLog(phase_text(phase, note), level="INFO"))


def log_outcome(rec: rr.RecordingStream, summary: dict) -> None:
    """Log the episode's outcome (at the current time) to the event log."""
    text, level = outcome_text(summary)
    rec.log(f"{E.EVENTS}/outcome", rr.TextLog(text, level=level))


def camera_order(cameras) -> list[str]:
    """The task cameras first, in their usual order (overhead, angled), then any others."""
    from patchdata.spaces import CAMERAS

    names = list(cameras)
    return [c for c in CAMERAS if c in names or not names] + [c for c in names if c not in CAMERAS]


def save_episode(episode: EpisodeData, path: str | Path, fps: int | None = None) -> Path:
    """Write one episode to an ``.rrd`` file with the default blueprint; returns the path."""
    path = Path(path)
    rec = new_recording(episode)
    rec.save(path, default_blueprint=episode_blueprint(camera_order(episode.images), episode_fps(episode)))
    log_episode(rec, episode, fps)
    rec.flush()
    rec.disconnect()
    return path
