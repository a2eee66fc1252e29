"""The recorder's configuration: one frozen dataclass, saved in every session's manifest."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from patchdata.config import DictConfig
from patchdata.experts.observed import SearchConfig, search_config_of
from patchdata.experts.teleop import TeleopConfig

MODES = ("patch", "full-demo", "corrections")
"""``patch`` (Algorithm 1), ``full-demo`` (the expert from the grasp on) and ``corrections``
(the hybrid of Algorithm 2 with ``models``' skill driving; DAgger: the observation-only
demonstrator labels every state it visits; HG-DAgger, with a person expert: the person takes
over where it goes wrong and hands back; run by :mod:`eval.corrections`)."""
PERSON_EXPERTS = ("keyboard", "spacemouse")
EXPERTS = ("observed", "scripted", "keyboard", "spacemouse")
SCRIPTED_EXPERTS = ("observed", "scripted")
"""Experts that run without a person: the observation-only one and the true-state one."""


@dataclass(frozen=True)
class RecorderConfig(DictConfig):
    """What a recording session does (``patchdata record --help`` explains each field)."""

    task: str = "shape-insertion-v0"
    episodes: int = 21
    obstacle: bool = False
    expert: str = "scripted"
    """``scripted`` (acts on the true state), ``observed`` (acts only on what the skill observes:
    what ``patchdata record`` uses where the task has one, ``TaskSpec.default_expert``),
    ``keyboard`` or ``spacemouse``. The dataclass keeps ``scripted``, whose short episodes the
    tests record; pass ``expert=spec(task).default_expert`` for the CLI's choice."""
    noise: float = 0.005
    """DART noise beta, metres: uniform in [-beta, beta] on each executed expert translation."""
    seed: int = 0
    mode: str = "patch"
    camera_size: int = 128
    use_videos: bool = True
    max_expert_steps: int = 600
    """Step limit of the scripted expert (a person's limit is ``teleop.budget_s``)."""
    teleop: TeleopConfig = field(default_factory=TeleopConfig)
    """How keyboard and SpaceMouse input becomes actions."""
    demonstrator: SearchConfig = field(default_factory=SearchConfig)
    """The observation-only demonstrator's settings (``expert`` ``observed``, and the labeller
    of ``corrections``): how it finds the slot and when it releases (``patchdata record
    --demonstrator KEY=VALUE``). A manifest without it was recorded with
    :data:`~patchdata.experts.observed.LEGACY_SEARCH`."""
    plan: tuple[tuple[int, int], ...] = ()
    """The ``(trial, reset seed)`` of each episode, in order (``patchdata record --plan``, a
    file ``patchdata suggest`` wrote); empty: episodes cycle through the trials, each with
    :func:`episode_seed`. With a plan, ``episodes`` is its length."""

    models: str = ""
    """``corrections`` mode: the ``patchdata train all`` bundle whose learned skill drives (its
    failure map and initiation set run the hybrid around it); empty in the other modes. With
    ``expert`` a person (``keyboard``, ``spacemouse``) the person watches it and takes over
    (HG-DAgger, :mod:`patchdata.experts.takeover`), with ``noise`` on the person's steps."""
    trials: tuple[int, ...] = ()
    """The trials episodes cycle through, in order (``patchdata record --trials``); empty: all
    of the task's trials."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.expert not in EXPERTS:
            raise ValueError(f"expert must be one of {', '.join(EXPERTS)}, got {self.expert!r}")
        if self.mode == "corrections":
            if not self.models:
                raise ValueError(
                    "--mode corrections needs --models BUNDLE: the `patchdata train all` bundle whose learned skill drives while the demonstrator labels"
                )
            if self.expert not in ("observed", *PERSON_EXPERTS):
                raise ValueError(
                    f"--mode corrections is labelled by the observation-only demonstrator, whose action is a function of the "
                    f"skill's observation alone, or by a person taking over; --expert {self.expert} cannot label the skill's states: "
                    "use --expert observed (the default), keyboard or spacemouse"
                )
        elif self.models:
            raise ValueError(f"--models is read in --mode corrections only (the learned skill that drives); drop it for --mode {self.mode}")
        if self.plan and self.trials:
            raise ValueError("--plan sets each episode's trial; drop --trials")
        if self.episodes < 1:
            raise ValueError(f"episodes must be at least 1, got {self.episodes}")
        if not 0.0 <= self.noise <= 0.05:
            raise ValueError(f"noise beta must be in [0, 0.05] metres, got {self.noise}")
        if not 16 <= self.camera_size <= 1024:
            raise ValueError(f"camera size must be in 16..1024 pixels, got {self.camera_size}")
        if self.plan and self.episodes != len(self.plan):
            raise ValueError(f"a plan of {len(self.plan)} episodes records {len(self.plan)} episodes, not {self.episodes}")


def recorder_config_of(stored: dict) -> RecorderConfig:
    """A session manifest's recorder config, its demonstrator's settings read as
    :func:`~patchdata.experts.observed.search_config_of` does (the legacy ones where absent)."""
    return replace(RecorderConfig.from_dict(stored), demonstrator=search_config_of(stored))


def episode_trial(episode: int, n_trials: int, trials: tuple[int, ...] = ()) -> int:
    """Episodes cycle through the task's trials (or ``trials``) in order."""
    return int(trials[episode % len(trials)]) if trials else episode % n_trials


def episode_seed(config: RecorderConfig, episode: int) -> int:
    """Each episode has its own seed (perception error, start jitter, DART noise)."""
    return config.seed * 100_003 + episode


def episode_start(config: RecorderConfig, episode: int, n_trials: int) -> tuple[int, int]:
    """The ``(trial, reset seed)`` of ``episode``: the plan's entry, or the usual sequence
    (:func:`episode_trial`, :func:`episode_seed`)."""
    if config.plan:
        trial, seed = config.plan[episode]
        return int(trial), int(seed)
    return episode_trial(episode, n_trials, tuple(config.trials)), episode_seed(config, episode)
