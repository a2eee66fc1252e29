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
    cameras/<camera>               the camera images (overhead, angled)
    timeseries/action/<dim>        intended against executed action (dx, dy, dz, gripper)
    timeseries/contact             binary contact
    timeseries/phase               0 plan, 1 expert_reset, 2 expert_skill
    timeseries/transition/*        error / sigma at each transition, its bound, unexpected marks
    events                         text log: phase changes, transitions, the outcome
    events/unexpected              text log: the unexpected transitions with their reasons
    episode                        markdown: the episode's metadata and outcome (static)

Usage::

    from patchdata.viewer import entities as E
    E.frame_entity("true/slot/rectangle")   # 'world/true/slot/rectangle'
"""

from __future__ import annotations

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
TRANSITION_SERIES = "timeseries/transition"
EVENTS = "events"
EVENTS_UNEXPECTED = "events/unexpected"
EPISODE_INFO = "episode"

ACTION_DIMS: tuple[tuple[str, int], ...] = (("dx", 0), ("dy", 1), ("dz", 2), ("gripper", 7))
"""Plotted action dimensions and their index in the 8-d action (dx dy dz qx qy qz qw gripper)."""

PHASE_CODES: dict[str, int] = {"plan": 0, "expert_reset": 1, "expert_skill": 2}

RGB = tuple[int, int, int]
PHASE_COLORS: dict[str, RGB] = {"plan": (66, 133, 244), "expert_reset": (251, 140, 0), "expert_skill": (52, 168, 83)}
TRUE_COLOR: RGB = (40, 200, 90)
PERCEIVED_COLOR: RGB = (255, 150, 30)
EXPECTED_COLOR: RGB = (60, 200, 120)
CONFIDENCE_COLOR: tuple[int, int, int, int] = (60, 200, 120, 60)
"""The confidence sphere of an expected transition: faint, so that many do not hide the trail."""
UNEXPECTED_COLOR: RGB = (230, 40, 40)
OBSERVED_COLOR: RGB = (240, 240, 240)
INTENDED_COLOR: RGB = (66, 133, 244)
EXECUTED_COLOR: RGB = (251, 140, 0)


def camera_entity(camera: str) -> str:
    """Entity path of a camera's images."""
    return f"{CAMERAS}/{camera}"


def frame_entity(frame: str) -> str:
    """Entity path of a /tf frame (``eef``, ``true/slot/rectangle``, ...)."""
    return f"{WORLD}/{frame}"


def action_entity(dim: str) -> str:
    """Entity path of one plotted action dimension."""
    return f"{ACTION}/{dim}"


def phase_color(phase: str) -> RGB:
    """Display colour of a phase (grey for an unknown one)."""
    return PHASE_COLORS.get(phase, (160, 160, 160))
