"""How long viewing a recorded episode takes: bulk (columnar) logging against a per-value loop,
and what drawing the robot adds.

`patchdata view` logs a whole episode with one ``rr.send_columns`` call per entity
(:func:`patchdata.viewer.episode_log.log_episode`). The baseline here logs the same
entities and values, without the robot, with one ``rec.log`` call per value and frame, the
way a loop over the episode would. The robot layer (link meshes and per-frame link poses
from forward kinematics, the planner's arm, :mod:`patchdata.viewer.robot_log`) is timed as
bulk logging with it against bulk logging without it. Everything writes to an .rrd file in
the same process, one after the other, each repeated; the best run of each is printed (wall
and CPU seconds), and the ratios. Also printed: the time to read the MCAP file, the one-off
cost of building the robot model (robosuite's MJCF, the compile, the mesh clustering: the
first view only) and of reading it from its cache file (once per process), the .rrd size per episode with and without the robot (and for 50 episodes),
and what ``record --viz`` adds per recorded frame (the live logger, with raw images and the
robot, here into a file instead of a viewer).

    uv run python benchmarks/view_speed.py [DIR] [--episode 0] [--repeat 3]

Without DIR it first records one 128 px episode into a temporary session (about a minute).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def log_per_value(rec, episode, fps: int) -> None:
    """The baseline: the entities of ``log_episode``, one ``log`` call per value and frame."""
    import rerun as rr

    from patchdata.viewer import entities as E
    from patchdata.viewer.episode_log import episode_markdown, log_outcome, log_phase_event, log_plan, log_series_styles, log_transition, set_frame_time
    from patchdata.viewer.scene import log_frame_geometry, log_world

    log_world(rec, episode.metadata.get("task", ""))
    rec.log(E.EPISODE_INFO, rr.TextDocument(episode_markdown(episode.metadata, episode.summary), media_type=rr.MediaType.MARKDOWN), static=True)
    log_series_styles(rec)
    names: dict[str, None] = {}
    for tfs in episode.transforms:
        names.update(dict.fromkeys(tfs))
    log_frame_geometry(rec, names)
    pos = episode.state[:, :3]
    for i in range(episode.n_frames):
        set_frame_time(rec, i, fps)
        for camera, blobs in episode.images.items():
            rec.log(E.camera_entity(camera), rr.EncodedImage(contents=blobs[i], media_type="image/png"))
        for name, (p, q) in episode.transforms[i].items():
            rec.log(E.frame_entity(name), rr.Transform3D(translation=p, quaternion=q))
        rec.log(E.TRAJECTORY, rr.LineStrips3D([[pos[max(i - 1, 0)], pos[i]]], colors=[E.phase_color(episode.phase[i])], radii=0.0015))
        for dim, k in E.ACTION_DIMS:
            rec.log(E.action_entity(dim), rr.Scalars([float(episode.intended[i, k]), float(episode.executed[i, k])]))
        rec.log(E.CONTACT, rr.Scalars(float(episode.contact[i])))
        rec.log(E.PHASE, rr.Scalars(float(E.PHASE_CODES.get(episode.phase[i], -1))))
    for record in episode.plans:
        set_frame_time(rec, record["frame_index"], fps)
        log_plan(rec, record["plan"])
    for record in episode.transitions:
        set_frame_time(rec, record["frame_index"], fps)
        log_transition(rec, record)
    for event in episode.phase_events:
        set_frame_time(rec, event["frame_index"], fps)
        log_phase_event(rec, event["phase"], event.get("note", ""))
    set_frame_time(rec, episode.n_frames, fps)
    log_outcome(rec, episode.summary)


def frames_of(episode) -> list:
    """Rebuild the recorder's Frames (decoded images) from an episode, for the live logger."""
    from patchdata.dataset.mcap_episode import Frame

    out = []
    for i in range(episode.n_frames):
        s = episode.state[i]
        out.append(
            Frame(
                index=i,
                images={c: episode.image(c, i) for c in episode.images},
                state=s,
                eef_pos=s[:3],
                eef_quat=s[3:7],
                gripper_width=float(s[7]),
                contact=bool(episode.contact[i]),
                force=episode.force[i],
                joint_pos=episode.joint_pos[i],
                intended=episode.intended[i],
                executed=episode.executed[i],
                phase=episode.phase[i],
                waypoint_index=int(episode.waypoint_index[i]),
                anomaly=bool(episode.anomaly[i]),
                sim_state=episode.sim_states[i],
                poses={k: (np.array(p), np.array(q)) for k, (p, q) in episode.transforms[i].items()},
            )
        )
    return out


def _timed(fn, repeat: int) -> tuple[float, float]:
    """Best wall time of ``repeat`` runs, and the CPU time of that run."""
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        fn()
        best = min(best, (time.perf_counter() - start, time.process_time() - cpu))
    return best


def main() -> None:
    """Time bulk logging, the per-value loop and the live logger on one episode."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dir", type=Path, nargs="?", help="session directory (default: record one episode first)")
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    import patchdata.tasks.shape_insertion  # noqa: F401  (scene geometry; imported once, not timed)
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.dataset.session import Session
    from patchdata.viewer.blueprint import episode_blueprint
    from patchdata.viewer.episode_log import camera_order, episode_fps, log_episode, new_recording
    from patchdata.viewer.live import LiveEpisode

    tmp = tempfile.TemporaryDirectory()
    root = args.dir
    if root is None:
        from recorders.config import RecorderConfig
        from recorders.record import record_session

        root = Path(tmp.name) / "session"
        print("recording one 128 px episode first ...", flush=True)
        record_session(root, RecorderConfig(episodes=1, camera_size=128))
    path = Session(root).episode_path(args.episode)
    read_s = _timed(lambda: read_episode(path), args.repeat)
    episode = read_episode(path)
    fps = episode_fps(episode)
    episode_blueprint()  # the first blueprint imports pandas (visible time ranges): not timed
    out = Path(tmp.name)

    from patchdata.viewer.robot_cache import load_robot, save_robot
    from patchdata.viewer.robot_model import ARM_DETAIL, GHOST_DETAIL, RobotModel

    built: list = []

    def build_robot() -> None:
        from patchdata.planning.world_model import robot_xml

        robot = RobotModel.from_xml(robot_xml())
        robot.meshes(ARM_DETAIL)
        robot.meshes(GHOST_DETAIL)
        built.append(robot)

    robot_s = _timed(build_robot, 1)  # the first time only: robosuite's import and mesh loading are one-off
    save_robot(built[0], out / "robot.npz")
    cache_s = _timed(lambda: load_robot(out / "robot.npz"), args.repeat)
    cache_mb = (out / "robot.npz").stat().st_size / 1e6

    def run(log, name: str) -> None:
        rec = new_recording(episode)
        rec.save(out / f"{name}.rrd", default_blueprint=episode_blueprint(camera_order(episode.images), fps=fps))
        log(rec)
        rec.flush()
        rec.disconnect()

    plain_s = _timed(lambda: run(lambda rec: log_episode(rec, episode, fps, robot=False), "plain"), args.repeat)
    robot_bulk_s = _timed(lambda: run(lambda rec: log_episode(rec, episode, fps), "robot"), args.repeat)
    loop_s = _timed(lambda: run(lambda rec: log_per_value(rec, episode, fps), "loop"), args.repeat)
    frames = frames_of(episode)

    def live(rec, robot: bool) -> None:
        ep = LiveEpisode(rec, episode.metadata, fps, robot=robot)
        for frame in frames:
            ep.log_frame(frame)

    live_plain_s = _timed(lambda: run(lambda rec: live(rec, False), "live_plain"), args.repeat)
    live_s = _timed(lambda: run(lambda rec: live(rec, True), "live"), args.repeat)
    n = episode.n_frames
    h, w = episode.image(next(iter(episode.images)), 0).shape[:2]
    plain_mb = (out / "plain.rrd").stat().st_size / 1e6
    robot_mb = (out / "robot.rrd").stat().st_size / 1e6
    print(f"episode {path.name}: {n} frames, {len(episode.images)} cameras {w}x{h}, {len(episode.transitions)} transitions")
    print("                              wall       cpu")
    print(f"read MCAP                 {read_s[0]:7.3f} s {read_s[1]:7.3f} s")
    print(f"robot model, built        {robot_s[0]:7.3f} s {robot_s[1]:7.3f} s   import robosuite, compile, cluster meshes (first view only)")
    print(f"robot model, from cache   {cache_s[0]:7.3f} s {cache_s[1]:7.3f} s   {cache_mb:.2f} MB file (once per process after that)")
    print(f"bulk, no robot            {plain_s[0]:7.3f} s {plain_s[1]:7.3f} s   {1e3 * plain_s[0] / n:6.2f} ms/frame")
    print(f"bulk with robot           {robot_bulk_s[0]:7.3f} s {robot_bulk_s[1]:7.3f} s   {1e3 * robot_bulk_s[0] / n:6.2f} ms/frame")
    print(f"per-value loop, no robot  {loop_s[0]:7.3f} s {loop_s[1]:7.3f} s   {1e3 * loop_s[0] / n:6.2f} ms/frame")
    print(f"robot / no robot          {robot_bulk_s[0] / plain_s[0]:7.2f}x wall {robot_bulk_s[1] / plain_s[1]:5.2f}x cpu   (target: under 2x)")
    print(f"loop / bulk (no robot)    {loop_s[0] / plain_s[0]:7.1f}x")
    print(f"view = read + bulk        {read_s[0] + robot_bulk_s[0]:7.3f} s   (+ the robot model from its cache, once per process)")
    print(f"live logger, no robot     {1e3 * live_plain_s[0] / n:7.2f} ms {1e3 * live_plain_s[1] / n:5.2f} ms cpu per recorded frame")
    print(f"live logger with robot    {1e3 * live_s[0] / n:7.2f} ms {1e3 * live_s[1] / n:5.2f} ms cpu per recorded frame (record --viz)")
    print(f".rrd per episode          {plain_mb:7.2f} MB without the robot, {robot_mb:.2f} MB with it ({robot_mb - plain_mb:+.2f} MB)")
    print(f".rrd for 50 episodes      {50 * plain_mb:7.1f} MB without the robot, {50 * robot_mb:.1f} MB with it")
    tmp.cleanup()


if __name__ == "__main__":
    main()
