"""Take the screenshot of `patchdata view` shown in the README (docs/images/viewer.png).

Writes an episode of a session to a .rrd file, opens it in a headless viewer (no window,
no display needed), moves the time cursor to a frame shortly after the first unexpected
transition (so the trail, the transitions, the marker of the unexpected one, and the
planner's arm at that waypoint beside the observed arm are on screen, with the robot as it
moves on) and saves a 1920x1080 screenshot, stored with a 256-colour palette (a quarter of
the size). The viewer still needs a graphics stack: a GPU, or Mesa's software Vulkan
(lavapipe, Debian's mesa-vulkan-drivers), which is what made docs/images/viewer.png:

    uv run python docs/viewer_screenshot.py DIR [--episode 0] [--frame N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    """Save a screenshot of one episode in the viewer with the default blueprint."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dir", type=Path, help="session directory")
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--frame", type=int, default=None, help="time cursor (default: 15 frames after the first unexpected transition)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "images" / "viewer.png")
    parser.add_argument("--port", type=int, default=9881)
    args = parser.parse_args()

    from rerun.experimental import ViewerClient

    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.dataset.session import Session
    from patchdata.viewer.episode_log import save_episode
    from patchdata.viewer.live import rerun_executable

    episode = read_episode(Session(args.dir).episode_path(args.episode))
    frame = args.frame
    if frame is None:
        surprises = [r["frame_index"] for r in episode.transitions if r["transition"]["label"] != "expected"]
        frame = min(episode.n_frames - 1, (surprises[0] + 15) if surprises else episode.n_frames - 1)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = save_episode(episode, Path(tmp) / "episode.rrd")
        viewer = ViewerClient.spawn(headless=True, port=args.port, executable_path=rerun_executable(), hide_welcome_screen=True)
        try:
            viewer.open(str(rrd))
            time.sleep(5.0)
            viewer.set_time("frame_index", sequence=frame, play_state="paused")
            time.sleep(5.0)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            viewer.save_screenshot(str(args.out))
        finally:
            viewer.quit()
    from PIL import Image

    Image.open(args.out).convert("RGB").quantize(colors=256).save(args.out, optimize=True)
    print(f"wrote {args.out} (episode {args.episode}, frame {frame})")


if __name__ == "__main__":
    main()
