"""Visual querying accuracy: q estimated from held-out images, as % of the joint range.

    python benches/query_accuracy.py [--n 2000] [--n-test 500]

For the disk robot and the 2-link arm: babble ``n`` sightings (seed 0), discover the
i-representation, then query ``n-test`` held-out images (seed 1) and compare ``q = f^-1(v)``
with the command that produced each. The issue's target: RMS error under 2% of the joint
range on each joint. Also printed: the share of held-out images the residual flags as
unknown, and for reference the error of ``sum_j w_j q^(j)`` (the same weights applied to the
neighbours' commands, no inverse map).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from vcs.irep.discovery import discover
from vcs.world import demo_scene, sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=2000, help="sightings per robot")
    parser.add_argument("--n-test", type=int, default=500, help="held-out images per robot")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--robots", nargs="+", default=["disk", "arm2"])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    print(
        f"held-out RMS of q as % of each joint's range; {args.n} sightings, {args.n_test} "
        f"held-out images; torch threads {args.threads}"
    )
    print(
        f"{'robot':<6} {'dof':>3} {'joint':>7} {'f^-1(v) %':>10} {'sum w q %':>10} "
        f"{'map val %':>10} {'unknown %':>9} {'discover s':>10} {'query ms':>9}"
    )
    worst = 0.0
    for name in args.robots:
        scene = demo_scene(name, obstacles=False)
        train = sample(scene, args.n, seed=0, progress=False)
        test = sample(scene, args.n_test, seed=1, progress=False)
        t0 = time.perf_counter()
        irep = discover(train.images, train.q, progress=False, joint_names=train.joint_names)
        t1 = time.perf_counter()
        batch = irep.query_many(test.images)
        t2 = time.perf_counter()
        span = scene.robot.joint_limits[:, 1] - scene.robot.joint_limits[:, 0]
        err = batch.q - test.q
        pct = 100 * np.sqrt(np.mean(err**2, axis=0)) / span
        direct = np.einsum("nk,nkj->nj", batch.weights, irep.q[batch.neighbours]) - test.q
        pct_direct = 100 * np.sqrt(np.mean(direct**2, axis=0)) / span
        pct_val = 100 * irep.inverse_map.validation_rmse_ / span
        unknown = 100 * (1 - batch.known.mean())
        for j, joint in enumerate(train.joint_names):
            print(
                f"{name:<6} {irep.dof:>3} {joint:>7} {pct[j]:10.2f} {pct_direct[j]:10.2f} "
                f"{pct_val[j]:10.2f} {unknown:9.1f} {t1 - t0:10.1f} "
                f"{1000 * (t2 - t1) / len(test):9.2f}"
            )
        worst = max(worst, float(pct.max()))
    verdict = "met" if worst < 2.0 else "MISSED"
    print(f"target (every joint < 2% of its range): {verdict} (worst {worst:.2f}%)")


if __name__ == "__main__":
    main()
