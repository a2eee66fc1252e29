"""Record a session: the paper's Algorithm 1 over the task's trials.

Each episode plans on the approximate model, executes the plan on the true simulation and
labels every transition; at the first unexpected one the plan stops and the expert
finishes the task from that state, with DART noise on every executed action (intended and
executed actions are both stored). Episodes without an unexpected transition are stored
too. With --mode full-demo the planner only grasps the piece and the expert carries and
inserts it the whole way (the data the DMP and imitation baselines learn from).

With --mode corrections --models BUNDLE (DAgger) the episodes run the hybrid controller of
Algorithm 2 with BUNDLE's failure map, initiation set and learned observation skill, and while
the skill acts the scripted observation-only demonstrator labels every state it visits: each
such frame (phase skill_corrected) stores the demonstrator's action for that observation as
the intended action (the training label) and the skill's as the executed one -- the learner
drives, without DART noise. The planner's part is the hybrid's. `patchdata train` uses these
frames with the demonstrations (train all --session PATCH --session CORRECTIONS).

With --mode corrections --expert keyboard (or spacemouse) a person labels instead (HG-DAgger):
the viewer window opens when the skill starts to act and follows it in real time; Shift+T takes
over when it goes wrong, Shift+G gives control back, Enter ends the episode. The skill's own
frames are phase skill (no label); the person's are expert_takeover: the person's action is the
intended one (the training label), executed with DART noise on each key step as in a
demonstration (--noise and --teleop-noise-fraction, defaults below). `patchdata train` learns
from the person's frames only, weighted like the demonstrations' frames; --workers must be 1.
    patchdata record --mode corrections --expert keyboard --models models/patch-21 --episodes 7 --out datasets/hg-dagger-7
--trials picks the trials the episodes cycle through (any mode).

With --plan PLAN.json (written by `patchdata suggest`) the session records exactly the plan's
(trial, reset seed) pairs, in order, instead of that sequence; the plan is kept in the
manifest's config, so --resume continues it. Everything else is recorded as usual.

Output (docs/data-format.md): one MCAP file per episode, a LeRobot v3 dataset, a Parquet
table of transitions and a manifest. Killing the recorder loses at most the episode in
flight; --resume continues; `patchdata recover DIR` rebuilds the derived data.

Examples:
    patchdata record --task shape-insertion --episodes 21 --out datasets/patch-21
    patchdata record --task shape-insertion --episodes 1 --obstacle --mode full-demo --out datasets/dmp-demo
    patchdata record --episodes 42 --out datasets/patch-21 --resume --workers 2
    patchdata record --plan runs/next.json --out datasets/suggested-1     # the pairs `patchdata suggest` chose
    patchdata record --mode corrections --models models/patch-21 --episodes 21 --seed 1 --out datasets/corrections-21
    patchdata record --mode corrections --models models/patch-21 --trials 3,7 --episodes 4 --workers 2 --out datasets/corrections-4
    patchdata record --episodes 3 --out datasets/live --viz          # watch it in a Rerun viewer
    patchdata record --episodes 3 --out datasets/live --viz rerun+http://127.0.0.1:9876/proxy
    patchdata record --episodes 200 --out datasets/big --ray                  # a local Ray instance
    patchdata record --episodes 2000 --out datasets/big --ray HEAD:6379       # a Ray cluster

--ray runs the episodes on Ray actors (one simulator each, for many episodes): with no
address on a new local Ray instance (or the cluster RAY_ADDRESS names), with one on that
cluster. Workers need no shared directory: every finished episode file streams back to this
process, which alone writes the session. --workers K then sets the number of actors
(default: one per CPU of the cluster); without --ray it is the local process pool, and Ray
is never imported. A worker lost mid-episode costs that episode only: it is run again on a
new actor, and a line says so. This process killed, --resume records only the missing
episodes. docs/scaling.md has the cluster set-up and what to expect at scale.

A human session (--expert keyboard or spacemouse) opens MuJoCo's viewer at each hand-over
and prints the keys (docs/recording.md, "Giving a demonstration"). The view frames the piece
and the goal from the side (chosen from the perceived poses), with a side view inset at a
right angle (square to the perceived slot at a patch hand-over); the panel shows the
recorder's outcome check live (in the slot, partly, not; where the piece is from the slot in
the view's directions: mm right/left, away/towards you, degrees turned) and what to do next:
lift it 3 mm, turn and move it by those numbers in fine steps, lower it. DART noise on a key step is --teleop-noise-fraction of the step (at most
--noise), so a 1 mm fine step stays about 1 mm; pressing down stops --teleop-press-depth below
the contact (no wind-up).
    patchdata record --expert keyboard --episodes 3 --out datasets/human-3
    patchdata record --expert keyboard --mode full-demo --obstacle --episodes 1 --teleop-step 0.005 --out datasets/human-dmp

--viz streams every episode live to a Rerun viewer while it records (one recording per
episode, the layout of `patchdata view`): with no URL it spawns a viewer, which needs a
display; with a URL it streams to a viewer already running there. With --workers K every
worker streams its own episodes to the same viewer.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from patchdata.cli import CliError
from patchdata.commands.common import add_config_option, add_parallel_arguments, default_note, add_task_argument, check_obstacle, connect_ray, resolve_task

if TYPE_CHECKING:
    from patchdata.viewer.live import LiveViewer

CAMERAS = ("goal", "wrist", "overhead", "angled")
"""The teleoperation cameras (patchdata.experts.teleop_viewer.CAMERAS, kept light to import)."""
VIZ_SPAWN = "spawn"
"""The value of a bare --viz: spawn a viewer."""


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata record``; defaults from :class:`recorders.config.RecorderConfig`."""
    from recorders.config import RecorderConfig

    defaults = RecorderConfig()
    add_task_argument(parser)
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help=f"number of episodes; they cycle through the trials in order {default_note(defaults, 'episodes', ', or one per --trials trial')}",
    )
    parser.add_argument(
        "--plan",
        type=Path,
        default=None,
        metavar="PLAN.json",
        help="record exactly the (trial, reset seed) pairs of this plan, in order, instead of the usual sequence "
        "(a file `patchdata suggest --out` wrote; it sets the number of episodes)",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="session directory, e.g. datasets/NAME")
    parser.add_argument("--obstacle", action="store_true", help="place the obstacle (shape-insertion)")
    parser.add_argument(
        "--expert",
        default=None,
        choices=("observed", "scripted", "keyboard", "spacemouse"),
        help="who finishes after a model failure: observed (a scripted demonstrator that acts only on what the learned skill "
        "observes: the default where the task has one, shape-insertion), scripted (the scripted expert on the true state: "
        "the default for the door), keyboard or spacemouse (a person)",
    )
    parser.add_argument(
        "--demonstrator",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a setting of the observation-only demonstrator (--expert observed, and the labeller of corrections), "
        "repeatable: strategy=spiral (the default: slide in, then spiral inwards around the perceived slot), slide (the "
        "straight slide of stop 25 and before) or raster; any other SearchConfig field, e.g. seated_drop_m=0.010 "
        "(docs/recording.md lists them; the manifest stores them all)",
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=None,
        metavar="BETA",
        help="DART noise: uniform in [-BETA, BETA] metres on each executed expert translation "
        f"(default: {defaults.noise}, the authors' 5 mm; "
        "in corrections mode none where the learner drives: on a person's take-over steps only)",
    )
    add_config_option(parser, "--seed", defaults, "seed", "session seed", type=int)
    parser.add_argument(
        "--mode",
        default="patch",
        choices=("patch", "full-demo", "corrections"),
        help="patch: expert only after a model failure (default); full-demo: expert from the grasp on; corrections: the hybrid "
        "with --models' learned skill driving while the observation-only demonstrator labels every state it visits (DAgger), "
        "or, with --expert keyboard or spacemouse, while a person watches and takes over where it goes wrong (HG-DAgger: "
        "Shift+T takes over, Shift+G hands back)",
    )
    parser.add_argument(
        "--models",
        type=Path,
        default=None,
        metavar="BUNDLE",
        help="corrections: the `patchdata train all` bundle whose failure map, initiation set and observation skill run the hybrid",
    )
    parser.add_argument("--trials", default=None, metavar="TRIALS", help="trials the episodes cycle through: all, 3, 0,3,7 or 0-6 (default: all)")
    add_config_option(parser, "--camera-size", defaults, "camera_size", "camera height and width", type=int, metavar="PX")
    parser.add_argument("--images", action="store_true", help="store LeRobot camera frames as images instead of video")
    parser.add_argument("--resume", action="store_true", help="continue the session in --out, recording only the missing episodes")
    add_parallel_arguments(parser)
    teleop = parser.add_argument_group("human expert (--expert keyboard or spacemouse)")
    add_config_option(
        teleop,
        "--teleop-step",
        defaults,
        "teleop.step_m",
        "hand translation of one key tap or of a full SpaceMouse deflection per step, metres",
        type=float,
        metavar="M",
    )
    add_config_option(teleop, "--teleop-fine-step", defaults, "teleop.fine_step_m", "the same with Ctrl held", type=float, metavar="M")
    add_config_option(
        teleop,
        "--teleop-time",
        defaults,
        "teleop.budget_s",
        f"seconds for one demonstration; + in the viewer adds {defaults.teleop.extend_s:g} s",
        type=float,
        metavar="S",
    )
    add_config_option(
        teleop,
        "--teleop-camera",
        defaults,
        "teleop.camera",
        "first camera of the viewer; Shift+C switches",
        note=", the piece and the goal from the side, with a side view inset",
        choices=CAMERAS,
    )
    add_config_option(
        teleop,
        "--teleop-noise-fraction",
        defaults,
        "teleop.noise_fraction",
        "DART noise of an operator step as a fraction of the step, at most --noise: uniform in [-F s, F s] per axis for a step of length s",
        note=": 5 mm on a 10 mm step, 0.5 mm on a 1 mm fine step; the paper's rule: high enough to make the skill reliable, "
        "not so high that the person cannot complete the task; 10 gives every step the whole --noise",
        type=float,
        metavar="F",
    )
    add_config_option(
        teleop,
        "--teleop-press-depth",
        defaults,
        "teleop.press_depth_m",
        "in contact, how far below the hand the commanded position may go, metres: pressing down never winds up",
        type=float,
        metavar="M",
    )
    parser.add_argument(
        "--viz",
        nargs="?",
        const=VIZ_SPAWN,
        default=None,
        metavar="URL",
        help="stream the session live to a Rerun viewer: spawn one (needs a display), or stream to the viewer at URL (rerun+http://HOST:PORT/proxy)",
    )


def live_viewer(viz: str) -> LiveViewer:
    """The LiveViewer of a --viz value (spawned, or checked at its URL), or a CliError saying why not."""
    from patchdata.viewer.live import LiveViewer, ViewerUnavailable

    try:
        if viz == VIZ_SPAWN:
            return LiveViewer.spawn()
        return LiveViewer.connect(viz)
    except ViewerUnavailable as exc:
        raise CliError(f"--viz: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Record, with a progress bar, then print the session summary."""
    spec = resolve_task(args.task)
    check_obstacle(spec, args.obstacle)
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers} is invalid; use 1 or more")
    if args.ray is not None and args.viz is not None:
        raise CliError("--viz streams from local workers only; drop --ray, or drop --viz and view the episodes afterwards with `patchdata view`")
    corrections = args.mode == "corrections"
    if corrections:
        _check_corrections(args, spec)
    elif args.models is not None:
        raise CliError(f"--models is read in --mode corrections only (the learned skill that drives); drop it for --mode {args.mode}")
    if args.expert is None:
        args.expert = "observed" if corrections else spec.default_expert
    from recorders.config import RecorderConfig

    if args.noise is None:
        args.noise = 0.0 if corrections and args.expert == "observed" else RecorderConfig().noise
    if args.ray is not None and args.expert not in ("scripted", "observed"):
        raise CliError(f"--expert {args.expert} needs a person at this machine; drop --ray (Ray workers run the scripted expert only)")
    if args.expert == "scripted" and spec.expert is None:
        raise CliError(f"{spec.id} has no scripted expert; record it with --expert keyboard or spacemouse")
    if args.expert == "observed" and spec.observed_expert is None:
        raise CliError(f"{spec.id} has no observation-only expert; record it with --expert scripted (or keyboard, spacemouse)")
    from patchdata.experts.observed import SearchConfig, parse_search_settings
    from patchdata.experts.teleop import TeleopConfig

    if args.demonstrator and args.expert != "observed" and not corrections:
        raise CliError(f"--demonstrator sets the observation-only demonstrator; --expert {args.expert} does not use it: drop it or use --expert observed")
    try:
        demonstrator = SearchConfig(**parse_search_settings(args.demonstrator))
    except ValueError as exc:
        raise CliError(f"--demonstrator {exc}") from None
    plan = _read_plan(args, spec) if args.plan is not None else ()
    trials: tuple[int, ...] = ()
    if args.trials is not None:
        from patchdata.commands.common import parse_trials

        if plan:
            raise CliError("--plan sets each episode's trial; drop --trials")
        trials = tuple(parse_trials(args.trials, spec.n_trials, spec.id))
    default_episodes = len(trials) if trials else RecorderConfig().episodes
    episodes = len(plan) if plan else (default_episodes if args.episodes is None else args.episodes)
    try:
        teleop = TeleopConfig(
            step_m=args.teleop_step,
            fine_step_m=args.teleop_fine_step,
            budget_s=args.teleop_time,
            camera=args.teleop_camera,
            noise_fraction=args.teleop_noise_fraction,
            press_depth_m=args.teleop_press_depth,
        )
        config = RecorderConfig(
            task=spec.id,
            episodes=episodes,
            obstacle=args.obstacle,
            expert=args.expert,
            noise=args.noise,
            seed=args.seed,
            mode=args.mode,
            camera_size=args.camera_size,
            use_videos=not args.images,
            teleop=teleop,
            demonstrator=demonstrator,
            plan=plan,
            models=str(args.models) if args.models is not None else "",
            trials=trials,
        )
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.expert not in ("scripted", "observed"):
        from patchdata.experts.teleop import check_device

        problem = check_device(args.expert)
        if problem:
            raise CliError(problem)
    from patchdata.dataset.session import SessionError

    try:
        from recorders.record import prepare_session

        _, effective, todo = prepare_session(args.out, config, args.resume)
    except SessionError as exc:
        raise CliError(str(exc)) from None
    with contextlib.ExitStack() as stack:
        ray_options = connect_ray(stack, args.ray)  # a cluster that cannot be reached: nothing written yet
        return _record(args, spec, config, effective, todo, ray_options)


def _check_corrections(args: argparse.Namespace, spec) -> None:
    """--mode corrections: one line for what it cannot do, before anything is written."""
    person = args.expert in ("keyboard", "spacemouse")
    if args.expert not in (None, "observed") and not person:
        raise CliError(
            f"--mode corrections is labelled by the observation-only demonstrator, a function of the skill's observation alone, or by a "
            f"person taking over; --expert {args.expert} cannot label the skill's states: drop --expert (or pass --expert observed, keyboard or spacemouse)"
        )
    if args.models is None:
        raise CliError("--mode corrections needs --models BUNDLE: the `patchdata train all` bundle whose learned skill drives while the demonstrator labels")
    if not person and spec.observed_expert is None:
        raise CliError(
            f"{spec.id} has no observation-only demonstrator to label corrections; label them yourself with --expert keyboard (HG-DAgger) or record shape-insertion"
        )
    if not person and args.noise is not None and args.noise != 0.0:
        raise CliError("--noise: corrections add no DART noise (the learned skill drives, the demonstrator only labels); drop --noise")
    if args.ray is not None:
        raise CliError("--mode corrections runs on local workers only (--workers K); drop --ray")
    if person and args.workers is not None and args.workers != 1:
        raise CliError(f"--workers {args.workers}: a person watches one episode at a time; drop --workers for --expert {args.expert}")
    from eval.corrections import CorrectionsError, check_bundle

    try:
        check_bundle(args.models, spec.id, person=person)
    except CorrectionsError as exc:
        raise CliError(f"--models: {exc}") from None


def _read_plan(args: argparse.Namespace, spec) -> tuple[tuple[int, int], ...]:
    """The (trial, seed) pairs of --plan, checked against --task, --obstacle and --episodes."""
    from patchdata.tasks import UnknownTaskError
    from patchdata.tasks import spec as task_spec
    from recorders.plan_file import PlanFileError, read_plan

    if args.episodes is not None:
        raise CliError("--plan sets the episodes (the plan's, in order); drop --episodes")
    try:
        plan = read_plan(args.plan)
    except PlanFileError as exc:
        raise CliError(str(exc)) from None
    try:
        planned = task_spec(plan.task)
    except UnknownTaskError:
        raise CliError(f"{args.plan} is a plan for task {plan.task!r}, which this patchdata does not know; see `patchdata tasks`") from None
    if planned.id != spec.id:
        raise CliError(f"{args.plan} is a plan for {planned.id}, not {spec.id}; pass --task {planned.id}")
    if plan.obstacle != args.obstacle:
        raise CliError(f"{args.plan} is a plan {'with' if plan.obstacle else 'without'} the obstacle; {'pass' if plan.obstacle else 'drop'} --obstacle")
    bad = [t for t, _ in plan.episodes if t >= spec.n_trials]
    if bad:
        raise CliError(f"{args.plan} asks for trial {bad[0]}, but {spec.id} has trials 0..{spec.n_trials - 1}; give a plan made for this task")
    return plan.episodes


def _record(args: argparse.Namespace, spec, config, effective, todo: list[int], ray_options) -> int:
    """The recording itself, once --out is checked (and Ray connected, with --ray)."""
    from tqdm import tqdm

    from patchdata.dataset.session import Session, SessionError
    from recorders.ray_pool import RayJobFailed, describe_loss
    from recorders.record import record_session

    viewer = live_viewer(args.viz) if args.viz is not None else None
    bar = tqdm(total=len(todo), unit="episode", desc=f"record {spec.id}")

    def on_episode(progress) -> None:
        bar.update(1)
        bar.set_postfix(unexpected=progress.unexpected, demos=progress.demos, fps=f"{progress.fps:.1f}")

    rebuild = {"bar": None}

    def on_rebuild(_episode: int) -> None:
        if rebuild["bar"] is None:
            bar.close()
            rebuild["bar"] = tqdm(total=len(Session(args.out).episode_paths()), unit="episode", desc="write LeRobot dataset")
        rebuild["bar"].update(1)

    def on_ray_event(event: dict) -> None:
        if event["event"] == "lost":
            bar.write(describe_loss(event))

    if ray_options is not None:
        ray_options = dataclasses.replace(ray_options, on_event=on_ray_event)
    workers = args.workers if args.workers is not None else (0 if ray_options is not None else 1)
    try:
        if config.mode == "corrections":
            from eval.corrections import record_corrections

            record_corrections(args.out, config, resume=args.resume, workers=workers, on_episode=on_episode, on_rebuild=on_rebuild, viewer=viewer)
        else:
            record_session(args.out, config, resume=args.resume, workers=workers, on_episode=on_episode, on_rebuild=on_rebuild, viewer=viewer, ray=ray_options)
    except KeyboardInterrupt:
        bar.close()
        done = len(Session(args.out).episode_paths())
        if config.mode == "corrections":
            from patchdata.dataset.session import resume_command

            again = resume_command(args.out, effective.to_dict())
        else:
            again = f"patchdata record --out {args.out} --episodes {effective.episodes} --resume"
        print(f"interrupted: {done} finished episodes kept in {args.out}; continue with `{again}`")
        return 130
    except SessionError as exc:
        raise CliError(str(exc)) from None
    except RayJobFailed as exc:
        bar.close()
        print(
            f"{exc}; the finished episodes are kept: continue with `patchdata record --out {args.out} --episodes {effective.episodes} --resume --ray`",
            file=sys.stderr,
        )
        return 1
    finally:
        bar.close()
        if rebuild["bar"] is not None:
            rebuild["bar"].close()
    from patchdata.commands.info import print_info
    from patchdata.dataset.validate import session_info

    print_info(session_info(args.out))
    return 0
