"""Fit the transition model's k_0 to a recorded session and compare it with the configured one.

Reads every labelled plan transition from the session's MCAP files and fits k_0 for position
and rotation by maximum likelihood (``patchdata.anomaly.fit_k0``: under the model the error
of a move of length d is N(0, (k_0 d)^2)). By default only transitions labelled expected
enter the fit (the nominal ones); --all uses every transition. Prints the fitted k_0 next to
the k_0 the session was labelled with, and how many transitions each model would flag.

Example:
    patchdata fit-k0 datasets/patch-21
    patchdata fit-k0 datasets/patch-21 --all --json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata fit-k0``."""
    parser.add_argument("dir", type=Path, metavar="DIR", help="session directory")
    parser.add_argument("--all", action="store_true", help="fit on every transition, not only those labelled expected")
    parser.add_argument("--min-move", type=float, default=0.01, metavar="M", help="shortest move (metres) that enters the position fit (default: 0.01)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _configured_model(session):
    from patchdata.anomaly import TransitionModel
    from patchdata.dataset.mcap_episode import read_episode

    for path in session.episode_paths():
        episode = read_episode(path, with_images=False)
        if "config.json" in episode.attachments:
            detector = json.loads(episode.attachments["config.json"]).get("detector")
            if detector:
                return TransitionModel.from_dict(detector)
    return TransitionModel()


def run(args: argparse.Namespace) -> int:
    """Fit, then print the fitted and the configured k_0."""
    from patchdata.anomaly import AnomalyDetector, fit_k0
    from patchdata.dataset.mcap_episode import DamagedEpisodeError
    from patchdata.dataset.readers import read_transitions
    from patchdata.dataset.session import Session, SessionError

    session = Session(args.dir)
    if not session.root.exists() or not session.exists():
        raise CliError(f"no session at {args.dir}; give the directory `patchdata record --out` wrote")
    try:
        transitions = read_transitions(session)
        configured = _configured_model(session)
    except (SessionError, DamagedEpisodeError) as exc:
        raise CliError(str(exc)) from None
    used = transitions if args.all else [t for t in transitions if not t.unexpected]
    if not used:
        raise CliError(f"{args.dir} holds no {'' if args.all else 'expected '}transitions to fit k_0 on; record episodes with a plan first")
    fitted = fit_k0(used, configured, min_move_m=args.min_move)

    def flagged(model) -> int:
        detector = AnomalyDetector(model)
        return sum(detector.label(t.start, t.expected, t.observed).unexpected for t in transitions)

    result = {
        "session": str(args.dir),
        "transitions": len(transitions),
        "fitted_on": len(used),
        "configured": {"k0_pos": configured.k0_pos, "k0_rot": configured.k0_rot, "unexpected": flagged(configured)},
        "fitted": {"k0_pos": round(fitted.k0_pos, 4), "k0_rot": round(fitted.k0_rot, 4), "unexpected": flagged(fitted)},
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"session {args.dir}: {len(transitions)} transitions, k_0 fitted on {len(used)} ({'all' if args.all else 'labelled expected'})")
    print(f"{'':<12} {'k0_pos':>8} {'k0_rot':>8} {'unexpected':>11}")
    print(f"{'configured':<12} {configured.k0_pos:>8.4f} {configured.k0_rot:>8.4f} {result['configured']['unexpected']:>11}")
    print(f"{'fitted':<12} {fitted.k0_pos:>8.4f} {fitted.k0_rot:>8.4f} {result['fitted']['unexpected']:>11}")
    return 0
