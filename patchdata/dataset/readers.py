"""Typed readers of a recorded session: its transitions and its episode identity.

The MCAP files are the source of truth; these readers return patchdata's own types
(:class:`~patchdata.anomaly.Transition`) so an analysis can be fed straight from a recorded
session, e.g. ``fit_k0``.

LeRobot numbers only the episodes it holds (an episode without frames has none), so its
``episode_index`` and patchdata's episode number differ once such an episode exists; every
LeRobot frame carries patchdata's number in the ``patchdata_episode`` column (schema 2.0),
and :func:`lerobot_episode_map` maps between the two.

Usage::

    from patchdata.anomaly import fit_k0
    from patchdata.dataset.readers import read_transitions
    from patchdata.dataset.session import Session
    session = Session(Path("datasets/patch-21"))
    transitions = read_transitions(session)                 # list[Transition]
    fitted = fit_k0(t for t in transitions if not t.unexpected)
    lerobot_episode_map(session)                            # {patchdata episode: LeRobot episode_index}
"""

from __future__ import annotations

from patchdata.anomaly import Transition
from patchdata.dataset import schema
from patchdata.dataset.mcap_episode import EpisodeData
from patchdata.dataset.session import Session, read_episodes


def episode_transitions(episode: EpisodeData) -> list[Transition]:
    """The labelled plan transitions of one episode, in order."""
    return [Transition.from_dict(record["transition"]) for record in episode.transitions]


def read_transitions(session: Session) -> list[Transition]:
    """Every labelled plan transition of the session, episode by episode."""
    episodes, _ = read_episodes(session, with_images=False)
    return [t for ep in episodes for t in episode_transitions(ep)]


def lerobot_episode_map(session: Session) -> dict[int, int]:
    """patchdata episode number -> LeRobot ``episode_index`` for every episode LeRobot holds."""
    import pandas as pd

    files = sorted((session.lerobot_root / "data").rglob("*.parquet"))
    if not files:
        return {}
    frames = pd.concat([pd.read_parquet(f, columns=None) for f in files], ignore_index=True)
    if schema.EPISODE_FEATURE in frames.columns:
        pairs = frames[[schema.EPISODE_FEATURE, "episode_index"]].drop_duplicates()
        return {int(_scalar(a)): int(b) for a, b in zip(pairs[schema.EPISODE_FEATURE], pairs["episode_index"])}
    # schema 1.x: LeRobot holds the episodes with frames, in patchdata's order
    episodes, _ = read_episodes(session, with_images=False)
    with_frames = [int(ep.summary["episode"]) for ep in episodes if ep.n_frames]
    return {number: index for index, number in enumerate(with_frames)}


def _scalar(value) -> int:
    try:
        return int(value[0])
    except (TypeError, IndexError):
        return int(value)
