"""What ``patchdata suggest`` reads, checked: a bundle, the sessions it was trained on, an evaluation.

A bundle and a session belong together when the session's fingerprint
(:func:`trainers.sessions.session_fingerprint`: its episode list and the sizes of its files)
is one of those the bundle's ``config.json`` recorded for its training sessions, and every
session the bundle was trained on is given: only then are the scores the bundle's own view of
that data, and only then are the seeds already recorded all known. A session that gained
episodes since (``record --resume``) has a new fingerprint: train again. Everything that does
not fit is a :class:`SuggestError` with one line naming the problem and the fix.

``--eval DIR`` adds the hybrid's observed failures: ``DIR/results.json`` (``patchdata eval``)
must have evaluated this bundle (its ``config.models``) and hold a ``hybrid`` cell of the
sessions' task and obstacle; each trial's failure rate counts a failure 1 and a partial
insertion :data:`PARTIAL_WEIGHT`.

Usage::

    inputs = open_inputs(Path("models/patch-21"), [Path("datasets/patch-21")], eval_dir=Path("runs/eval"))
    inputs.task, inputs.obstacle, inputs.used_seeds, inputs.eval_failures
    models = load_scoring_models(inputs.bundle)       # the failure map and the initiation set
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

PARTIAL_WEIGHT = 0.5
"""How much a partial insertion counts as a failure in an evaluation's per-trial failure rate."""
SCORED_PARTS = ("failure_map", "initiation")
"""The bundle's parts the scores read."""


class SuggestError(ValueError):
    """Inputs ``patchdata suggest`` cannot use; the message names the problem and the fix."""


@dataclass(frozen=True)
class SuggestInputs:
    """A bundle with the sessions it was trained on (and, optionally, its evaluation), checked."""

    bundle: Path
    sessions: tuple
    """The :class:`trainers.sessions.SessionRef` of each given session."""
    task: str
    obstacle: bool
    used_seeds: frozenset[int]
    """Reset seeds of every episode already in the sessions."""
    eval_dir: Path | None = None
    eval_failures: dict[int, float] = field(default_factory=dict)
    """Trial -> the hybrid's failure rate in the evaluation (failure 1, partial :data:`PARTIAL_WEIGHT`)."""
    eval_episodes: dict[int, int] = field(default_factory=dict)
    """Trial -> how many evaluated hybrid episodes that rate is over."""


def _bundle_doc(bundle: Path) -> dict:
    from patchdata.models.bundle import BundleError, read_config

    if not Path(bundle).exists():
        raise SuggestError(f"no model bundle at {bundle}; train one with `patchdata train all --session SESSION --out {bundle}`")
    try:
        doc = read_config(bundle)
        if doc["model_type"] != "hybrid":
            raise SuggestError(f"{bundle} is a {doc['model_type']} bundle; suggest needs a bundle written by `patchdata train all`")
        missing = [p for p in SCORED_PARTS if p not in doc.get("parts", [])]
        if missing:
            raise SuggestError(f"{bundle} has no {', '.join(missing)} part; train it with `patchdata train all`")
        for part in SCORED_PARTS:
            read_config(Path(bundle) / part)
    except BundleError as exc:
        raise SuggestError(str(exc)) from None
    return doc


def _open_sessions(roots: list[Path]) -> list:
    from trainers.sessions import DataError, open_sessions

    try:
        return open_sessions([Path(r) for r in roots])
    except DataError as exc:
        raise SuggestError(str(exc)) from None


def check_belongs(bundle: Path, doc: dict, refs: list) -> None:
    """Refuse sessions the bundle was not trained on, or a subset of those it was (module docstring)."""
    trained = [s for s in doc.get("sessions", []) if isinstance(s, dict)]
    if not trained:
        raise SuggestError(f"{bundle} records no training session in its config.json; train it again with `patchdata train all`")
    by_print = {s.get("fingerprint"): s for s in trained}
    info = f"`patchdata models info {bundle}` lists them"
    for ref in refs:
        if ref.fingerprint in by_print:
            continue
        full = [s for s in (doc.get("config") or {}).get("full_demo_sessions", []) if isinstance(s, dict) and s.get("fingerprint") == ref.fingerprint]
        if full:
            raise SuggestError(
                f"{ref.root} is the full-demo session {bundle}'s DMP and imitation policy learned from; pass the patch session(s) it was trained on ({info})"
            )
        tasks = sorted({str(s.get("task")) for s in trained})
        if ref.task not in tasks:
            raise SuggestError(
                f"{bundle} was trained on {', '.join(tasks)} sessions, but {ref.root} records {ref.task}; pass a session the bundle was trained on ({info}) or train a bundle on {ref.root}"
            )
        obstacles = {bool(s.get("obstacle")) for s in trained}
        if ref.obstacle not in obstacles:
            how = "with" if ref.obstacle else "without"
            raise SuggestError(
                f"{ref.root} was recorded {how} the obstacle, {bundle} was trained on sessions {'without' if ref.obstacle else 'with'} it; pass a session the bundle was trained on ({info}) or train a bundle on {ref.root}"
            )
        same = [s for s in trained if s.get("name") == ref.name or Path(str(s.get("root"))).resolve() == ref.root.resolve()]
        if same:
            then = same[0]
            raise SuggestError(
                f"{ref.root} changed since {bundle} was trained on it (fingerprint {ref.fingerprint}, {len(ref.episodes)} episodes; "
                f"was {then.get('fingerprint')}, {len(then.get('episodes', []))}); train again with `patchdata train all --session {ref.root} --out NEW` and suggest from NEW"
            )
        names = ", ".join(f"{s.get('root')} ({s.get('fingerprint')})" for s in trained)
        raise SuggestError(
            f"{bundle} was not trained on {ref.root} (fingerprint {ref.fingerprint}) but on {names}; pass the session(s) it was trained on, or train a bundle on {ref.root}"
        )
    given = {r.fingerprint for r in refs}
    left = [s for s in trained if s.get("fingerprint") not in given]
    if left:
        raise SuggestError(
            f"{bundle} was also trained on {left[0].get('root')} (fingerprint {left[0].get('fingerprint')}); pass every session it was trained on (another --session), so no seed already recorded is suggested"
        )


def _used_seeds(refs: list) -> frozenset[int]:
    from patchdata.dataset.session import Session, SessionError

    seeds: set[int] = set()
    for ref in refs:
        try:
            manifest = Session(ref.root).read_manifest()
        except SessionError as exc:
            raise SuggestError(str(exc)) from None
        seeds.update(int(e["seed"]) for e in manifest.get("episodes", []) if e.get("seed") is not None)
    return frozenset(seeds)


def read_eval_failures(eval_dir: Path, bundle: Path, task: str, obstacle: bool) -> tuple[dict[int, float], dict[int, int]]:
    """Per trial, the hybrid's failure rate and episode count in ``eval_dir/results.json``."""
    path = Path(eval_dir) / "results.json"
    fix = "give a directory `patchdata eval --out` wrote, or drop --eval"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise SuggestError(f"no results.json in {eval_dir}; {fix}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SuggestError(f"{path} is damaged ({exc}); evaluate again, or drop --eval") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("cells"), list) or not isinstance(doc.get("episodes"), dict):
        raise SuggestError(f"{path} is not an evaluation's results (no cells and episodes); {fix}")
    models = (doc.get("config") or {}).get("models")
    if not models or Path(models).resolve() != Path(bundle).resolve():
        raise SuggestError(
            f"{eval_dir} evaluated the models in {models or 'no bundle'}, not {bundle}; evaluate this bundle "
            f"(`patchdata eval --models {bundle} --conditions hybrid --out DIR`) or drop --eval"
        )
    name = task.rsplit("-v", 1)[0]
    cells = [
        c for c in doc["cells"] if c.get("condition") == "hybrid" and str(c.get("task", "")).rsplit("-v", 1)[0] == name and bool(c.get("obstacle")) == obstacle
    ]
    if not cells:
        raise SuggestError(
            f"{path} has no hybrid cell of {task} {'with' if obstacle else 'without'} the obstacle; evaluate with --conditions hybrid, or drop --eval"
        )
    weights = {"failure": 1.0, "partial": PARTIAL_WEIGHT, "success": 0.0}
    totals: dict[int, list[float]] = {}
    for episode in doc["episodes"].get(cells[0]["key"], []):
        if episode.get("outcome") in weights and episode.get("trial") is not None:
            totals.setdefault(int(episode["trial"]), []).append(weights[episode["outcome"]])
    return {t: sum(v) / len(v) for t, v in totals.items()}, {t: len(v) for t, v in totals.items()}


def open_inputs(bundle: Path, sessions: list[Path], eval_dir: Path | None = None) -> SuggestInputs:
    """Open and check the bundle, its sessions and (optionally) its evaluation; SuggestError if they do not fit."""
    bundle = Path(bundle)
    doc = _bundle_doc(bundle)
    refs = _open_sessions(sessions)
    check_belongs(bundle, doc, refs)
    obstacles = {r.obstacle for r in refs}
    if len(obstacles) > 1:
        raise SuggestError("the sessions were recorded with and without the obstacle; suggest for one of them at a time")
    task, obstacle = refs[0].task, refs[0].obstacle
    failures, counts = read_eval_failures(eval_dir, bundle, task, obstacle) if eval_dir is not None else ({}, {})
    return SuggestInputs(bundle, tuple(refs), task, obstacle, _used_seeds(refs), None if eval_dir is None else Path(eval_dir), failures, counts)


def load_scoring_models(bundle: Path):
    """The bundle's failure map and initiation set as an :class:`eval.learned.HybridModels`
    (no skill: scoring never acts), so the map is evaluated along a plan exactly as the hybrid does."""
    from eval.learned import HybridModels

    try:
        return HybridModels.load(Path(bundle), skill_part=None)
    except Exception as exc:  # damaged weights: any loader error
        raise SuggestError(f"{bundle} is damaged ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); train the bundle again") from None
