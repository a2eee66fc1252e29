"""Camera frames of a session, decoded once from its LeRobot videos and cached.

The LeRobot v3 dataset stores each camera as a few video files holding many episodes
back to back; decoding them frame by frame through ``LeRobotDataset.__getitem__`` seeks
for every frame. Here each video file is decoded once, start to end, with PyAV, the frames
are put in dataset order and stored in ``SESSION/cache/frames_<camera>_<size>.npz``
together with each frame's patchdata episode and frame index. The cache is keyed by a
hash of the video files' contents: a rebuilt or re-recorded session decodes again.

Usage::

    cache = session_frames(open_session(Path("/work/sessions/patch-21")), "wrist")
    cache.frames.shape                                  # (n_frames, 64, 64, 3) uint8
    cache.lookup(episodes=np.array([3]), frame_index=np.array([120]))
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from patchdata.dataset import schema
from patchdata.files import atomic_write
from trainers.sessions import DataError, SessionRef

CACHE_DIR = "cache"


@dataclass
class FrameCache:
    """All frames of one camera of one session, in LeRobot dataset order."""

    frames: np.ndarray
    episode: np.ndarray
    frame_index: np.ndarray
    fingerprint: str

    def lookup(self, episodes: np.ndarray, frame_index: np.ndarray) -> np.ndarray:
        """Frames of the (episode, frame index) pairs given, uint8 (n, H, W, 3)."""
        keys = self.episode.astype(np.int64) * 1_000_000 + self.frame_index.astype(np.int64)
        order = np.argsort(keys)
        want = np.asarray(episodes, dtype=np.int64) * 1_000_000 + np.asarray(frame_index, dtype=np.int64)
        pos = np.searchsorted(keys[order], want)
        pos = np.clip(pos, 0, len(keys) - 1)
        found = keys[order][pos] == want
        if not found.all():
            i = int(np.flatnonzero(~found)[0])
            raise DataError(f"frame {int(frame_index[i])} of episode {int(episodes[i])} is not in the LeRobot videos; run `patchdata recover` on the session")
        return self.frames[order[pos]]


def _video_files(ref: SessionRef, camera: str) -> list[Path]:
    root = ref.root / schema.LEROBOT_DIR / "videos" / f"observation.images.{camera}"
    return sorted(root.rglob("*.mp4")) if root.exists() else []


def video_fingerprint(files: list[Path]) -> str:
    """SHA-256 (shortened) over the names and contents of the video files."""
    h = hashlib.sha256()
    for path in files:
        h.update(path.name.encode())
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def cache_path(ref: SessionRef, camera: str, size: int) -> Path:
    """Where the decoded frames of ``camera`` at ``size`` pixels are cached."""
    return ref.root / CACHE_DIR / f"frames_{camera}_{size}.npz"


def _lerobot_episode_map(ref: SessionRef) -> tuple[dict[int, int], "object"]:
    """LeRobot episode index -> patchdata episode, and the dataset's metadata."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from patchdata.dataset.readers import lerobot_episode_map
    from patchdata.dataset.session import Session

    meta = LeRobotDatasetMetadata(f"patchdata/{ref.name}", root=ref.root / schema.LEROBOT_DIR)
    return {index: number for number, index in lerobot_episode_map(Session(ref.root)).items()}, meta


def _decode_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Every frame of one video file (RGB uint8) and its timestamp in seconds."""
    import av

    frames, times = [], []
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        for frame in container.decode(stream):
            frames.append(frame.to_ndarray(format="rgb24"))
            times.append(float(frame.pts * stream.time_base))
    return np.stack(frames), np.array(times)


def _resize(frames: np.ndarray, size: int) -> np.ndarray:
    import cv2

    if frames.shape[1] == size and frames.shape[2] == size:
        return frames
    return np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in frames])


def decode_session(ref: SessionRef, camera: str, size: int | None = None, progress: bool = True) -> FrameCache:
    """Decode every frame of ``camera`` from the session's LeRobot videos (no cache)."""
    from tqdm import tqdm

    files = _video_files(ref, camera)
    if not files:
        raise DataError(
            f"{ref.root} has no LeRobot video of camera {camera!r}; pick one of its cameras with --camera (sessions before schema 2.0 have overhead and angled)"
        )
    mapping, meta = _lerobot_episode_map(ref)
    key = f"observation.images.{camera}"
    decoded: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    chunks, eps, idxs = [], [], []
    bar = tqdm(total=len(mapping), desc=f"decode {camera} frames of {ref.name}", unit="episode", disable=not progress, leave=False)
    for lr_ep in sorted(mapping):
        row = meta.episodes[lr_ep]
        rel = meta.get_video_file_path(lr_ep, key)
        if str(rel) not in decoded:
            decoded[str(rel)] = _decode_file(ref.root / schema.LEROBOT_DIR / rel)
        frames, times = decoded[str(rel)]
        length = int(row["length"])
        start = float(row[f"videos/{key}/from_timestamp"])
        # the frame nearest each of the episode's timestamps (as LeRobot's own decoder picks)
        wanted = start + np.arange(length) / meta.fps
        pos = np.clip(np.searchsorted(times, wanted - 0.5 / meta.fps), 0, len(times) - 1)
        if np.abs(times[pos] - wanted).max() > 0.5 / meta.fps:
            raise DataError(f"{rel} does not hold the frames of LeRobot episode {lr_ep}; run `patchdata recover {ref.root}`")
        chunks.append(frames[pos])
        eps.append(np.full(length, mapping[lr_ep], dtype=np.int64))
        idxs.append(np.arange(length, dtype=np.int64))
        bar.update(1)
    bar.close()
    frames = np.concatenate(chunks)
    size = size or frames.shape[1]
    return FrameCache(_resize(frames, size), np.concatenate(eps), np.concatenate(idxs), video_fingerprint(files))


def session_frames(ref: SessionRef, camera: str, size: int | None = None, progress: bool = True) -> FrameCache:
    """The session's frames of ``camera`` at ``size`` px: from the cache, or decoded and cached.

    ``size`` None keeps the recorded resolution. A cache whose fingerprint differs from the
    video files' is decoded again and replaced; a session that cannot be written to is
    decoded without caching.
    """
    size = int(size or ref.camera_size or 0) or None
    files = _video_files(ref, camera)
    if not files:
        raise DataError(
            f"{ref.root} has no LeRobot video of camera {camera!r}; pick one of its cameras with --camera (sessions before schema 2.0 have overhead and angled)"
        )
    fingerprint = video_fingerprint(files)
    path = cache_path(ref, camera, size or 0)
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["fingerprint"]) == fingerprint:
                    return FrameCache(z["frames"], z["episode"], z["frame_index"], fingerprint)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache is decoded again
    cache = decode_session(ref, camera, size, progress)
    try:
        atomic_write(
            path,
            lambda f: np.savez_compressed(
                f, frames=cache.frames, episode=cache.episode, frame_index=cache.frame_index, fingerprint=np.array(cache.fingerprint)
            ),
            fsync=False,
        )
    except OSError:
        pass  # read-only session: decode each time
    return cache


def session_cameras(ref: SessionRef) -> tuple[str, ...]:
    """Cameras with LeRobot videos in the session."""
    videos = ref.root / schema.LEROBOT_DIR / "videos"
    if not videos.exists():
        return ()
    names = [p.name.removeprefix("observation.images.") for p in sorted(videos.iterdir()) if p.name.startswith("observation.images.")]
    from patchdata.tasks.base import CAMERAS

    return tuple(c for c in CAMERAS if c in names) + tuple(n for n in names if n not in CAMERAS)
