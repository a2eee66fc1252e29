"""Look at recorded episodes in Rerun: cameras, 3D scene, actions, transitions, outcome.

Each episode's MCAP file becomes one Rerun recording (timelines `frame_index` and
`timestamp`, Z-up world) with a default layout: the three cameras, the 3D scene (table,
board, true and perceived slots, obstacle, the held piece, the end-effector trail, the
plan's waypoints with expected against observed states), the robot itself (the Panda's
meshes moved by forward kinematics of the recorded state; a translucent "ghost" of the
planner's model at the current waypoint; the expected and the observed arm side by side at
an unexpected transition; a layer that can be hidden), time series of intended against
executed actions, contact and phase, a marker with its reason at every unexpected
transition, an evaluated episode's decisions (predicted failure, initiation sample,
hand-over), and the episode's metadata and outcome. Whole episodes are logged as columns: an
episode of about 300 frames with the robot takes about 0.2 s after Python's start-up. See
docs/viewer.md.

Where it goes: --save FILE.rrd writes a file (open it later with `rerun FILE.rrd`; with
several episodes one file each, FILE_episode_NNNNNN.rrd); --spawn opens a viewer (needs a
display); --connect URL streams to a viewer running there. Without any, a viewer is spawned
when there is a display.

Examples:
    patchdata view datasets/patch-21                          # episode 0 in a new viewer
    patchdata view datasets/patch-21 --episode 3 --save runs/ep3.rrd
    patchdata view datasets/patch-21 --all --save runs/patch-21.rrd
    patchdata view datasets/patch-21 --all --connect rerun+http://127.0.0.1:9876/proxy
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from patchdata.cli import CliError


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata view``."""
    parser.add_argument("dir", type=Path, metavar="DIR", help="session directory")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--episode", type=int, default=None, metavar="N", help="episode index to view (default: the first finished episode)")
    which.add_argument("--all", action="store_true", help="view every finished episode, one recording each")
    sink = parser.add_mutually_exclusive_group()
    sink.add_argument("--save", type=Path, metavar="FILE.rrd", help="write a .rrd file instead of showing a viewer")
    sink.add_argument("--spawn", action="store_true", help="spawn a native Rerun viewer (needs a display; the default when there is one)")
    sink.add_argument("--connect", metavar="URL", help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")


def _ranges(indices: list[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``'0..2, 5'``."""
    out, start = [], None
    for i, value in enumerate(indices):
        if start is None:
            start = value
        if i + 1 == len(indices) or indices[i + 1] != value + 1:
            out.append(str(start) if start == value else f"{start}..{value}")
            start = None
    return ", ".join(out)


def select_episodes(root: Path, episode: int | None, every: bool) -> list[Path]:
    """The MCAP files to view, or a CliError naming the problem and the fix."""
    from patchdata.dataset.session import Session

    if not root.exists():
        raise CliError(f"no session at {root}: the directory does not exist; record one with `patchdata record --out {root}`")
    session = Session(root)
    if not session.exists():
        raise CliError(f"{root} holds no session (no manifest.json and no episodes/*.mcap); give the directory `patchdata record --out` wrote")
    paths = session.episode_paths()
    if not paths:
        hint = f"; `patchdata recover {root}` sets aside what was in flight" if session.partial_files() else ""
        raise CliError(f"{root} has no finished episodes to view{hint}")
    if every:
        return paths
    indices = session.finished_episodes()
    if episode is None:
        return paths[:1]
    if episode not in indices:
        raise CliError(f"episode {episode} is not in {root}; it holds episode{'s' if len(indices) > 1 else ''} {_ranges(indices)} (pass --episode N or --all)")
    return [paths[indices.index(episode)]]


def save_paths(save: Path, episodes: list[Path]) -> list[Path]:
    """Where each episode's .rrd goes: ``save`` itself for one, ``<stem>_episode_NNNNNN.rrd`` for several."""
    if save.suffix != ".rrd":
        raise CliError(f"--save {save}: the file name must end in .rrd, e.g. {save.with_suffix('.rrd')}")
    if len(episodes) == 1:
        return [save]
    return [save.with_name(f"{save.stem}_{p.stem}.rrd") for p in episodes]


def run(args: argparse.Namespace) -> int:
    """Log the chosen episodes to a file or a viewer; print one line per episode."""
    paths = select_episodes(args.dir, args.episode, args.all)
    from patchdata.viewer.live import ViewerUnavailable, check_viewer_url, spawn_viewer

    url = None
    targets: list[Path | None] = [None] * len(paths)
    if args.save is not None:
        targets = list(save_paths(args.save, paths))
        for target in targets:
            target.parent.mkdir(parents=True, exist_ok=True)
    else:
        try:
            if args.connect:
                url = check_viewer_url(args.connect)
            else:
                url = spawn_viewer(
                    instead=(
                        f"write a file with `patchdata view {args.dir} --save FILE.rrd` and open it with `rerun FILE.rrd` where there is a display, "
                        "or stream to a viewer running elsewhere with --connect URL"
                    )
                )
        except ViewerUnavailable as exc:
            raise CliError(str(exc)) from None

    from patchdata.dataset.mcap_episode import DamagedEpisodeError, read_episode
    from patchdata.viewer.blueprint import episode_blueprint
    from patchdata.viewer.episode_log import camera_order, episode_fps, log_episode, new_recording

    for path, target in zip(paths, targets):
        start = time.perf_counter()
        try:
            episode = read_episode(path)
        except DamagedEpisodeError as exc:
            raise CliError(str(exc)) from None
        rec = new_recording(episode)
        blueprint = episode_blueprint(camera_order(episode.images), episode_fps(episode))
        if target is not None:
            rec.save(target, default_blueprint=blueprint)
        else:
            rec.connect_grpc(url, default_blueprint=blueprint)
        log_episode(rec, episode)
        try:
            rec.flush()
        except RuntimeError as exc:
            raise CliError(f"could not send {path.name} to the viewer at {url}: {exc}") from None
        finally:
            rec.disconnect()
        summary = episode.summary
        where = target if target is not None else url
        print(
            f"{path.stem}: trial {summary.get('trial')}, {summary.get('outcome')}, {episode.n_frames} frames, "
            f"{summary.get('unexpected', 0)} unexpected of {summary.get('transitions', 0)} transitions -> {where} ({time.perf_counter() - start:.1f} s)"
        )
    if args.save is not None:
        print(f"open with: rerun {' '.join(str(t) for t in targets)}")
    return 0
