"""Stream episodes to a Rerun viewer while they are recorded (``patchdata record --viz``).

A :class:`LiveViewer` is only an address (the viewer's gRPC URL), so it pickles into the
recorder's worker processes; every episode opens its own recording on it
(:meth:`LiveViewer.start_episode`), logged one frame at a time with the same entities as
:mod:`patchdata.viewer.episode_log` writes for a finished episode, so the same blueprint
shows both. The recorder hooks in through :meth:`LiveViewer.tee`, which wraps the episode's
MCAP writer: every ``write_*`` call goes to the file and to the viewer.

Usage::

    viewer = LiveViewer.spawn()                      # needs a display; or LiveViewer.connect(url)
    live = viewer.start_episode({"episode": 0, "trial": 0, "task": "shape-insertion-v0"}, fps=20)
    live.log_frame(frame)                            # a patchdata.dataset.mcap_episode.Frame
    live.log_transition(frame_index, waypoint_index, phase, transition_dict)
    live.log_phase(frame_index, "expert_reset")
    live.log_decision(frame_index, "handover", {"to": "skill", "reason": "...", "waypoint": 12})
    live.log_summary(frame_index, summary)           # ends the episode's recording

    writer = viewer.tee(EpisodeWriter(...), metadata)  # what EpisodeRunner does with viewer=...
"""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from patchdata.dataset.mcap_episode import Frame
from patchdata.viewer import entities as E

DEFAULT_PORT = 9876
DEFAULT_URL = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"


class ViewerUnavailable(Exception):
    """No viewer can be shown or reached; the message says why and what to do instead."""


def display_available() -> bool:
    """Whether a native viewer window can be opened here (a display on Linux; always on macOS/Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


NO_DISPLAY = "no display to show a Rerun viewer on (DISPLAY and WAYLAND_DISPLAY are unset); {instead}"


def rerun_executable() -> str:
    """The ``rerun`` binary of this environment (next to the Python interpreter), else from PATH."""
    candidate = Path(sys.executable).parent / "rerun"
    return str(candidate) if candidate.exists() else "rerun"


def spawn_viewer(port: int = DEFAULT_PORT, instead: str = "write a file with --save FILE.rrd instead") -> str:
    """Start a native viewer listening on ``port`` and return its URL; ViewerUnavailable without a display."""
    if not display_available():
        raise ViewerUnavailable(NO_DISPLAY.format(instead=instead))
    import rerun as rr

    # rr.spawn checks that a recording is enabled before it starts the viewer; with no
    # global recording (patchdata makes one per episode) it needs one to ask.
    # The viewer inherits this terminal: keep its start-up chatter (software rasterizer,
    # fonts, ...) out of it unless the user asked for a log level.
    probe = rr.RecordingStream(E.APPLICATION_ID)
    saved = os.environ.get("RUST_LOG")
    os.environ["RUST_LOG"] = saved or "error"
    try:
        rr.spawn(port=port, connect=False, executable_path=rerun_executable(), hide_welcome_screen=True, recording=probe)
    except (RuntimeError, OSError) as exc:
        raise ViewerUnavailable(f"could not start a Rerun viewer ({exc}); {instead}") from None
    finally:
        if saved is None:
            del os.environ["RUST_LOG"]
    return f"rerun+http://127.0.0.1:{port}/proxy"


def check_viewer_url(url: str) -> str:
    """Check that ``url`` is a Rerun gRPC URL with a viewer listening; returns it or raises ViewerUnavailable."""
    parsed = urlparse(url)
    if parsed.scheme not in ("rerun", "rerun+http", "rerun+https") or not parsed.hostname:
        raise ViewerUnavailable(f"{url!r} is not a Rerun viewer URL; use the form {DEFAULT_URL}")
    port = parsed.port or (443 if parsed.scheme == "rerun+https" else DEFAULT_PORT)
    try:
        with socket.create_connection((parsed.hostname, port), timeout=2.0):
            pass
    except OSError as exc:
        raise ViewerUnavailable(f"no Rerun viewer answers at {url} ({exc.strerror or exc}); start one there with `rerun`, or check the host and port") from None
    return url


class LiveViewer:
    """A viewer to stream episodes to, by URL; cheap to copy into worker processes."""

    def __init__(self, url: str = DEFAULT_URL) -> None:
        self.url = url

    @classmethod
    def spawn(cls, port: int = DEFAULT_PORT) -> "LiveViewer":
        """Spawn a native viewer (ViewerUnavailable without a display) and stream to it."""
        instead = (
            "record without --viz and look at the episodes afterwards with `patchdata view DIR --save FILE.rrd`, "
            "or pass --viz URL to stream to a viewer running where there is a display"
        )
        return cls(spawn_viewer(port, instead=instead))

    @classmethod
    def connect(cls, url: str) -> "LiveViewer":
        """Stream to a viewer already listening at ``url`` (checked now)."""
        return cls(check_viewer_url(url))

    def start_episode(self, metadata: dict, fps: int) -> "LiveEpisode":
        """Open a new recording for one episode on this viewer."""
        from patchdata.viewer.blueprint import episode_blueprint
        from patchdata.viewer.episode_log import new_recording

        rec = new_recording(metadata=metadata)
        rec.connect_grpc(self.url, default_blueprint=episode_blueprint(fps=fps))
        return LiveEpisode(rec, metadata, fps)

    def tee(self, writer, metadata: dict) -> "TeeWriter":
        """Wrap an EpisodeWriter so that each of its writes also goes to a new live recording."""
        return TeeWriter(writer, self.start_episode(metadata, writer.fps))

    def __repr__(self) -> str:
        return f"LiveViewer({self.url!r})"


class LiveEpisode:
    """One episode's recording, logged frame by frame as the recorder produces it."""

    def __init__(self, rec, metadata: dict, fps: int, robot: bool = True) -> None:
        """``robot=False`` leaves out the robot layer (as ``log_episode(..., robot=False)`` does)."""
        import rerun as rr

        from patchdata.viewer.episode_log import episode_markdown, log_series_styles
        from patchdata.viewer.robot_log import LiveRobot
        from patchdata.viewer.scene import log_world

        self._rr = rr
        self.rec = rec
        self.metadata = dict(metadata)
        self.fps = fps
        self._frames_seen: set[str] = set()
        self._last_eef: np.ndarray | None = None
        self._plan: dict | None = None
        log_world(rec, str(metadata.get("task", "")))
        log_series_styles(rec)
        self.robot = LiveRobot(rec) if robot else None
        rec.log(E.EPISODE_INFO, rr.TextDocument(episode_markdown(self.metadata), media_type=rr.MediaType.MARKDOWN), static=True)

    def _at(self, frame_index: int) -> None:
        from patchdata.viewer.episode_log import set_frame_time

        set_frame_time(self.rec, frame_index, self.fps)

    def log_frame(self, frame: Frame) -> None:
        """Log one control step: images, transforms, the robot, trail, actions, contact, phase, driver."""
        from patchdata.viewer.episode_log import trail_segment
        from patchdata.viewer.scene import log_frame_geometry

        rr, rec = self._rr, self.rec
        new = [name for name in frame.poses if name not in self._frames_seen]
        if new:
            log_frame_geometry(rec, new)
            self._frames_seen.update(new)
        self._at(frame.index)
        for camera, image in frame.images.items():
            rec.log(E.camera_entity(camera), rr.Image(image))
        for name, (pos, quat) in frame.poses.items():
            rec.log(E.frame_entity(name), rr.Transform3D(translation=np.asarray(pos, dtype=float), quaternion=np.asarray(quat, dtype=float)))
        eef = np.asarray(frame.eef_pos, dtype=np.float32)
        previous = eef if self._last_eef is None else self._last_eef
        rec.log(E.TRAJECTORY, rr.LineStrips3D([trail_segment(previous, eef)], colors=[E.phase_color(frame.phase)], radii=0.0015))
        self._last_eef = eef
        for dim, k in E.ACTION_DIMS:
            rec.log(E.action_entity(dim), rr.Scalars([float(frame.intended[k]), float(frame.executed[k])]))
        rec.log(E.CONTACT, rr.Scalars(float(bool(frame.contact))))
        rec.log(E.PHASE, rr.Scalars(float(E.PHASE_CODES.get(frame.phase, -1))))
        rec.log(E.DRIVER, rr.Scalars(float(E.driver_code(frame.phase))))
        if self.robot is not None:
            self.robot.log_frame(frame)

    def log_phase(self, frame_index: int, phase: str, note: str = "") -> None:
        """Log a phase change (plan, expert_reset, expert_skill, done)."""
        from patchdata.viewer.episode_log import log_phase_event

        self._at(frame_index)
        log_phase_event(self.rec, phase, note)

    def log_plan(self, frame_index: int, plan: dict) -> None:
        """Log the plan's waypoints and the model's grip-site path; the ghost follows it from now on."""
        from patchdata.viewer.episode_log import log_plan

        self._at(frame_index)
        log_plan(self.rec, plan)
        if self.robot is not None:
            self.robot.log_plan(frame_index, plan)
        self._plan = plan

    def log_transition(self, frame_index: int, waypoint_index: int, phase: str, transition: dict) -> None:
        """Log one labelled plan transition (its marker and reason when unexpected)."""
        from patchdata.viewer.episode_log import log_transition

        self._at(frame_index)
        record = {"frame_index": frame_index, "waypoint_index": waypoint_index, "phase": phase, "transition": transition}
        log_transition(self.rec, record)
        if self.robot is not None:
            self.robot.log_transition(record)

    def log_decision(self, frame_index: int, kind: str, details: dict) -> None:
        """Log a controller's decision (its event line and marker; see :mod:`patchdata.viewer.decision_log`)."""
        from patchdata.viewer.decision_log import log_decision

        self._at(frame_index)
        eef = self._last_eef if self._last_eef is not None else np.zeros(3)
        log_decision(self.rec, {"frame_index": frame_index, "kind": kind, "details": details}, self._plan, eef)

    def log_summary(self, frame_index: int, summary: dict) -> None:
        """Log the outcome, update the episode text and name, and flush the recording."""
        from patchdata.viewer.episode_log import episode_markdown, log_outcome, recording_name

        rr, rec = self._rr, self.rec
        self._at(frame_index)
        log_outcome(rec, summary)
        rec.log(E.EPISODE_INFO, rr.TextDocument(episode_markdown(self.metadata, summary), media_type=rr.MediaType.MARKDOWN), static=True)
        rec.send_recording_name(recording_name(self.metadata, summary))

    def close(self) -> None:
        """Flush and disconnect the recording; a viewer gone away is reported, not raised."""
        try:
            self.rec.flush()
        except RuntimeError as exc:  # the viewer was closed or never reached: keep recording
            print(f"patchdata: the live viewer did not receive episode {self.metadata.get('episode')} ({exc}); the MCAP file is complete", file=sys.stderr)
        self.rec.disconnect()


class TeeWriter:
    """An EpisodeWriter look-alike that writes to the file and to a live recording."""

    def __init__(self, writer, live: LiveEpisode) -> None:
        self.writer = writer
        self.live = live
        self.fps = writer.fps
        self.path = writer.path

    def write_frame(self, frame: Frame) -> None:
        """Write and stream one control step."""
        self.writer.write_frame(frame)
        self.live.log_frame(frame)

    def write_phase(self, frame_index: int, phase: str, note: str = "") -> None:
        """Write and stream a phase change."""
        self.writer.write_phase(frame_index, phase, note)
        self.live.log_phase(frame_index, phase, note)

    def write_plan(self, frame_index: int, plan: dict) -> None:
        """Write and stream the plan."""
        self.writer.write_plan(frame_index, plan)
        self.live.log_plan(frame_index, plan)

    def write_transition(self, frame_index: int, waypoint_index: int, phase: str, transition: dict) -> None:
        """Write and stream one labelled transition."""
        self.writer.write_transition(frame_index, waypoint_index, phase, transition)
        self.live.log_transition(frame_index, waypoint_index, phase, transition)

    def write_decision(self, frame_index: int, kind: str, details: dict) -> None:
        """Write and stream a controller's decision."""
        self.writer.write_decision(frame_index, kind, details)
        self.live.log_decision(frame_index, kind, details)

    def write_summary(self, frame_index: int, summary: dict) -> None:
        """Write the summary and end the live recording."""
        self.writer.write_summary(frame_index, summary)
        self.live.log_summary(frame_index, summary)
        self.live.close()
