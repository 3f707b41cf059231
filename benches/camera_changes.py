"""Pictures as real cameras take them: query error, acceptance and plans under camera changes.

    python benches/camera_changes.py [--robots arm2 arm2_floor longarm twocam] [--n 2000]
        [--n-test 150] [--pairs 15] [--rows none bright08 ...] [--json out.json]

For each robot: babble ``n`` clean sightings (seed 0) and discover. Then, for each row of
the table, a camera that changes its pictures as the row says (:class:`vcs.world.Imaging`,
applied after discovery to every picture: the held-out queries, the obstacle pictures, the
start and goal pictures and every look of the local planner):

* query error: RMS of ``q`` over ``n-test`` held-out pictures, per joint as % of its range,
  without the camera model (``correct=False``, what vcs did before) and with it;
* known: the share of those pictures the query accepts, before and after;
* plans: of ``pairs`` start/goal pairs of free poses (the same for every row), how many are
  planned from pictures, how many of those collide anywhere along the path (ground truth,
  every 0.5% of the joint range), and the refusals' reasons (the first camera-changed line is
  printed in full).

Robots: ``arm2``, the built-in 2-link arm (a plain floor); ``arm2_floor``, the same on a
mottled floor (texture a moved camera shows in); ``longarm``, a made-up 2-link arm with other
link lengths, widths and colours at 96 x 96, on a mottled floor; ``twocam``, the 2-link arm on
the mottled floor seen by two cameras, the built-in one and a closer one on the box's corner
(the first discovers, both plan; the change applies to both).
"""

from __future__ import annotations

import argparse
import copy
import json
import re
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

import vcs
from vcs.world import (
    Box,
    Imaging,
    OrthographicCamera,
    PlanarArm,
    Scene,
    demo_scene,
    obstacle_pictures,
    sample,
)


@dataclass(frozen=True)
class Row:
    name: str
    label: str
    imaging: Imaging = Imaging()
    noise_std: float = 0.0


ROWS = [
    Row("none", "none"),
    Row("bright08", "brightness x0.8", Imaging(exposure=0.8)),
    Row("bright12", "brightness x1.2", Imaging(exposure=1.2)),
    Row("noise5", "sensor noise sd 5", noise_std=5.0),
    Row("jpeg70", "JPEG quality 70", Imaging(jpeg_quality=70)),
    Row("shift1", "camera shifted 1 px", Imaging(shift=(1.0, 0.0))),
    Row("shift2", "camera shifted 2 px", Imaging(shift=(1.4, 1.4))),
    Row("wb", "white balance 1.1/1.0/0.85", Imaging(white_balance=(1.1, 1.0, 0.85))),
    Row("dark_noisy", "x0.85, noise 4, JPEG 75", Imaging(exposure=0.85, jpeg_quality=75), 4.0),
    Row("shift5", "camera shifted 5 px", Imaging(shift=(5.0, 0.0))),
    # A nudge under noise or a JPEG: what a plain floor could hide it behind.
    Row("noise5_shift1", "noise 5, shifted 1 px", Imaging(shift=(1.0, 0.0)), 5.0),
    Row("jpeg70_shift1", "JPEG 70, shifted 1 px", Imaging(jpeg_quality=70, shift=(1.0, 0.0))),
    Row("rot2", "camera turned 2 degrees", Imaging(rotation=2.0)),
]


def _robots(name: str) -> tuple[Scene, Scene]:
    """The babbling scene and the scene with its obstacle."""
    if name == "arm2":
        return demo_scene("arm2", obstacles=False), demo_scene("arm2")  # type: ignore[return-value]
    if name == "arm2_floor":
        return (
            demo_scene("arm2", obstacles=False, floor_texture=12.0),  # type: ignore[return-value]
            demo_scene("arm2", floor_texture=12.0),
        )
    if name == "longarm":
        arm = PlanarArm(link_lengths=(0.6, 0.35), link_width=0.08, base_radius=0.09)
        box = Box(center=(0.55, 0.45), size=(0.18, 0.22))
        kw = {"resolution": (96, 96), "floor_texture": 10.0, "floor_colour": (150, 160, 140)}
        return Scene(arm, **kw), Scene(arm, [box], **kw)
    if name == "twocam":
        # A wide camera and a close one on the box's corner of the workspace, both on a
        # mottled floor: a pose is free where one of them shows it free.
        wide = demo_scene("arm2", obstacles=False, floor_texture=12.0)
        close = OrthographicCamera(center=(0.45, 0.35), extent=1.4, name="close")
        cams = [wide.cameras[0], close]
        kw = {"cameras": cams, "floor_texture": 12.0}
        box = demo_scene("arm2").obstacles[0]
        return Scene(wide.robot, **kw), Scene(wide.robot, [box], **kw)
    raise SystemExit(f"unknown robot {name!r}")


def _through(scene: Scene, row: Row) -> Scene:
    seen = scene.seen_with(row.imaging)
    seen = copy.copy(seen)
    seen.noise_std = row.noise_std
    return seen  # type: ignore[return-value]


def _collides(scene: Scene, path: np.ndarray, span: np.ndarray) -> bool:
    for a, b in zip(path, path[1:], strict=False):
        steps = max(2, int(np.ceil(np.max(np.abs(b - a) / span) / 0.005)) + 1)
        for t in np.linspace(0.0, 1.0, steps):
            if scene.collides(a + t * (b - a)):
                return True
    return False


def evaluate(name: str, args: argparse.Namespace) -> list[dict]:
    empty, world = _robots(name)
    train = sample(empty, args.n, seed=0, progress=False)
    images = np.asarray(train.images)
    # With several cameras, the first discovers; the others' views join the roadmap.
    views = [images[:, c] for c in range(1, images.shape[1])] if images.ndim == 5 else []
    first = images[:, 0] if images.ndim == 5 else images
    t0 = time.perf_counter()
    irep = vcs.discover(first, train.q, progress=False, joint_names=train.joint_names)
    t_discover = time.perf_counter() - t0
    span = np.ptp(train.q, axis=0)
    rng = np.random.default_rng(1)
    test_q = empty.robot.sample_q(rng, args.n_test)
    pairs = [world.free_poses(np.random.default_rng(100 + i), 2) for i in range(args.pairs)]
    print(f"\n{name}: {args.n} clean sightings, DOF {irep.dof}, discover {t_discover:.0f} s")
    print(
        f"{'change at query/plan time':<28} {'error before %':>16} {'error after %':>16} "
        f"{'known b/a':>10} {'plans':>6} {'coll.':>5}  refusals"
    )
    out = []
    rows = [r for r in ROWS if not args.rows or r.name in args.rows]
    for row in rows:
        seen_empty, seen_world = _through(empty, row), _through(world, row)
        gen = np.random.default_rng(2)
        pictures = np.stack([seen_empty.observe(q, "both", gen) for q in test_q])
        pictures = pictures[:, 0] if pictures.ndim == 5 else pictures
        before = irep.query_many(pictures, correct=False)
        after = irep.query_many(pictures)
        err_b = 100 * np.sqrt(np.mean((before.q - test_q) ** 2, axis=0)) / span
        err_a = 100 * np.sqrt(np.mean((after.q - test_q) ** 2, axis=0)) / span
        # By kind: the first clause, its figures left out (each picture's noise differs).
        problems = Counter(
            re.sub(r"\d+(\.\d+)?", "#", p.split(":")[0].split(",")[0]) for p in after.camera if p
        )
        planned = colliding = 0
        reasons: Counter[str] = Counter()
        first_camera_line = None
        try:
            roadmap = vcs.PictureRoadmap(
                irep,
                obstacle_pictures(seen_world),
                observe=lambda q, s=seen_world: s.observe(q, "both"),
                views=views,
            )
        except vcs.PlanningError as exc:
            reasons[str(exc.reason)] += len(pairs)
            first_camera_line = str(exc)
            roadmap = None
        for a, b in pairs if roadmap is not None else ():
            try:
                path = roadmap.plan(seen_world.observe(a), seen_world.observe(b))
            except vcs.PlanningError as exc:
                reasons[str(exc.reason)] += 1
                if exc.reason == vcs.PlanReason.CAMERA_CHANGED and first_camera_line is None:
                    first_camera_line = str(exc)
                continue
            planned += 1
            colliding += _collides(world, np.asarray(path.q), span)
        fmt = lambda e: " / ".join(f"{x:.2f}" for x in e)  # noqa: E731
        print(
            f"{row.label:<28} {fmt(err_b):>16} {fmt(err_a):>16} "
            f"{before.known.mean():4.2f}/{after.known.mean():4.2f} {planned:>3}/{len(pairs):<2} "
            f"{colliding:>5}  {dict(reasons)}"
        )
        if first_camera_line:
            print(f"{'':<28} refusal: {first_camera_line}")
        if problems:
            print(f"{'':<28} queries the camera model refused: {dict(problems)}")
        out.append(
            {
                "robot": name,
                "row": row.name,
                "error_before_pct": err_b.tolist(),
                "error_after_pct": err_a.tolist(),
                "known_before": float(before.known.mean()),
                "known_after": float(after.known.mean()),
                "planned": planned,
                "pairs": len(pairs),
                "colliding": colliding,
                "refusals": dict(reasons),
                "camera_line": first_camera_line,
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robots", nargs="+", default=["arm2", "arm2_floor", "longarm", "twocam"])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--n-test", type=int, default=150)
    parser.add_argument("--pairs", type=int, default=15)
    parser.add_argument("--rows", nargs="*", default=[])
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    results = [r for name in args.robots for r in evaluate(name, args)]
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
