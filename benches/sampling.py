"""Motor babbling speed: seconds to render 4000 64x64 sightings of each built-in robot.

    python benches/sampling.py [--n 4000]

The issue's target is under 5 s for 4000 sightings on the 2-core development machine.
"""

from __future__ import annotations

import argparse
import time

from vcs.world import DEMOS, demo_scene, sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=4000)
    args = parser.parse_args()
    print(f"{'robot':<12} {'n':>6} {'seconds':>8} {'per image ms':>13}")
    for name in DEMOS:
        scene = demo_scene(name, obstacles=False)
        start = time.perf_counter()
        sample(scene, args.n, seed=0, progress=False)
        elapsed = time.perf_counter() - start
        print(f"{name:<12} {args.n:>6} {elapsed:8.2f} {1000 * elapsed / args.n:13.3f}")


if __name__ == "__main__":
    main()
