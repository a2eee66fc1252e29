"""The ``patchdata`` command line: one console script, one subcommand per job.

Each subcommand lives in ``patchdata/commands/<name>.py`` with two functions,
``configure(parser)`` (its options) and ``run(args) -> int`` (the job). Heavy imports
(robosuite, torch, lerobot) happen inside ``run``, so ``patchdata --help`` and argument
errors are instant.

Usage::

    patchdata tasks
    patchdata render --task shape-insertion --trial 3 --obstacle --out runs/render
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS: dict[str, str] = {
    "tasks": "List the registered tasks with their trial counts.",
    "render": "Render both cameras of a task trial and print true and perceived poses.",
    "trial": "Run the open-loop insertion probe on trials and report outcomes.",
    "plan": "Run the pure-planner baseline (plan, execute, detect anomalies) on trials.",
    "record": "Record a session (Algorithm 1): plans, labelled transitions and DART demos.",
    "info": "Summarise and validate a recorded session.",
    "recover": "Rebuild a session's LeRobot dataset, table and manifest from its MCAP files.",
    "migrate": "Rewrite an older session's derived views and manifest in the current schema.",
    "view": "Show recorded episodes in Rerun (cameras, 3D scene, actions, transitions).",
    "fit-k0": "Fit the transition model's k_0 to a recorded session's transitions.",
    "eval": "Evaluate the hybrid controller against the planner, DMP and imitation baselines.",
    "demo": "The end-to-end main job: record, train, evaluate, print one results table.",
    "train": "Train models offline from recorded sessions into bundles (failure map, VAE, skill, ...).",
    "models": "Inspect trained model bundles: what, trained on what, metrics.",
    "suggest": "Rank (trial, seed) pairs where the next demonstration helps most; write a plan `record --plan` follows.",
    "improve": "The data-centric loop: train, evaluate, suggest or correct, record, repeat; success against demonstrations.",
}
"""Subcommand name -> one-line help; the module is patchdata.commands.<name>."""


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one clear line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser with every subcommand's options."""
    parser = _Parser(prog="patchdata", description="Record, train and evaluate plan-patching skills on simulated Franka tasks.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text in COMMANDS.items():
        module = importlib.import_module(f"patchdata.commands.{name.replace('-', '_')}")
        cmd = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip(), formatter_class=argparse.RawDescriptionHelpFormatter)
        module.configure(cmd)
        cmd.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``patchdata`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._module.run(args) or 0)
    except CliError as exc:
        print(f"patchdata {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from patchdata.dataset.errors import SessionError

        if not isinstance(exc, SessionError):
            raise
        # e.g. a session of a newer schema met by a command that does not catch it itself
        print(f"patchdata {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"patchdata {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
