"""Rerun logging of recorded and live episodes (``patchdata view``, ``patchdata record --viz``).

One Rerun recording per episode, with two timelines, ``frame_index`` (a sequence, one step
per control step) and ``timestamp`` (simulation time, a duration: frame ``i`` at ``i / fps``
seconds), in Z-up world coordinates. The modules:

- :mod:`patchdata.viewer.entities` -- the entity paths, colours and timeline names
- :mod:`patchdata.viewer.scene` -- static 3D geometry: table, board, slots, pieces, obstacle
- :mod:`patchdata.viewer.episode_log` -- a whole recorded episode, logged as columns
- :mod:`patchdata.viewer.robot_log` -- the robot layer: the recorded arm, the planner's arm,
  both arms at an unexpected transition (:mod:`~patchdata.viewer.robot_model`,
  :mod:`~patchdata.viewer.robot_meshes`, :mod:`~patchdata.viewer.mesh_decimate`,
  :mod:`~patchdata.viewer.robot_cache` make the robot)
- :mod:`patchdata.viewer.decision_log` -- an evaluated episode's decisions
- :mod:`patchdata.viewer.live` -- one frame at a time while the recorder runs
- :mod:`patchdata.viewer.blueprint` -- the default layout of the viewer

Usage::

    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.viewer.episode_log import save_episode
    save_episode(read_episode("DIR/episodes/episode_000000.mcap"), "episode_000000.rrd")

Importing this package does not import rerun; the modules above do.
"""
