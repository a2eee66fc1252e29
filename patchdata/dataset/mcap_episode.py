"""One episode, one MCAP file: writing it while the episode runs, reading it back.

The file is written as ``episode_NNNNNN.mcap.partial`` and renamed to ``.mcap`` only once
the episode's summary is written and the file is closed, so a recorder killed at any moment
leaves every finished episode intact and at most one ``.partial`` file behind.

Images, transforms and poses use Foxglove's protobuf schemas (``foxglove.CompressedImage``,
``foxglove.FrameTransforms``) so Foxglove and ``rerun mcap convert`` decode them; the
project's own messages are JSON with JSON schemas (:mod:`patchdata.dataset.schema`). Log times are
simulation time: frame ``i`` is at ``i / fps`` seconds.

Usage::

    with EpisodeWriter(path, fps=20, metadata={...}, attachments={"config.json": b"..."}) as w:
        w.write_frame(frame)
        w.write_transition(...)
        w.write_summary({...})
    episode = read_episode(path)
    episode.state.shape, len(episode.transitions)
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from patchdata.dataset import schema
from patchdata.dataset.versions import EPISODE_SCHEMA_METADATA, check_readable, require_readable_session
from patchdata.spaces import ACTION_NAMES, STATE_NAMES

PARTIAL_SUFFIX = ".partial"


class DamagedEpisodeError(Exception):
    """An episode file cannot be read; the message names the file and the fix."""


@dataclass
class Frame:
    """What is logged at one control step: the observation before the action, and the action."""

    index: int
    images: dict[str, np.ndarray]
    state: np.ndarray
    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper_width: float
    contact: bool
    force: np.ndarray
    joint_pos: np.ndarray
    intended: np.ndarray
    executed: np.ndarray
    phase: str
    waypoint_index: int
    anomaly: bool
    sim_state: np.ndarray
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """Frame name -> (position, quaternion xyzw) in the world frame, for /tf."""
    commanded_pos: np.ndarray | None = None
    """The arm controller's setpoint before the action (world frame), when known."""


def _ns(frame_index: int, fps: int) -> int:
    return int(round(frame_index * 1e9 / fps))


class EpisodeWriter:
    """Writes one episode's MCAP file (see the module docstring)."""

    def __init__(self, path: Path, fps: int, metadata: dict[str, str], attachments: dict[str, bytes] | None = None) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.fps = fps
        self._file = open(self.partial, "wb")
        self._closed = False
        try:
            self._start(metadata, attachments or {})
        except BaseException:
            self._closed = True
            self._discard()  # e.g. the disk filled while writing the header
            raise

    def _start(self, metadata: dict[str, str], attachments: dict[str, bytes]) -> None:
        from mcap.writer import CompressionType, Writer

        # enable_data_crcs: a CRC over the whole data section (off by default in mcap), so that,
        # with the chunk and summary CRCs, every byte of the file is covered
        self._writer = Writer(self._file, compression=CompressionType.ZSTD, enable_data_crcs=True)
        self._writer.start(profile="", library="patchdata")
        self._channels: dict[str, int] = {}
        self._register_protobuf()
        for topic, schema_name in schema.TOPIC_SCHEMA.items():
            sid = self._writer.register_schema(schema_name, "jsonschema", json.dumps(schema.JSON_SCHEMAS[schema_name]).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        self._writer.add_metadata("episode", {k: str(v) for k, v in metadata.items()})
        self._writer.add_metadata(EPISODE_SCHEMA_METADATA, {"version": schema.SCHEMA_VERSION})
        for name, data in attachments.items():
            self._writer.add_attachment(0, 0, name, "application/json", data)

    def _register_protobuf(self) -> None:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
        from mcap_protobuf.schema import build_file_descriptor_set

        def register(cls) -> int:
            data = build_file_descriptor_set(cls).SerializeToString()
            return self._writer.register_schema(cls.DESCRIPTOR.full_name, "protobuf", data)

        image_sid = register(CompressedImage)
        tf_sid = register(FrameTransforms)
        from patchdata.spaces import CAMERAS

        for camera in CAMERAS:
            topic = schema.TOPIC_IMAGE.format(camera=camera)
            self._channels[topic] = self._writer.register_channel(topic, "protobuf", image_sid)
        self._channels[schema.TOPIC_TF] = self._writer.register_channel(schema.TOPIC_TF, "protobuf", tf_sid)

    def _json(self, topic: str, frame_index: int, payload: dict) -> None:
        t = _ns(frame_index, self.fps)
        self._writer.add_message(self._channels[topic], log_time=t, data=json.dumps(payload).encode(), publish_time=t)

    def write_frame(self, frame: Frame) -> None:
        """Log one control step: images, transforms, robot state, actions, simulator state."""
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
        from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
        from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

        t = _ns(frame.index, self.fps)
        for camera, image in frame.images.items():
            ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
            if not ok:
                raise RuntimeError(f"PNG encoding failed for camera {camera}")
            msg = CompressedImage(frame_id=camera, data=png.tobytes(), format="png")
            msg.timestamp.FromNanoseconds(t)
            self._writer.add_message(self._channels[schema.TOPIC_IMAGE.format(camera=camera)], log_time=t, data=msg.SerializeToString(), publish_time=t)
        tfs = FrameTransforms()
        for name, (pos, quat) in frame.poses.items():
            tf = FrameTransform(
                parent_frame_id="world",
                child_frame_id=name,
                translation=Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                rotation=Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])),
            )
            tf.timestamp.FromNanoseconds(t)
            tfs.transforms.append(tf)
        self._writer.add_message(self._channels[schema.TOPIC_TF], log_time=t, data=tfs.SerializeToString(), publish_time=t)
        self._json(
            schema.TOPIC_STATE,
            frame.index,
            {
                "frame_index": frame.index,
                "state": frame.state.tolist(),
                "eef_pos": frame.eef_pos.tolist(),
                "eef_quat": frame.eef_quat.tolist(),
                "gripper_width": frame.gripper_width,
                "contact": bool(frame.contact),
                "force": frame.force.tolist(),
                "joint_pos": frame.joint_pos.tolist(),
                **({"commanded_pos": np.asarray(frame.commanded_pos, dtype=float).tolist()} if frame.commanded_pos is not None else {}),
            },
        )
        self._json(
            schema.TOPIC_ACTION,
            frame.index,
            {
                "frame_index": frame.index,
                "intended": frame.intended.tolist(),
                "executed": frame.executed.tolist(),
                "phase": frame.phase,
                "waypoint_index": int(frame.waypoint_index),
                "anomaly": bool(frame.anomaly),
            },
        )
        self._json(schema.TOPIC_SIM_STATE, frame.index, {"frame_index": frame.index, "qpos_qvel": frame.sim_state.tolist()})

    def write_phase(self, frame_index: int, phase: str, note: str = "") -> None:
        """Log a phase change (plan, expert_reset, expert_skill, done)."""
        self._json(schema.TOPIC_PHASE, frame_index, {"frame_index": frame_index, "phase": phase, "note": note})

    def write_plan(self, frame_index: int, plan: dict) -> None:
        """Log the plan the episode executes."""
        self._json(schema.TOPIC_PLAN, frame_index, {"frame_index": frame_index, "plan": plan})

    def write_transition(self, frame_index: int, waypoint_index: int, phase: str, transition: dict) -> None:
        """Log one labelled plan transition."""
        self._json(
            schema.TOPIC_TRANSITION, frame_index, {"frame_index": frame_index, "waypoint_index": waypoint_index, "phase": phase, "transition": transition}
        )

    def write_decision(self, frame_index: int, kind: str, details: dict) -> None:
        """Log a controller's decision (see :data:`patchdata.dataset.schema.TOPIC_DECISION`)."""
        self._json(schema.TOPIC_DECISION, frame_index, {"frame_index": frame_index, "kind": kind, "details": details})

    def write_summary(self, frame_index: int, summary: dict) -> None:
        """Log the episode's summary (outcome, counts); a file without one is unfinished."""
        self._json(schema.TOPIC_SUMMARY, frame_index, summary)

    def close(self, keep: bool = True) -> None:
        """Finish the file; with ``keep`` rename it into place, else delete it."""
        if self._closed:
            return
        self._closed = True
        if not keep:
            self._discard()
            return
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self.partial, self.path)

    def _discard(self) -> None:
        """Drop the unfinished file without writing more to it (the write may have failed: full disk)."""
        try:
            self._file.close()
        except OSError:
            pass  # flushing the buffer fails again on a full disk; the file goes anyway
        self.partial.unlink(missing_ok=True)

    def __enter__(self) -> "EpisodeWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self.close(keep=exc_type is None)
        except BaseException:
            if exc_type is None:
                self._discard()  # finishing failed (full disk): no half-written file stays
            raise


@dataclass
class EpisodeData:
    """An episode read back from its MCAP file, as columns."""

    path: Path
    metadata: dict[str, str]
    attachments: dict[str, bytes]
    summary: dict
    state: np.ndarray
    intended: np.ndarray
    executed: np.ndarray
    phase: list[str]
    waypoint_index: np.ndarray
    contact: np.ndarray
    anomaly: np.ndarray
    images: dict[str, list[bytes]]
    transitions: list[dict]
    plans: list[dict]
    phase_events: list[dict]
    transforms: list[dict]
    sim_states: np.ndarray
    decisions: list[dict] = field(default_factory=list)
    joint_pos: np.ndarray | None = None
    force: np.ndarray | None = None
    commanded_pos: np.ndarray | None = None
    """The arm's setpoint before each frame's action (None in episodes recorded before it was logged)."""

    @property
    def n_frames(self) -> int:
        """Number of frames (control steps)."""
        return int(self.state.shape[0])

    def image(self, camera: str, index: int) -> np.ndarray:
        """Decode one frame of one camera to an RGB array."""
        buf = np.frombuffer(self.images[camera][index], dtype=np.uint8)
        return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _damaged(path: Path, why: str) -> DamagedEpisodeError:
    session = path.parent.parent
    return DamagedEpisodeError(f"{path} is damaged ({why}); run `patchdata recover {session}` to set it aside and rebuild the session")


def _check_episode_schema(path: Path, version: str | None) -> None:
    """NewerSchemaError if the episode file, or the session holding it, is of a newer schema."""
    if version is not None:
        check_readable(version, path)
    if path.parent.name == schema.EPISODE_DIR:
        require_readable_session(path.parent.parent)


def read_episode(path: Path, with_images: bool = True) -> EpisodeData:
    """Read a finished episode; raises DamagedEpisodeError naming the file and the fix.

    NewerSchemaError if the file (or its session) was written by a newer patchdata.
    """
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    rows: dict[str, list] = {
        k: [] for k in ("state", "intended", "executed", "phase", "waypoint", "contact", "anomaly", "sim", "joint_pos", "force", "commanded")
    }
    images: dict[str, list[bytes]] = {}
    transitions, plans, phases, transforms, decisions = [], [], [], [], []
    summary: dict | None = None
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            if reader.get_summary() is None:
                raise _damaged(path, "no summary section: the file was not closed")
            metadata = {}
            version = None
            for record in reader.iter_metadata():
                if record.name == "episode":
                    metadata = dict(record.metadata)
                elif record.name == EPISODE_SCHEMA_METADATA:
                    version = record.metadata.get("version")
            _check_episode_schema(path, version)
            attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
            for _schema, channel, message in reader.iter_messages():
                topic = channel.topic
                if topic.startswith("/camera/"):
                    if with_images:
                        img = CompressedImage()
                        img.ParseFromString(message.data)
                        images.setdefault(topic.split("/")[-1], []).append(bytes(img.data))
                elif topic == schema.TOPIC_TF:
                    tfs = FrameTransforms()
                    tfs.ParseFromString(message.data)
                    transforms.append(
                        {
                            tf.child_frame_id: (
                                [tf.translation.x, tf.translation.y, tf.translation.z],
                                [tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w],
                            )
                            for tf in tfs.transforms
                        }
                    )
                else:
                    payload = json.loads(message.data)
                    if topic == schema.TOPIC_STATE:
                        rows["state"].append(payload["state"])
                        rows["contact"].append(payload["contact"])
                        rows["joint_pos"].append(payload.get("joint_pos", []))
                        rows["force"].append(payload.get("force", []))
                        rows["commanded"].append(payload.get("commanded_pos"))
                    elif topic == schema.TOPIC_ACTION:
                        rows["intended"].append(payload["intended"])
                        rows["executed"].append(payload["executed"])
                        rows["phase"].append(payload["phase"])
                        rows["waypoint"].append(payload["waypoint_index"])
                        rows["anomaly"].append(payload.get("anomaly", False))
                    elif topic == schema.TOPIC_SIM_STATE:
                        rows["sim"].append(payload["qpos_qvel"])
                    elif topic == schema.TOPIC_TRANSITION:
                        transitions.append(payload)
                    elif topic == schema.TOPIC_PLAN:
                        plans.append(payload)
                    elif topic == schema.TOPIC_PHASE:
                        phases.append(payload)
                    elif topic == schema.TOPIC_DECISION:
                        decisions.append(payload)
                    elif topic == schema.TOPIC_SUMMARY:
                        summary = payload
    except DamagedEpisodeError:
        raise
    except (McapError, OSError, ValueError, EOFError, KeyError) as exc:
        raise _damaged(path, f"{type(exc).__name__}: {exc}") from None
    if summary is None:
        raise _damaged(path, "no episode summary: the episode did not finish")
    n = len(rows["state"])
    if not (len(rows["intended"]) == n == len(rows["sim"])) or (with_images and any(len(v) != n for v in images.values())):
        raise _damaged(path, "channels hold different numbers of frames")
    return EpisodeData(
        path=path,
        metadata=metadata,
        attachments=attachments,
        summary=summary,
        state=_columns(rows["state"], np.float32, len(STATE_NAMES)),
        intended=_columns(rows["intended"], np.float32, len(ACTION_NAMES)),
        executed=_columns(rows["executed"], np.float32, len(ACTION_NAMES)),
        phase=list(rows["phase"]),
        waypoint_index=np.array(rows["waypoint"], dtype=np.int64),
        contact=np.array(rows["contact"], dtype=bool),
        anomaly=np.array(rows["anomaly"], dtype=bool),
        images=images,
        transitions=transitions,
        plans=plans,
        phase_events=phases,
        transforms=transforms,
        sim_states=_columns(rows["sim"], np.float64, 0),
        decisions=decisions,
        joint_pos=_columns(rows["joint_pos"], np.float64, 7),
        force=_columns(rows["force"], np.float64, 3),
        commanded_pos=_columns(rows["commanded"], np.float64, 3) if rows["commanded"] and all(c is not None for c in rows["commanded"]) else None,
    )


def _columns(rows: list, dtype, width: int) -> np.ndarray:
    """Per-frame rows as an (n, k) array; (0, ``width``) for an episode without frames."""
    if not rows:
        return np.zeros((0, width), dtype=dtype)
    return np.array(rows, dtype=dtype).reshape(len(rows), -1)
