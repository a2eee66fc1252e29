"""Inspect trained model bundles.

`patchdata models info DIR` prints what the bundle is (model type, bundle schema), what it
was trained on (each session with its mode, episode and demonstration counts and
fingerprint), its configuration, its metrics and plots, and every sub-bundle the same way.

Examples:
    patchdata models info models/hybrid
    patchdata models info models/hybrid --json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata models``."""
    parser.add_argument("action", choices=("info",), help="info: describe a bundle")
    parser.add_argument("dir", type=Path, metavar="DIR", help="a bundle directory written by `patchdata train`")
    parser.add_argument("--json", action="store_true", help="print config.json and metrics.json of the bundle and its parts")


def _as_json(path: Path) -> dict:
    from patchdata.models.bundle import read_config, read_metrics

    doc = read_config(path)
    return {**doc, "metrics": read_metrics(path), "parts": {name: _as_json(path / name) for name in doc.get("parts", [])}}


def run(args: argparse.Namespace) -> int:
    """Describe the bundle."""
    from patchdata.models.bundle import BundleError, describe

    try:
        if args.json:
            import json

            print(json.dumps(_as_json(args.dir), indent=2))
        else:
            print(describe(args.dir))
    except BundleError as exc:
        raise CliError(str(exc)) from None
    return 0
