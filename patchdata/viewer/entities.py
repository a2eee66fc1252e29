"""Entity paths, timelines and colours shared by the bulk and the live loggers.

Both loggers write the same entities, so the blueprint (:mod:`patchdata.viewer.blueprint`)
lays out a recorded and a live episode alike::

    world                          view coordinates: right-handed, Z up (static)
    world/table, world/board       the table and the board's geoms (static)
    world/<frame>                  a transform per frame for every /tf frame of the MCAP file:
                                   eef, true/slot/<shape>, perceived/slot/<shape>,
                                   true/piece/<shape>, perceived/piece/<shape>,
                                   true/obstacle/box, perceived/obstacle/box, true/handle/door ...
                                   with its geometry logged statically under the same path
    world/trajectory               end-effector path, one segment per frame, coloured by phase
    world/plan/waypoints           the plan's waypoint targets (static once planned)
    world/transitions/expected     per transition: the expected position and its confidence
                                   sphere (bound_z * sigma_pos), green or red by label
    world/transitions/observed     per transition: the observed position
    world/transitions/unexpected   per unexpected transition: a marker labelled with its reason
    world/plan/grip_path           per plan: the model's grip site through the waypoints' q
    world/robot                    the robot layer (one switch in the blueprint hides it all):
    world/robot/arm/<link>           the recorded arm: link meshes (static), poses per frame
    world/robot/ghost/<link>         the planner's model at the current waypoint's q (translucent)
    world/robot/unexpected/expected, .../observed
                                     at an unexpected transition: the model's arm at the
                                     waypoint against the recorded one (whole-arm meshes in
                                     world coordinates), both kept in view
    world/decisions/<kind>         an evaluated episode's decisions: predicted failures at their
                                   waypoint, hand-overs and re-plans at the end effector, the
                                   initiation samples as poses
    cameras/<camera>               the camera images (overhead, angled, wrist)
    timeseries/action/<dim>        intended against executed action (dx, dy, dz, gripper)
    timeseries/contact             binary contact
    timeseries/phase               the phase's code (0 plan, 1 expert_reset, 2 expert_skill, ...)
    timeseries/driver              who drove the frame (0 planner, 1 learned controller, 2 expert,
                                   3 person taking over from the skill): a corrections episode's
                                   skill / person segments
    timeseries/transition/*        error / sigma at each transition, its bound, unexpected marks
    events                         text log: phase changes, transitions, the outcome
    events/unexpected              text log: the unexpected transitions with their reasons
    events/decisions               text log: the controller's decisions
    timeseries/decision/*          predicted failure probability at each prediction
    episode                        markdown: the episode's metadata and outcome (static)

Usage::

    from patchdata.viewer import entities as E
    E.frame_entity("true/slot/rectangle")   # 'world/true/slot/rectangle'
"""

from __future__ import annotations

from patchdata.dataset.schema import PHASES
from patchdata.vocabulary import DecisionKind, Phase

APPLICATION_ID = "patchdata"
"""Rerun application id of every recording patchdata writes (one blueprint for all)."""

TIMELINE_FRAME = "frame_index"
TIMELINE_TIME = "timestamp"

WORLD = "world"
TABLE = "world/table"
BOARD = "world/board"
TRAJECTORY = "world/trajectory"
PLAN_WAYPOINTS = "world/plan/waypoints"
TRANSITION_EXPECTED = "world/transitions/expected"
TRANSITION_OBSERVED = "world/transitions/observed"
TRANSITION_UNEXPECTED = "world/transitions/unexpected"
CAMERAS = "cameras"
TIMESERIES = "timeseries"
ACTION = "timeseries/action"
CONTACT = "timeseries/contact"
PHASE = "timeseries/phase"
DRIVER = "timeseries/driver"
TRANSITION_SERIES = "timeseries/transition"
EVENTS = "events"
EVENTS_UNEXPECTED = "events/unexpected"
EPISODE_INFO = "episode"
PLAN_GRIP_PATH = "world/plan/grip_path"
ROBOT = "world/robot"
ROBOT_ARM = "world/robot/arm"
ROBOT_GHOST = "world/robot/ghost"
ROBOT_UNEXPECTED_EXPECTED = "world/robot/unexpected/expected"
ROBOT_UNEXPECTED_OBSERVED = "world/robot/unexpected/observed"
DECISIONS = "world/decisions"
EVENTS_DECISIONS = "events/decisions"
FAILURE_PROBABILITY = "timeseries/decision/failure_probability"

ACTION_DIMS: tuple[tuple[str, int], ...] = (("dx", 0), ("dy", 1), ("dz", 2), ("gripper", 7))
"""Plotted action dimensions and their index in the 8-d action (dx dy dz qx qy qz qw gripper)."""

PHASE_CODES: dict[str, int] = {phase: code for code, phase in enumerate(PHASES)}
"""The per-frame phase codes of the data format (0 plan, 1 expert_reset, 2 expert_skill, 3 skill, ...)."""

RGB = tuple[int, int, int]
PHASE_COLORS: dict[str, RGB] = {
    Phase.PLAN: (66, 133, 244),
    Phase.EXPERT_RESET: (251, 140, 0),
    Phase.EXPERT_SKILL: (52, 168, 83),
    Phase.SKILL: (171, 71, 188),
    Phase.DMP: (141, 110, 99),
    Phase.POLICY: (0, 172, 193),
    Phase.REPLAN: (121, 134, 203),
    Phase.SKILL_CORRECTED: (233, 30, 99),
    Phase.EXPERT_TAKEOVER: (255, 214, 0),
}

DRIVERS: tuple[str, ...] = ("planner", "learned controller", "expert", "person taking over")
"""Who drives a frame, by code (the ``timeseries/driver`` series): the planner's plan and
replan; the learned skill, DMP or policy (also while the demonstrator labels, DAgger); the
expert of a demonstration (scripted or a person); a person who took over from the learned
skill (HG-DAgger)."""
PHASE_DRIVERS: dict[str, int] = {
    Phase.PLAN: 0,
    Phase.REPLAN: 0,
    Phase.SKILL: 1,
    Phase.DMP: 1,
    Phase.POLICY: 1,
    Phase.SKILL_CORRECTED: 1,
    Phase.EXPERT_RESET: 2,
    Phase.EXPERT_SKILL: 2,
    Phase.EXPERT_TAKEOVER: 3,
}
"""The driver code of each phase (:data:`DRIVERS`)."""
TRUE_COLOR: RGB = (40, 200, 90)
PERCEIVED_COLOR: RGB = (255, 150, 30)
EXPECTED_COLOR: RGB = (60, 200, 120)
CONFIDENCE_COLOR: tuple[int, int, int, int] = (60, 200, 120, 60)
"""The confidence sphere of an expected transition: faint, so that many do not hide the trail."""
UNEXPECTED_COLOR: RGB = (230, 40, 40)
OBSERVED_COLOR: RGB = (240, 240, 240)
INTENDED_COLOR: RGB = (66, 133, 244)
EXECUTED_COLOR: RGB = (251, 140, 0)
RGBA = tuple[int, int, int, int]
GHOST_COLOR: RGBA = (110, 160, 255, 90)
"""The planner's arm: translucent blue (the alpha is the mesh's transparency)."""
EXPECTED_ARM_COLOR: RGBA = (230, 40, 40, 110)
OBSERVED_ARM_COLOR: RGBA = (255, 190, 40, 120)
GRIP_PATH_COLOR: RGB = (110, 160, 255)
DECISION_COLORS: dict[str, RGB] = {
    DecisionKind.PREDICTED_FAILURE: (216, 27, 96),
    DecisionKind.INITIATION_SAMPLE: (0, 200, 200),
    DecisionKind.HANDOVER: (255, 214, 0),
    DecisionKind.REPLAN: (121, 134, 203),
    DecisionKind.TAKEOVER: (255, 214, 0),
    DecisionKind.HAND_BACK: (171, 71, 188),
}


def camera_entity(camera: str) -> str:
    """Entity path of a camera's images."""
    return f"{CAMERAS}/{camera}"


def frame_entity(frame: str) -> str:
    """Entity path of a /tf frame (``eef``, ``true/slot/rectangle``, ...)."""
    return f"{WORLD}/{frame}"


def action_entity(dim: str) -> str:
    """Entity path of one plotted action dimension."""
    return f"{ACTION}/{dim}"


def link_entity(root: str, link: str) -> str:
    """Entity path of one robot link under a robot root (``ROBOT_ARM``, ``ROBOT_GHOST``, ...)."""
    return f"{root}/{link}"


def decision_entity(kind: str) -> str:
    """Entity path of one kind of decision marker in the 3D scene."""
    return f"{DECISIONS}/{kind}"


def decision_color(kind: str) -> RGB:
    """Display colour of a decision kind (grey for an unknown one)."""
    return DECISION_COLORS.get(kind, (160, 160, 160))


def driver_code(phase: str) -> int:
    """The :data:`DRIVERS` code of a frame's phase (-1 for an unknown phase)."""
    return PHASE_DRIVERS.get(phase, -1)


def phase_color(phase: str) -> RGB:
    """Display colour of a phase (grey for an unknown one)."""
    return PHASE_COLORS.get(phase, (160, 160, 160))
