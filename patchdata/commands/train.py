"""Train models offline from recorded sessions (the simulator never runs) into bundles.

The jobs (listed below) are registered in trainers/jobs.py: each job's name, its config
class and its fit function; `all` trains a hybrid's every model into one bundle.

Examples:
    patchdata train failure-map --session datasets/patch-21 --out models/fm
    patchdata train skill --session datasets/patch-21 --demos 5 --camera wrist --out models/skill-5
    patchdata train dmp --session datasets/full-21-obstacle --out models/dmp
    patchdata train imitation --policy act --steps 300 --session datasets/full-21-obstacle --out models/act
    patchdata train all --session datasets/patch-21 --full-demo-session datasets/full-21-obstacle --out models/hybrid
    patchdata train all --session datasets/patch-21 --session datasets/corrections-21 --out models/patch-21-corrected
    patchdata models info models/hybrid

A corrections session (record --mode corrections) trains together with the patch session(s)
(repeat --session); --demos N counts demonstrations only, and adds every corrections episode.
Alone it trains a skill (train skill), but not a failure map, initiation set or `train all`.

A bundle (docs/training.md) is a directory with config.json (every hyper-parameter, the
sessions with their fingerprints, library versions), the weights (safetensors / skops /
npz), metrics.json and plots. --out must not exist: bundles are never overwritten.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import add_config_option, default_note
from patchdata.vocabulary import Frame


def _key_value(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    return key, value


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata train``; the jobs are listed from their registry."""
    from trainers.jobs import Jobs, describe_jobs, job_names

    jobs = Jobs()

    parser.epilog = f"jobs:\n{describe_jobs()}"
    parser.add_argument("job", choices=job_names(), help="what to train (listed below)")
    parser.add_argument("--session", type=Path, action="append", default=[], metavar="DIR", help="a recorded session (repeat to combine sessions)")
    parser.add_argument(
        "--full-demo-session", type=Path, action="append", default=[], metavar="DIR", help="all: full-demo session(s) for the DMP and the imitation policy"
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="the new bundle directory, e.g. models/NAME (must not exist)")
    parser.add_argument(
        "--demos",
        type=int,
        default=None,
        metavar="N",
        help="use only the first N demonstrations in episode order (the failure map: the episodes up to the N-th demo)",
    )
    add_config_option(parser, "--seed", jobs.skill, "seed", "seed of every fit", type=int)
    parser.add_argument(
        "--camera", default=None, help=f"camera of the VAE / skill / forest policy {default_note(jobs.skill, 'camera', ', see docs/training.md')}"
    )
    parser.add_argument(
        "--frame",
        choices=tuple(Frame),
        default=None,
        help=f"frame of the skill's pose input and the initiation set {default_note(jobs.skill, 'frame')}",
    )
    parser.add_argument(
        "--skill-inputs",
        choices=("observation", "paper"),
        default=None,
        help=f"the skill's formulation: observation (docs/training.md says why) or paper (VAE z + pose) {default_note(jobs.skill, 'inputs')}",
    )
    parser.add_argument(
        "--features",
        default=None,
        help=f"failure-map feature set: absolute, relative, absolute+action, relative+action {default_note(jobs.failure_map, 'features')}",
    )
    add_config_option(parser, "--method", jobs.failure_map, "method", "failure map: exact GP, sparse GP or by size", choices=("auto", "exact", "sparse"))
    parser.add_argument("--epochs", type=int, default=None, help=f"VAE epochs {default_note(jobs.vae, 'epochs')}")
    parser.add_argument("--image-size", type=int, default=None, metavar="PX", help="VAE input size (default: as recorded)")
    parser.add_argument("--max-frames", type=int, default=None, metavar="N", help="VAE: train on at most N frames (evenly subsampled)")
    add_config_option(parser, "--policy", jobs.imitation, "policy", "imitation policy", choices=("forest", "act", "diffusion"))
    parser.add_argument("--steps", type=int, default=None, help=f"lerobot policy: training steps {default_note(jobs.imitation, 'steps')}")
    parser.add_argument("--batch-size", type=int, default=None, help=f"lerobot policy: batch size {default_note(jobs.imitation, 'batch_size')}")
    parser.add_argument("--policy-cameras", default=None, metavar="A,B", help="lerobot policy: cameras it sees (default: every camera)")
    parser.add_argument(
        "--policy-set", type=_key_value, action="append", default=[], metavar="KEY=VALUE", help="lerobot policy: a --policy.KEY=VALUE setting (repeatable)"
    )
    parser.add_argument(
        "--episode", type=int, default=None, help="dmp: the full-demo episode to learn from (default: the paper's, rectangle from the oval cell)"
    )
    parser.add_argument("--no-imitation", action="store_true", help="all: skip the imitation policy")
    parser.add_argument(
        "--no-paper-skill", action="store_true", help="all: skip the paper's skill formulation and its VAE (e.g. sweep bundles that only hybrid-N reads)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads and processes of the grid searches and CV folds (default: the cores this process may use, at most 2)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _jobs(args: argparse.Namespace):
    from dataclasses import replace

    from trainers.jobs import Jobs

    jobs = Jobs().with_seed(args.seed).with_jobs(args.threads_resolved)
    if args.camera:
        jobs = jobs.with_camera(args.camera)
    if args.frame:
        jobs = replace(
            jobs,
            skill=replace(jobs.skill, frame=args.frame),
            initiation=replace(jobs.initiation, frame=args.frame),
            imitation=replace(jobs.imitation, frame=args.frame),
        )
    if args.skill_inputs:
        jobs = replace(jobs, skill=replace(jobs.skill, inputs=args.skill_inputs))
    fm = jobs.failure_map
    if args.features:
        from patchdata.models.features import FEATURE_SETS

        if args.features not in FEATURE_SETS:
            raise CliError(f"unknown feature set {args.features!r}; one of {', '.join(FEATURE_SETS)}")
        fm = replace(fm, features=args.features)
    jobs = replace(jobs, failure_map=replace(fm, method=args.method))
    vae = jobs.vae
    if args.epochs is not None:
        vae = replace(vae, epochs=args.epochs)
    if args.image_size is not None:
        vae = replace(vae, image_size=args.image_size)
    if args.max_frames is not None:
        vae = replace(vae, max_frames=args.max_frames)
    imitation = replace(jobs.imitation, policy=args.policy)
    if args.steps is not None:
        imitation = replace(imitation, steps=args.steps)
    if args.batch_size is not None:
        imitation = replace(imitation, batch_size=args.batch_size)
    if args.policy_cameras:
        imitation = replace(imitation, cameras=tuple(c.strip() for c in args.policy_cameras.split(",") if c.strip()))
    if args.policy_set:
        imitation = replace(imitation, policy_overrides=dict(args.policy_set))
    dmp = jobs.dmp if args.episode is None else replace(jobs.dmp, episode=args.episode)
    return replace(jobs, vae=vae, imitation=imitation, dmp=dmp)


def _threads(requested: int | None) -> int:
    if requested:
        return max(1, requested)
    try:
        return max(1, min(2, len(os.sched_getaffinity(0))))
    except AttributeError:
        return max(1, min(2, os.cpu_count() or 1))


def run(args: argparse.Namespace) -> int:
    """Check the inputs, run the job, write the bundle."""
    if args.out.exists():
        raise CliError(f"{args.out} exists already; pass a new --out directory (bundles are never overwritten)")
    if not args.session:
        raise CliError("no session given; pass --session DIR (a directory `patchdata record` wrote)")
    if args.full_demo_session and args.job != "all":
        raise CliError(f"--full-demo-session is an option of `train all`; for `train {args.job}` pass the session with --session")
    if args.demos is not None and args.demos < 1:
        raise CliError(f"--demos must be at least 1, got {args.demos}")
    from patchdata._runtime import limit_threads

    threads = _threads(args.threads)
    limit_threads(threads)
    args.threads_resolved = threads

    from patchdata.models.bundle import BundleError
    from trainers.sessions import DataError, open_sessions

    try:
        jobs = _jobs(args)
        refs = open_sessions(args.session)
        full_refs = open_sessions(args.full_demo_session) if args.full_demo_session else []
        progress = not args.quiet
        if args.job == "all":
            from trainers.train import train_all

            path, timings = train_all(
                refs, full_refs, jobs, args.out, args.demos, progress, imitation=not args.no_imitation, paper_skill=not args.no_paper_skill
            )
            total = timings["total"]
            print(
                f"wrote {path}  ({', '.join(f'{k} {v["wall_s"]:.1f} s' for k, v in timings.items() if k != 'total')}; total {total['wall_s']:.1f} s wall, {total['cpu_s']:.1f} s CPU)"
            )
        else:
            from trainers.jobs import run_job

            result = run_job(args.job, refs, jobs, args.demos, progress)
            path = result.save(args.out, sessions=[r.to_dict() for r in refs])
            print(f"wrote {path}")
    except (DataError, BundleError) as exc:
        raise CliError(str(exc)) from None
    from patchdata.models.bundle import describe

    print(describe(path))
    return 0
