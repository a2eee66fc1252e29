"""The session data contract: topics, JSON schemas, LeRobot features and codes.

One session is one directory (docs/data-format.md)::

    SESSION/
      manifest.json              schema version, software versions, config, per-episode status
      episodes/episode_000000.mcap   one MCAP file per finished episode (the source of truth)
      transitions.parquet        one row per plan transition, all episodes
      lerobot/                   LeRobot v3 dataset (derived; rebuilt by `patchdata recover`)
"""

from __future__ import annotations

from patchdata.spaces import ACTION_NAMES, CAMERAS, STATE_NAMES
from patchdata.vocabulary import Phase

SCHEMA_VERSION = "2.0"
"""Major.minor. 2.0: the executed action is the LeRobot feature ``executed_action`` (1.0
called it ``action.executed``, which lerobot's training code takes for a policy output),
every LeRobot frame carries ``patchdata_episode``, the wrist camera, the phases of learned
controllers and the ``/decision`` topic. Readers accept 1.x and 2.x."""
READABLE_MAJORS = (1, 2)
EXECUTED_ACTION_FEATURE = "executed_action"
EXECUTED_ACTION_FEATURE_V1 = "action.executed"
EPISODE_FEATURE = "patchdata_episode"
"""Per-frame LeRobot column with patchdata's episode number (LeRobot numbers only the
episodes it holds; an episode without frames has no LeRobot episode)."""
EPISODE_DIR = "episodes"
LEROBOT_DIR = "lerobot"
TRANSITIONS_FILE = "transitions.parquet"
MANIFEST_FILE = "manifest.json"

PHASES: tuple[str, ...] = tuple(phase.value for phase in Phase)
"""Per-frame phase codes: index in this tuple (append only: codes are stored), the members of
:class:`patchdata.vocabulary.Phase` in order: ``plan`` (0), ``expert_reset``, ``expert_skill``,
``skill``, ``dmp``, ``policy``, ``replan`` (6), ``skill_corrected`` (7: the learned skill driving
while the demonstrator labels, ``record --mode corrections``), ``expert_takeover`` (8: a person
driving after taking over from the learned skill, HG-DAgger); each member's docstring says
what it means. A new code is additive: sessions without it read as before, and a patchdata
older than the code refuses a session that holds it (unknown phase)."""

TOPIC_IMAGE = "/camera/{camera}"
TOPIC_TF = "/tf"
TOPIC_STATE = "/robot/state"
TOPIC_ACTION = "/action"
TOPIC_PHASE = "/phase"
TOPIC_PLAN = "/plan"
TOPIC_TRANSITION = "/transition"
TOPIC_SIM_STATE = "/sim/state"
TOPIC_SUMMARY = "/episode/summary"
TOPIC_DECISION = "/decision"
"""A controller's decision, e.g. the hybrid's ``predicted_failure`` (waypoint, probability),
``initiation_sample`` (the sampled start state of the skill) or ``handover`` (who takes over
and why)."""


def _schema(title: str, properties: dict, required: list[str] | None = None) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required or list(properties),
    }


_VEC = {"type": "array", "items": {"type": "number"}}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}

JSON_SCHEMAS: dict[str, dict] = {
    "patchdata.RobotState": _schema(
        "patchdata.RobotState",
        {
            "frame_index": _INT,
            "state": _VEC,
            "eef_pos": _VEC,
            "eef_quat": _VEC,
            "gripper_width": {"type": "number"},
            "contact": _BOOL,
            "force": _VEC,
            "joint_pos": _VEC,
            "commanded_pos": _VEC,
        },
        required=["frame_index", "state", "eef_pos", "eef_quat", "gripper_width", "contact", "force", "joint_pos"],
    ),
    "patchdata.Action": _schema(
        "patchdata.Action",
        {"frame_index": _INT, "intended": _VEC, "executed": _VEC, "phase": _STR, "waypoint_index": _INT},
    ),
    "patchdata.PhaseEvent": _schema("patchdata.PhaseEvent", {"frame_index": _INT, "phase": _STR, "note": _STR}),
    "patchdata.Plan": _schema("patchdata.Plan", {"frame_index": _INT, "plan": {"type": "object"}}),
    "patchdata.Transition": _schema("patchdata.Transition", {"frame_index": _INT, "waypoint_index": _INT, "phase": _STR, "transition": {"type": "object"}}),
    "patchdata.SimState": _schema("patchdata.SimState", {"frame_index": _INT, "qpos_qvel": _VEC}),
    "patchdata.Decision": _schema(
        "patchdata.Decision",
        {"frame_index": _INT, "kind": _STR, "details": {"type": "object"}},
    ),
    "patchdata.EpisodeSummary": _schema(
        "patchdata.EpisodeSummary",
        {
            "episode": _INT,
            "trial": _INT,
            "seed": _INT,
            "frames": _INT,
            "outcome": _STR,
            "reason": _STR,
            "details": {"type": "object"},
            "transitions": _INT,
            "unexpected": _INT,
            "demo": _BOOL,
            "status": _STR,
        },
        required=["episode", "frames", "outcome", "status"],
    ),
}

TOPIC_SCHEMA = {
    TOPIC_STATE: "patchdata.RobotState",
    TOPIC_ACTION: "patchdata.Action",
    TOPIC_PHASE: "patchdata.PhaseEvent",
    TOPIC_PLAN: "patchdata.Plan",
    TOPIC_TRANSITION: "patchdata.Transition",
    TOPIC_SIM_STATE: "patchdata.SimState",
    TOPIC_SUMMARY: "patchdata.EpisodeSummary",
    TOPIC_DECISION: "patchdata.Decision",
}


def schema_major(version: str | None) -> int:
    """The major number of a schema version string such as ``"2.0"`` (1 when absent)."""
    if not version:
        return 1
    try:
        return int(str(version).split(".", 1)[0])
    except ValueError:
        raise ValueError(f"schema version {version!r} is not of the form MAJOR.MINOR") from None


def lerobot_features(camera_shape: tuple[int, int], use_videos: bool = True, cameras: tuple[str, ...] = CAMERAS) -> dict:
    """Feature specification of the session's LeRobot dataset (``cameras``: those recorded)."""
    height, width = camera_shape
    image = {"dtype": "video" if use_videos else "image", "shape": (height, width, 3), "names": ["height", "width", "channels"]}
    features = {
        "observation.state": {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": list(STATE_NAMES)},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
        EXECUTED_ACTION_FEATURE: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
        EPISODE_FEATURE: {"dtype": "int64", "shape": (1,), "names": None},
        "phase": {"dtype": "int64", "shape": (1,), "names": None},
        "waypoint_index": {"dtype": "int64", "shape": (1,), "names": None},
        "contact": {"dtype": "int64", "shape": (1,), "names": None},
        "anomaly": {"dtype": "int64", "shape": (1,), "names": None},
    }
    for camera in cameras:
        features[f"observation.images.{camera}"] = dict(image)
    return features
