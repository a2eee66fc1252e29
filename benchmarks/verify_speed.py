"""How fast `patchdata info` verifies a session, against plain `sha256sum` of the same files.

`patchdata info` reads every file the manifest describes once, in 1 MiB blocks, hashing it
with SHA-256 and checking in the same bytes what the format can check (MCAP data-section,
chunk and summary CRCs after decompressing the chunks; Parquet page checksums after decoding
every page), two files at a time. The baseline is `sha256sum` over the same files, which only
hashes. Both run in this process's run, alternately, `--repeat` times each on a warm page
cache (no cache is dropped: the machine is shared); the best run of each is printed, with its
CPU seconds, and the ratio of their MB/s. Also printed: the same pass with one file at a time,
`session_info` (the pass and the count checks, as `info` runs them), `info --quick`, and the
`patchdata info` command end to end, with the Python start-up and imports it spends before
reading a byte.

    uv run python benchmarks/verify_speed.py /work/sessions/patch-21 [--repeat 5]

A session recorded before checksums existed is first copied to a temporary directory and its
files' checksums recorded there (after the structural checks pass), so the original is not
touched.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(fn) -> tuple[float, float, object]:
    """(wall s, CPU s of this process and its children, result) of ``fn()``."""
    cpu0, child0, t0 = time.process_time(), _children_cpu(), time.perf_counter()
    result = fn()
    return time.perf_counter() - t0, time.process_time() - cpu0 + _children_cpu() - child0, result


def seal_copy(root: Path, into: Path) -> Path:
    """A copy of ``root`` whose manifest records every file's checksum (for sessions without)."""
    from patchdata.dataset.integrity import check_episode_files, digest_derived
    from patchdata.dataset.session import Session, manifest_entry

    dst = into / root.name
    shutil.copytree(root, dst)
    session = Session(dst)
    manifest = session.read_manifest()
    good, damaged = check_episode_files(session, {})
    if damaged:
        sys.exit(f"{damaged[0][0]} is damaged ({damaged[0][1]}); recover the session first")
    by_file = {e["file"]: e for e in manifest["episodes"]}
    entries = [manifest_entry(by_file[rel], dst / rel, digest) for rel, digest in good.items()]
    session.write_manifest(manifest["config"], entries, manifest.get("task_config"), derived=digest_derived(dst), schema_version=manifest.get("schema_version"))
    return dst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path, help="session directory (e.g. /work/sessions/patch-21)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each measurement; the best is printed (default 3)")
    args = parser.parse_args()

    from patchdata.dataset.integrity import verify_session
    from patchdata.dataset.session import Session
    from patchdata.dataset.validate import session_info

    tmp = None
    root = args.dir
    manifest = Session(root).read_manifest()
    if not any("sha256" in e for e in manifest.get("episodes", [])):
        tmp = Path(tempfile.mkdtemp(prefix="verify-speed-"))
        print(f"{root} records no checksums: verifying a copy with checksums recorded, in {tmp}")
        root = seal_copy(root, tmp)
        manifest = Session(root).read_manifest()
    try:
        session = Session(root)
        files = [root / e["file"] for e in manifest["episodes"]] + [root / rel for rel in manifest["derived"]] + [session.manifest_path]
        total = sum(p.stat().st_size for p in files)
        mb = total / 1e6
        print(f"session {args.dir}: {len(manifest['episodes'])} episodes, {len(files)} files, {mb:.1f} MB")
        runs = {
            "sha256sum": [],
            "info pass (2 files at a time)": [],
            "info pass (1 file at a time)": [],
            "session_info (verify + counts)": [],
            "session_info --quick": [],
            "`patchdata info` command": [],
            "  of which start-up and imports": [],
        }
        patchdata = str(Path(sys.executable).parent / "patchdata")
        for _ in range(args.repeat):
            runs["sha256sum"].append(timed(lambda: subprocess.run(["sha256sum", *map(str, files)], check=True, capture_output=True))[:2])
            runs["info pass (2 files at a time)"].append(timed(lambda: verify_session(session, manifest, deep=True, workers=2))[:2])
            runs["info pass (1 file at a time)"].append(timed(lambda: verify_session(session, manifest, deep=True, workers=1))[:2])
            wall, cpu, info = timed(lambda: session_info(root))
            assert info["valid"] and info["verified"] == "sha256", info["problems"]
            runs["session_info (verify + counts)"].append((wall, cpu))
            runs["session_info --quick"].append(timed(lambda: session_info(root, quick=True))[:2])
            runs["`patchdata info` command"].append(timed(lambda: subprocess.run([patchdata, "info", str(root)], check=True, capture_output=True))[:2])
            imports = "import patchdata.cli, patchdata.commands.info, patchdata.dataset.validate"
            runs["  of which start-up and imports"].append(timed(lambda: subprocess.run([sys.executable, "-c", imports], check=True, capture_output=True))[:2])
        base_wall = min(w for w, _ in runs["sha256sum"])
        print(f"{'':34s} {'wall s':>7s} {'CPU s':>7s} {'MB/s':>7s} {'vs sha256sum':>12s}")
        results = {}
        for name, values in runs.items():
            wall, cpu = min(values)
            results[name] = {"wall_s": wall, "cpu_s": cpu, "mb_per_s": mb / wall, "ratio": base_wall / wall}
            print(f"{name:34s} {wall:7.2f} {cpu:7.2f} {mb / wall:7.0f} {base_wall / wall:11.2f}x")
        print(json.dumps({"mb": mb, "files": len(files), "repeat": args.repeat, "results": results}))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
