"""Reading ROS bags (``vcs.io.read_bag``): one bag of frames in each storage, read and paired.

    PYTHONPATH=python:tests python benches/bag_read.py [--n 1500]

The bag holds ``n`` 64x64 rgb8 frames of the disk robot at 30 Hz and joint states at 2.5 times that
rate, jittered by up to a fifth of their period, with five gaps of half a second in them;
frames reach the bag 15 ms after their header stamp. Each storage (ROS 1 ``.bag``, ROS 2
sqlite3, ROS 2 mcap) is written with rosbags' writer, then read with the default ``max_lag``
(the median joint-state period). Columns: frames, paired, dropped, whether the pairing equals
a brute-force nearest-stamp pairing, seconds to write and to read, frames read per second,
and the bag's size on disk.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from ros_bags import IMAGE_TOPIC, JOINT_TOPIC, NS, STORAGES, RosBag

from vcs.io import read_bag
from vcs.world import demo_scene, sample

T0 = 1_700_000_000 * NS
FRAME_HZ = 30.0
JOINT_RATE = 2.5  # joint states per frame
GAPS = 5
GAP_S = 0.5


def timeline(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Header stamps (ns) of the frames and of the joint states."""
    frames = T0 + np.round(np.arange(n) * NS / FRAME_HZ).astype(np.int64)
    period = NS / (FRAME_HZ * JOINT_RATE)
    m = int(n * JOINT_RATE) + 2
    jitter = rng.uniform(-0.2, 0.2, m) * period
    joints = T0 - period / 2 + np.arange(m) * period + jitter
    starts = rng.uniform(0.1, 0.9, GAPS) * (frames[-1] - T0) + T0
    keep = np.ones(m, bool)
    for start in starts:
        keep &= ~((joints > start) & (joints < start + GAP_S * NS))
    return frames, np.round(joints[keep]).astype(np.int64)


def brute_force_paired(frames: np.ndarray, joints: np.ndarray, max_lag: float) -> int:
    lag = np.abs(frames[:, None] - joints[None, :]).min(axis=1)
    return int((lag <= round(max_lag * NS)).sum())


def folder_size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=1500)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    scene = demo_scene("disk", obstacles=False)
    pictures = sample(scene, args.n, seed=0, progress=False).images
    frames, joints = timeline(args.n, rng)
    positions = rng.uniform(-1, 1, (len(joints), 2))
    h, w = pictures.shape[1:3]
    print(
        f"{args.n} frames {w}x{h} rgb8 at {FRAME_HZ:g} Hz, {len(joints)} joint states "
        f"({JOINT_RATE:g}x, {GAPS} gaps of {GAP_S:g} s)"
    )
    header = ["storage", "frames", "paired", "dropped", "= brute", "write s", "read s", "fps", "MB"]
    print(" ".join(f"{c:>8}" for c in header))
    with tempfile.TemporaryDirectory() as tmp:
        for storage in STORAGES:
            t = time.perf_counter()
            bag = RosBag(Path(tmp), storage, name=storage)
            for stamp, picture in zip(frames, pictures, strict=True):
                bag.image(int(stamp), picture, bag_ns=int(stamp) + 15_000_000, rng=rng)
            for stamp, p in zip(joints, positions, strict=True):
                bag.joint_state(int(stamp), ["x", "y"], p)
            path = bag.close()
            written = time.perf_counter() - t
            t = time.perf_counter()
            _, report = read_bag(path, IMAGE_TOPIC, JOINT_TOPIC)
            read = time.perf_counter() - t
            same = report.paired == brute_force_paired(frames, joints, report.max_lag)
            row = [
                storage,
                report.frames,
                report.paired,
                report.dropped,
                "yes" if same else "NO",
                f"{written:.2f}",
                f"{read:.2f}",
                f"{report.frames / read:.0f}",
                f"{folder_size(path) / 1e6:.1f}",
            ]
            print(" ".join(f"{c:>8}" for c in row))


if __name__ == "__main__":
    main()
