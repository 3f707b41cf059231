"""Discovery from sightings a real camera took: drifting light, noise, JPEG, a person's arm.

    python benches/imperfect_sightings.py [--robots arm2 arm3 longarm] [--n 2000]
        [--n-test 300] [--drift 0.2] [--noise 5] [--jpeg 70] [--distractors 0.02]
        [--jitter 0] [--side 64] [--json out.json]

For each robot: babble ``n`` sightings through a camera whose exposure drifts by up to
``drift`` either way, with sensor noise ``noise``, JPEG at quality ``jpeg`` and a person's
forearm in a share ``distractors`` of the frames (:class:`vcs.world.Imaging`), and discover
twice: taking the sightings as given (``sightings_camera="never"``, what vcs did before) and
bringing them back to one camera first (the default). Printed per run: the DOF, the
sightings dropped against the frames that truly hold the arm (found by comparing each with a
clean render of its pose), and the held-out query: RMS error per joint as % of its range over
``n-test`` pictures from the same camera (their frames with an arm left out, as the query
refuses or locates them; their count is printed), and the share the query accepts.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
import warnings

import cv2
import numpy as np

import vcs
from vcs.world import Imaging, PlanarArm, Scene, demo_scene, sample


def _robot(name: str, side: int) -> Scene:
    if name in ("arm2", "arm3"):
        return demo_scene(name, obstacles=False, resolution=(side, side))  # type: ignore[return-value]
    if name == "longarm":
        arm = PlanarArm(link_lengths=(0.6, 0.35), link_width=0.08, base_radius=0.09)
        return Scene(arm, resolution=(96, 96), floor_colour=(150, 160, 140))
    raise SystemExit(f"unknown robot {name!r}")


def _camera(scene: Scene, args: argparse.Namespace, distractors: float) -> Scene:
    imaging = Imaging(
        exposure_drift=args.drift,
        jpeg_quality=args.jpeg,
        distractors=distractors,
        jitter=args.jitter,
    )
    seen = copy.copy(scene.seen_with(imaging))
    seen.noise_std = args.noise
    return seen  # type: ignore[return-value]


def _with_arm(clean: Scene, pictures: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Which pictures hold the forearm: those with a blob away from the robot that differs
    from a clean render of their pose once their light is matched and both are blurred
    (past the noise and JPEG's ringing)."""
    out = np.zeros(len(q), bool)
    ring = np.ones((7, 7), np.uint8)
    for i, (pic, qi) in enumerate(zip(pictures, q, strict=True)):
        render = clean.observe(qi)
        robot = cv2.dilate(clean.robot_mask(qi).astype(np.uint8), ring).astype(bool)
        ref = cv2.GaussianBlur(render.astype(np.float32), (0, 0), 1.5)
        p = cv2.GaussianBlur(pic.astype(np.float32), (0, 0), 1.5)
        gain = np.median(p[~robot] / np.maximum(ref[~robot], 1.0), axis=0)
        far = (np.abs(p / gain - ref).max(axis=2) > 12) & ~robot
        out[i] = int(far.sum()) > 15
    return out


def evaluate(name: str, args: argparse.Namespace) -> list[dict]:
    clean = _robot(name, args.side)
    camera = _camera(clean, args, args.distractors)
    train = sample(camera, args.n, seed=0, progress=False)
    truth = _with_arm(clean, train.images, train.q)
    test_q = clean.robot.sample_q(np.random.default_rng(1), args.n_test)
    gen = np.random.default_rng(2)
    test = np.stack([camera.observe(q, "robot", gen) for q in test_q])
    test_arm = _with_arm(clean, test, test_q)
    span = np.ptp(train.q, axis=0)
    print(
        f"\n{name}: {args.n} sightings, drift +-{args.drift:.0%}, noise {args.noise}, JPEG "
        f"{args.jpeg}, jitter {args.jitter} px; {int(truth.sum())} hold an arm; "
        f"{int(test_arm.sum())} of the {args.n_test} held-out pictures do"
    )
    out = []
    for mode in ("never", "auto"):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            irep = vcs.discover(
                train.images,
                train.q,
                progress=False,
                joint_names=train.joint_names,
                sightings_camera=mode,
            )
        seconds = time.perf_counter() - t0
        found = np.ones(args.n, bool)
        dropped = np.zeros(0, np.int64)
        if irep.sightings_note is not None:
            # The kept sightings are the given ones whose commands are still there.
            kept = {tuple(q) for q in irep.q}
            found = np.array([tuple(q) in kept for q in train.q])
            dropped = np.flatnonzero(~found)
        hits = int(truth[dropped].sum())
        res = irep.query_many(test)
        clean_rows = ~test_arm
        ok = clean_rows & res.known
        err = 100 * np.sqrt(np.mean((res.q[ok] - test_q[ok]) ** 2, axis=0)) / span
        err_all = 100 * np.sqrt(np.mean((res.q[clean_rows] - test_q[clean_rows]) ** 2, 0)) / span
        label = "as given" if mode == "never" else "one camera"
        print(
            f"  {label:<10} DOF {irep.dof}  dropped {len(dropped)} ({hits} of the "
            f"{int(truth.sum())} with an arm)  held-out error % known "
            f"{' / '.join(f'{e:.2f}' for e in err)} (all "
            f"{' / '.join(f'{e:.2f}' for e in err_all)})  known "
            f"{res.known[clean_rows].mean():.2f}, pictures with an arm known "
            f"{res.known[test_arm].mean() if test_arm.any() else float('nan'):.2f}  "
            f"discover {seconds:.0f} s"
        )
        if irep.sightings_note:
            print(f"  {'':<10} {irep.sightings_note}")
        out.append(
            {
                "robot": name,
                "mode": mode,
                "dof": irep.dof,
                "dropped": len(dropped),
                "dropped_with_arm": hits,
                "with_arm": int(truth.sum()),
                "error_known_pct": err.tolist(),
                "error_all_pct": err_all.tolist(),
                "known": float(res.known[clean_rows].mean()),
                "seconds": seconds,
                "note": irep.sightings_note,
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robots", nargs="+", default=["arm2", "arm3", "longarm"])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--n-test", type=int, default=300)
    parser.add_argument("--drift", type=float, default=0.2)
    parser.add_argument("--noise", type=float, default=5.0)
    parser.add_argument("--jpeg", type=int, default=70)
    parser.add_argument("--distractors", type=float, default=0.02)
    parser.add_argument("--jitter", type=float, default=0.0)
    parser.add_argument("--side", type=int, default=64, help="pixels a side of arm2 and arm3")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    results = [r for name in args.robots for r in evaluate(name, args)]
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
