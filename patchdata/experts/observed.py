"""An insertion demonstrator that acts only on what the skill observes.

The scripted expert (:mod:`patchdata.experts.scripted`) slides the piece into the *true* slot:
it acts on information the learned skill never gets (the perception error of the slot, ~1 cm,
against a clearance of 2 mm), so no learner can copy it from the skill's inputs -- the
"impossibly good expert" of Walsman et al. (ICLR 2023). This demonstrator finds the slot by
what the robot itself senses: its every choice in the skill segment is a function of the
skill's observation row alone
(:data:`patchdata.models.features.SKILL_OBSERVATION_COLUMNS`: the hand's pose relative to the
*perceived* slot, gripper opening, contact, wrist force and the depth below the first
touch-down), so its demonstrations are imitable by construction.

The slot it aims at is the hand camera's close-range reading of the slot's tag where it has one
(``close/slot/<shape>``, about 1 mm of error: :class:`patchdata.perception.CloseRangeTagEstimator`),
else the overhead camera's (about 1 cm). The skill segment, as a memoryless policy of the row
(:func:`search_output`):

1. *approach* -- not yet touched: turn the piece in the air until its perceived orientation
   matches the perceived slot's (modulo the piece's symmetry), then lower it onto the board;
2. *slide* -- pressed on the board: slide towards the perceived slot centre (the paper's
   operator's motion); over the slot the pressed piece drops in, its leading edge catching the
   far wall. With ``strategy="spiral"`` (the default) the slide becomes an inward spiral within
   ``spiral_radius_m`` of that centre (:func:`spiral_lead`): a reading 2-4 mm off leaves a
   straight slide resting on the slot's rim, while the spiral passes over the slot within its
   clearance -- a function of the piece's distance from the perceived centre alone, which a
   memoryless learner can copy. ``strategy="slide"`` stops at the centre (the demonstrator of
   stop 25 and before). Or *search* (``strategy="raster"``, for an aim no better than the
   overhead camera's): a raster over a box of +-``half_box_m`` (about two standard deviations
   of the overhead error) around the perceived centre, strokes ``lane_spacing_m`` apart; a
   stroke blocked by a slot wall or a piece tipped part-way in moves on up the lanes;
3. *release* -- sunk ``seated_drop_m`` (8 mm) below the touch-down (the slot is 12 mm deep; a
   pressed, seated piece rests 9-10 mm down): the piece is in its slot, so open the gripper
   while pressing (the release is conditioned on an observed seating, not on a count of steps);
4. *retreat* -- gripper open: lift straight up, until ``retreat_m`` above the touch-down. The
   fingers open only as far as freeing the knob needs (``open_width_m``) and then hold that
   opening (gripper command 0) while lifting, so a finger never sweeps into something standing
   beside the slot (:func:`gripper_command`).

Actions are *leads*: the setpoint is placed at the measured hand plus a lead vector
(:data:`patchdata.models.features.LEAD_ENCODING`), so pressing is a bounded lead of
``press_m`` below the hand whatever the setpoint did before, and DART noise never winds up.

The reset segment (getting the piece out and to the skill's start) is the scripted expert's,
aimed at the raster's entry corner beside the *perceived* slot; it may use the true state
(a person resets by eye), because the skill never imitates it: at test time the planner
replans to the skill's initiation set instead.

Usage::

    expert = SearchInsertionExpert(task)
    for intended, segment in expert.actions():
        task.step(noise.apply(intended))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from patchdata.config import DictConfig
from patchdata.experts.scripted import ExpertConfig, ScriptedInsertionExpert
from patchdata.geometry import clip_norm
from patchdata.tasks import board
from patchdata.tasks.base import down_quat, grip_yaw

STRATEGIES = ("spiral", "slide", "raster")
"""The demonstrator's ways of finding the slot (:attr:`SearchConfig.strategy`)."""
SEARCH_PHASES = ("approach", "slide", "release", "retreat")
"""The skill's sub-phases, in order (:func:`search_phase`)."""


@dataclass(frozen=True)
class SearchConfig(DictConfig):
    """Settings of the observation-only demonstrator (lengths in metres)."""

    strategy: str = "spiral"
    """``slide`` towards the perceived slot, ``spiral`` (slide in, then an inward spiral around
    it: :func:`spiral_lead`), or ``raster`` search around it."""
    half_box_m: float = 0.015
    """Half size of the searched box around the perceived slot centre (2 sigma of 7 mm)."""
    lane_spacing_m: float = 0.003
    """Distance between raster strokes."""
    entry_margin_m: float = 0.012
    """How far outside the box, along the first stroke, the skill starts."""
    slide_step_m: float = 0.005
    """Lead along the slide or a stroke (and across, between strokes): the hand follows about
    1 mm a step against the board's friction."""
    press_m: float = 0.001
    """Lead below the hand while pressing the piece onto the board (about 4 N): harder pressing
    adds friction that stalls the slide and tips a piece that meets a slot's edge."""
    descend_m: float = 0.003
    """Lead below the hand before touch-down."""
    seated_drop_m: float = 0.008
    """Sink below the touch-down height that means the piece is in its slot (12 mm deep). A
    pressed, seated piece rests 9.1-10.0 mm down in the demonstrations: the release is decided
    1-2 mm short of it, so a learned copy sees "seated" inside its label rather than on its edge
    (at 10 mm the forest's gripper output at the seated depth was 0.00 and the skill pressed
    until its budget ran out). Measured on the learned skill (docs/evaluation.md): with the
    spiral it ends on its own in 39 of 42 episodes and inserts 39 (at 10 mm: 0 and 22, the
    spiral's sideways lead tipping pressed pieces); with the straight slide 8 mm alone does not
    end the stall (0 of 42)."""
    spiral_radius_m: float = 0.004
    """``spiral``: the slide becomes an inward spiral this close to the perceived slot centre
    (the straight slide's misses rest 2.2-4.1 mm from the slot's centre)."""
    spiral_pitch_m: float = 0.0015
    """``spiral``: how much closer to the centre each turn of the spiral comes, nominally (under
    the 2 mm clearance); the hand's short steps tighten the path faster (``spiral_arc_m``)."""
    spiral_arc_m: float = 0.0015
    """``spiral``: the arc ahead of the hand that each step's lead aims at (at most a radian of
    turn). Its chord bends the path inwards; the pressed hand moves 0.3-0.4 mm a step, less than
    the arc, so the path tightens faster than ``spiral_pitch_m`` and never widens. Measured
    (docs/evaluation.md): 1.5 mm seats 39 of 42 protocol episodes in the skill's place, 0.5 mm
    36 (the tighter path lingers on the slot's rim and tips more pieces on its edge)."""
    caught_m: float = 0.003
    """Sink at which a stroke has tipped the piece part-way into the slot. The slot's walls then
    hold it along the stroke; the lanes are searched upwards, so the slot lies up the lane axis
    from the lane that caught it: the piece is pushed that way, and pressed harder
    (``caught_press_m``), until it drops in."""
    caught_press_m: float = 0.003
    caught_step_m: float = 0.0025
    raster_on_piece: bool = False
    """The raster's box is centred on the held piece's perceived centre, not the hand's."""
    blocked_n: float = 7.0
    """Wrist force along the stroke above which the stroke is blocked (the piece's edge has met
    a slot wall): the stroke ends there and the raster moves on to the next lane."""
    open_width_m: float = 0.02
    """Gripper opening above which the knob (12 mm across) is released; the fingers open no
    further than the step that crosses it (:func:`gripper_command`)."""
    retreat_step_m: float = 0.01
    retreat_m: float = 0.05
    """Height above the touch-down at which the demonstration ends."""
    turn_step_rad: float = 0.05
    """Largest grip-yaw change per step while aligning the piece with the slot."""
    aligned_rad: float = 0.03
    """The piece counts as aligned with the slot (and is lowered) within this turn."""
    max_steps: int = 600
    """Step limit of the skill segment."""

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy={self.strategy!r}: choose one of {', '.join(STRATEGIES)}")


LEGACY_SEARCH = {"strategy": "slide", "seated_drop_m": 0.010}
"""The demonstrator's settings that differ from today's defaults in a session whose manifest
predates the recorder's ``demonstrator`` field (stop 25 and before: a straight slide, released
10 mm down)."""


def search_config_of(recorder_config: dict) -> SearchConfig:
    """The demonstrator's settings a session was recorded with, from its manifest's recorder
    config: the stored ``demonstrator``, else :data:`LEGACY_SEARCH`."""
    stored = recorder_config.get("demonstrator")
    return SearchConfig.from_dict(stored) if isinstance(stored, dict) else SearchConfig(**LEGACY_SEARCH)


def parse_search_settings(pairs: list[str] | tuple[str, ...]) -> dict:
    """``KEY=VALUE`` pairs as :class:`SearchConfig` fields, each value converted to its field's
    type; ValueError naming the pair and the known keys if one is not a field or has no value,
    or the setting if :class:`SearchConfig` refuses it."""
    from dataclasses import fields

    kinds = {f.name: str(f.type) for f in fields(SearchConfig)}
    out: dict = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        key = key.strip()
        if key not in kinds or not value.strip():
            raise ValueError(f"{pair!r}: use KEY=VALUE with KEY one of {', '.join(kinds)}")
        kind, value = kinds[key], value.strip()
        try:
            if "bool" in kind:
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(value)
                out[key] = value.lower() in ("true", "1")
            else:
                out[key] = float(value) if "float" in kind else int(value) if "int" in kind else value
        except ValueError:
            raise ValueError(f"{pair!r}: {key} takes a {kind} value, not {value!r}") from None
    SearchConfig(**out)  # its own checks (the strategy's name)
    return out


def finger_axes(c2: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit stroke axis ``u`` (the fingers' closing axis snapped to the target frame's x or y)
    and lane axis ``v``, from the relative grip yaw feature ``cos 2 yaw``: at relative yaw 0 the
    fingers close along the target's y."""
    if c2 >= 0.0:
        return np.array([1.0, 0.0]), np.array([0.0, 1.0])
    return np.array([0.0, 1.0]), np.array([1.0, 0.0])


def yaw_correction(held_error: float, config: "SearchConfig") -> float:
    """Grip-yaw change that turns the held piece towards the target's orientation (at most
    ``turn_step_rad`` a step)."""
    return float(np.clip(-held_error, -config.turn_step_rad, config.turn_step_rad))


def raster_lead(u: float, v: float, config: SearchConfig, force_u: float = 0.0) -> tuple[float, float]:
    """In-plane lead ``(du, dv)`` of the raster at hand position ``(u, v)`` (stroke, lane axes);
    ``force_u`` is the wrist force along the stroke axis."""
    step, d, half = config.slide_step_m, config.lane_spacing_m, config.half_box_m
    lanes = int(math.ceil(2 * half / d))
    lane = int(math.floor((v + half) / d + 0.5))
    if lane < 0:  # below the first lane: go to it, and to the box's start edge
        return float(np.clip(-half - u, -step, step)) if u > -half else step, step
    if lane > lanes:  # every lane searched: hold and keep pressing
        return 0.0, 0.0
    direction = 1.0 if lane % 2 == 0 else -1.0
    centre = -half + lane * d
    blocked = abs(force_u) > config.blocked_n
    if direction * u < half and not blocked:
        return direction * step, float(np.clip(centre - v, -step / 2, step / 2))
    return 0.0, step


def spiral_lead(p: np.ndarray, config: SearchConfig) -> np.ndarray:
    """In-plane lead (target frame) of the ``spiral`` strategy at the held piece's offset ``p``
    from the perceived slot centre: outside ``spiral_radius_m`` slide straight in (as ``slide``);
    inside it, aim at the point ``spiral_arc_m`` ahead on an inward counter-clockwise spiral of
    pitch ``spiral_pitch_m``, so a slot missed by the reading's error is passed over within the
    clearance; within a quarter pitch of the centre, slide onto it. A function of the offset
    alone: a memoryless learner sees the same lead at the same place, and in the frame towards
    the slot (:data:`~patchdata.models.features.TOWARD_ENCODING`) it depends on the distance only."""
    r = float(np.linalg.norm(p))
    if r > config.spiral_radius_m or r < config.spiral_pitch_m / 4:
        return clip_norm(-p, config.slide_step_m)
    radial = p / r
    tangential = np.array([-radial[1], radial[0]])
    turn = min(config.spiral_arc_m / r, 1.0)
    ahead = max(r - config.spiral_pitch_m * turn / (2 * math.pi), 0.0)
    aim = ahead * (math.cos(turn) * radial + math.sin(turn) * tangential) - p
    return aim * (config.slide_step_m / float(np.linalg.norm(aim)))


def _col(row: np.ndarray, name: str) -> float:
    from patchdata.models.features import SKILL_COLUMN

    return float(row[SKILL_COLUMN[name]])


def search_phase(row: np.ndarray, config: SearchConfig) -> str:
    """Which of :data:`SEARCH_PHASES` the observation row is in."""
    width, touched, sink = _col(row, "gripper_width"), _col(row, "touched"), _col(row, "sink")
    if width > config.open_width_m:
        return "retreat"
    if touched and sink < -config.seated_drop_m:
        return "release"
    return "slide" if touched else "approach"


def search_output(row: np.ndarray, config: SearchConfig) -> np.ndarray:
    """The demonstrator's action for one observation row, as the skill predicts it:
    ``[lead_x, lead_y, lead_z, yaw change, gripper]`` in the target frame (:data:`LEAD_ENCODING`)."""
    x, y, c2 = _col(row, "rel_x"), _col(row, "rel_y"), _col(row, "rel_yaw_c2")
    phase = search_phase(row, config)
    if phase == "retreat":
        return np.array([0.0, 0.0, config.retreat_step_m, 0.0, RELEASE_HOLD])
    if phase == "release":
        return np.array([0.0, 0.0, -config.press_m, 0.0, -1.0])
    dyaw = yaw_correction(_col(row, "held_yaw_error"), config)
    if phase == "approach":  # turn the piece in the air first
        aligned = abs(_col(row, "held_yaw_error")) <= config.aligned_rad
        return np.array([0.0, 0.0, -config.descend_m if aligned else 0.0, dyaw, 1.0])
    if _col(row, "sink") < -config.caught_m:
        dyaw = 0.0  # a piece tipped into the slot is held by its walls: turning the hand only turns the knob in the fingers
    u_axis, v_axis = finger_axes(c2)
    p = np.array([x, y])
    if config.strategy in ("slide", "spiral") or config.raster_on_piece:  # aim the piece's centre, not the hand's
        p = p + np.array([_col(row, "held_dx"), _col(row, "held_dy")])
    if config.strategy in ("slide", "spiral"):
        lead = spiral_lead(p, config) if config.strategy == "spiral" else clip_norm(-p, config.slide_step_m)
        return np.array([lead[0], lead[1], -config.press_m, dyaw, 1.0])
    caught = _col(row, "sink") < -config.caught_m
    if caught:
        du, dv = 0.0, config.caught_step_m
    else:
        du, dv = raster_lead(float(p @ u_axis), float(p @ v_axis), config, float(np.array([_col(row, "force_x"), _col(row, "force_y")]) @ u_axis))
    lead = du * u_axis + dv * v_axis
    return np.array([lead[0], lead[1], -(config.caught_press_m if caught else config.press_m), dyaw, 1.0])


RELEASE_HOLD = 0.0
"""Gripper command that holds the fingers' current opening (robosuite's Panda gripper integrates
the command's sign: +1 closes, -1 opens, 0 holds)."""


def gripper_command(predicted: float, width: float, config: SearchConfig) -> float:
    """The executed gripper command of a predicted one: close (+1) above zero, else open (-1) --
    but once the fingers are open past ``open_width_m`` the knob is free, and the opening is
    held (:data:`RELEASE_HOLD`) instead of widening to the full 8 cm beside the slot."""
    if predicted > 0.0:
        return 1.0
    return RELEASE_HOLD if width > config.open_width_m else -1.0


def search_done(row: np.ndarray, config: SearchConfig) -> bool:
    """Whether the demonstration is over: released and lifted ``retreat_m`` above the touch-down."""
    return bool(_col(row, "gripper_width") > config.open_width_m and _col(row, "touched") and _col(row, "sink") > config.retreat_m)


def skill_target(obs, target_key: str):
    """The target pose the skill acts on: the hand camera's close-range reading where there is
    one, else the overhead camera's."""
    from patchdata.perception import CLOSE_PREFIX

    return obs.objects.get(CLOSE_PREFIX + target_key) or obs.objects[target_key]


def observation_row(obs, target_key: str, held: tuple[str, float] | None, latch) -> np.ndarray:
    """The skill observation row (:func:`patchdata.models.features.skill_observation`) of ``obs``;
    ``held`` is the task's :meth:`~patchdata.tasks.base.Task.held_object`."""
    from patchdata.models.features import held_yaw_error, skill_observation

    target = skill_target(obs, target_key)
    touch = latch.update(float(obs.eef_pos[2]), bool(obs.contact))
    piece = skill_target(obs, held[0]) if held is not None and held[0] in obs.objects else None
    error = 0.0 if piece is None else float(held_yaw_error(piece.yaw, target.yaw, held[1]))
    held_pos = obs.eef_pos if piece is None else piece.position
    return skill_observation(
        obs.eef_pos[None],
        obs.eef_quat[None],
        np.array([obs.gripper_width]),
        np.array([float(obs.contact)]),
        np.asarray(obs.force)[None],
        np.array([touch]),
        target.position[None],
        np.array([target.yaw]),
        np.array([error]),
        np.asarray(held_pos)[None],
    )[0]


def search_action(obs, target_key: str, held: tuple[str, float] | None, latch, config: SearchConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(observation row, 8-d world action)`` of the demonstrator for ``obs``."""
    from patchdata.models.features import lead_action

    row = observation_row(obs, target_key, held, latch)
    out = search_output(row, config)
    target = skill_target(obs, target_key)
    action = lead_action(out[None], obs.eef_pos[None], obs.eef_quat[None], np.asarray(obs.commanded_pos)[None], np.array([target.yaw]))[0]
    return row, action


class ObservedInsertionExpert(ScriptedInsertionExpert):
    """Resets like the scripted expert, then slides (or searches) on observations alone."""

    def __init__(self, task, config: ExpertConfig | None = None, search: SearchConfig | None = None) -> None:
        super().__init__(task, config)
        self.search = search or SearchConfig()

    def _perceived_slot(self):
        return skill_target(self.task.observe(), self.task.target_key())

    def _target_yaw(self) -> float:
        """Grip yaw that turns the *perceived* piece onto the *perceived* slot, nearest the
        current grip yaw."""
        from patchdata.models.features import held_yaw_error

        current = grip_yaw(np.array(self.task.eef_pose().quat))
        obs = self.task.observe()
        key, period = self.task.held_object()
        slot_yaw = skill_target(obs, self.task.target_key()).yaw
        return current - float(held_yaw_error(skill_target(obs, key).yaw, slot_yaw, period)) if key in obs.objects else current

    def start_position(self, grip_yaw_rad: float) -> np.ndarray:
        """World (x, y) of the hand at the skill's start beside the perceived slot: for a slide,
        ``approach_margin_m`` clear of the slot along the fingers' axis (the scripted expert's
        choice of side); for a raster, its entry corner, ``entry_margin_m`` outside the box."""
        slot = self._perceived_slot()
        if self.search.strategy in ("slide", "spiral"):
            direction = self.approach_direction()
            spec = board.PIECES[self.shape]
            distance = board.SLOTS[self.shape].extent_along(direction) + spec.extent_along(direction) + self.config.approach_margin_m
            return slot.position[:2] - direction * distance
        rel_yaw = grip_yaw_rad - slot.yaw
        u_axis, v_axis = finger_axes(math.cos(2 * rel_yaw))
        half = self.search.half_box_m
        local = -(half + self.search.entry_margin_m) * u_axis - half * v_axis
        c, s = math.cos(slot.yaw), math.sin(slot.yaw)
        return slot.position[:2] + np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])

    def _segment_reset(self):
        if not self._holding():
            yield from self._regrasp()
        yield from self._clear_obstacle()
        offset, _ = self._piece_in_hand()
        yaw = self._target_yaw()
        quat = down_quat(yaw)
        here = self.task.eef_pose().position
        lift_z = self._safe_z_offset() - offset[2]
        yield from self._reach(np.array([here[0], here[1], max(here[2], lift_z)]), quat, 1.0)
        start = self.start_position(yaw)
        yield from self._reach(np.array([start[0], start[1], lift_z]), quat, 1.0)
        offset, _ = self._piece_in_hand()
        above_board = self._surface_z() + 0.004 - offset[2]
        yield from self._reach(np.array([start[0], start[1], above_board]), quat, 1.0, step=0.006)

    def _segment_skill(self):
        from patchdata.models.features import TouchDown

        latch = TouchDown()
        key, held = self.task.target_key(), self.task.held_object()
        for _ in range(self.search.max_steps):
            row, action = search_action(self.task.observe(), key, held, latch, self.search)
            if search_done(row, self.search):
                return
            yield action
