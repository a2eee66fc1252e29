"""The default viewer layout: cameras, the 3D scene and the time series side by side.

::

    +-----------+------------------------------+-----------------------------+
    | overhead  |                              | actions: dx dy dz           |
    | camera    |   3D scene (world, Z up)     | intended vs executed        |
    +-----------+   table, board, slots, piece,+-----------------------------+
    | angled    |   obstacle, robot, planner's | gripper, contact, phase,    |
    | camera    |   arm, eef trail, plan,      | predicted failure           |
    +-----------+   expected vs observed,      +-----------------------------+
    | wrist     |   decisions                  | transition error / sigma    |
    | camera    +------------------------------+   with bound and unexpected |
    +-----------+ events (phases, transitions, |   markers                   |
    | episode   | unexpected reasons,          |                             |
    | info      | decisions, outcome)          |                             |
    +-----------+------------------------------+-----------------------------+
    time panel on the frame_index timeline

The 3D view shows everything logged up to the time cursor (a visible time range from the
start), so the end-effector trail and the transitions accumulate as the episode plays;
transforms and images always show the cursor's frame. Its camera starts in front of the
board, to the right of the robot and above it, so that the board and the whole arm are in
view. The robot layer (``world/robot``: the recorded arm, the planner's arm, the arms at a
surprise) is one entry of the view, shown or hidden with one switch (its eye in the
blueprint panel; ``show_robot=False`` starts it hidden).

Usage::

    rec.save("episode.rrd", default_blueprint=episode_blueprint(["overhead", "angled", "wrist"]))
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from patchdata.viewer import entities as E


EYE_POSITION = (0.42, -0.98, 1.5)
"""Where the 3D view's camera starts: in front of the board, to the robot's right, above."""
EYE_TARGET = (-0.22, 0.0, 1.0)
"""What it looks at: between the board and the robot's shoulder, so both are in view."""


def _up_to_cursor() -> list[rr.VisibleTimeRange]:
    ranges = []
    for timeline in (E.TIMELINE_FRAME, E.TIMELINE_TIME):
        ranges.append(rr.VisibleTimeRange(timeline, start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.cursor_relative()))
    return ranges


def episode_blueprint(cameras: Sequence[str] = ("overhead", "angled", "wrist"), fps: int = 20, show_robot: bool = True) -> rrb.Blueprint:
    """The default blueprint of an episode recording (the layout in the module docstring).

    ``fps`` is the playback rate of the ``frame_index`` timeline: the control rate plays
    the episode in real time. ``show_robot`` is whether the robot layer starts visible.
    """
    camera_views = [rrb.Spatial2DView(origin=E.camera_entity(c), name=f"{c} camera") for c in cameras]
    left = rrb.Vertical(*camera_views, rrb.TextDocumentView(origin=E.EPISODE_INFO, name="episode"), row_shares=[3] * len(camera_views) + [2])
    scene = rrb.Spatial3DView(
        origin=E.WORLD,
        name="scene (Z up)",
        time_ranges=_up_to_cursor(),
        eye_controls=rrb.EyeControls3D(position=EYE_POSITION, look_target=EYE_TARGET, eye_up=(0.0, 0.0, 1.0)),
        overrides={E.ROBOT: rrb.EntityBehavior(visible=show_robot)},
    )
    events = rrb.TextLogView(origin=E.EVENTS, name="events")
    middle = rrb.Vertical(scene, events, row_shares=[3, 1])
    action = rrb.TimeSeriesView(
        name="action: intended vs executed (m per step)",
        origin=E.ACTION,
        contents=[E.action_entity(d) for d, _ in E.ACTION_DIMS if d != "gripper"],
    )
    state = rrb.TimeSeriesView(
        name="gripper, contact, phase, driver, predicted failure",
        origin=E.TIMESERIES,
        contents=[E.action_entity("gripper"), E.CONTACT, E.PHASE, E.DRIVER, E.FAILURE_PROBABILITY],
    )
    transitions = rrb.TimeSeriesView(name="transition error / sigma", origin=E.TRANSITION_SERIES)
    right = rrb.Vertical(action, state, transitions)
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[1, 2, 2]),
        rrb.TimePanel(timeline=E.TIMELINE_FRAME, fps=float(fps), state="collapsed"),
        rrb.SelectionPanel(expanded=False),
        rrb.BlueprintPanel(expanded=False),
        collapse_panels=False,
    )
