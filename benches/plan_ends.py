"""How precisely a start or goal given as a picture is placed: by the picture alone, by looking
with the robot at hand, and with the uncertain joints given as commands beside it.

    python benches/plan_ends.py [--poses 40] [--robots arm3 scara]

For each robot: babble, discover, photograph the obstacle; then for ``--poses`` free poses
the picture of the robot there (with the obstacle in view) is located three ways
(:meth:`vcs.plan.pictures.PictureSenses.locate`):

* offline, by the picture alone (the visual query, or the picture model): per joint RMS and
  largest error in % of its range, and the share of pictures trusted (every joint within
  ``locate_tolerance``, 2%);
* with the robot at hand: a joint left uncertain is found by moving the robot and comparing
  the camera's pictures with the given one (:meth:`~vcs.plan.pictures.PictureSenses.look_closer`);
  the pictures that took, per picture;
* offline, the joints the picture left uncertain given as their true commands.

Prints one table; the truth is the pose the picture was rendered at.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import vcs
from vcs.plan.pictures import PictureRoadmap
from vcs.world import demo_scene, obstacle_pictures, sample

#: Robot, sightings and the maps' training epochs (None: discover's default). The short
#: 3-link arm is the test suite's: its picture model's held-out error leaves every picture's
#: last joint beyond 2%.
SETUPS = {
    "arm3": ("arm3", 3000, None),
    "arm3_short": ("arm3", 1200, 60),
    "scara": ("scara", 3000, None),
}


class _CountingLook:
    """The scene's camera, counting the pictures it takes."""

    def __init__(self, scene) -> None:
        self.scene, self.count = scene, 0

    def __call__(self, q):
        self.count += 1
        return self.scene.observe(q, "both")


def _shares(errors: list[np.ndarray]) -> str:
    if not errors:
        return "-"
    e = 100 * np.abs(np.array(errors))
    rms = np.sqrt(np.mean(e**2, axis=0))
    return " / ".join(f"{r:.2f} ({m:.2f})" for r, m in zip(rms, e.max(axis=0), strict=True))


def evaluate(setup: str, n_poses: int) -> dict:
    robot, n, epochs = SETUPS[setup]
    empty, room = demo_scene(robot, obstacles=False), demo_scene(robot)
    s = sample(empty, n, seed=0, progress=False)
    extra = {} if epochs is None else {"max_epochs": epochs}
    irep = vcs.discover(s.images, s.q, progress=False, joint_names=s.joint_names, **extra)
    span = np.ptp(irep.q, axis=0)
    pictures = obstacle_pictures(room)
    offline = PictureRoadmap.offline(irep, pictures)
    look = _CountingLook(room)
    at_hand = PictureRoadmap(irep, pictures, observe=look)
    poses = np.array(room.free_poses(np.random.default_rng(3), n_poses))
    alone, looked, given = [], [], []
    trusted = {"alone": 0, "looked": 0, "given": 0}
    # Trusted, yet a joint more than 2% of its range off: a silent wrong pose.
    wrong = {"alone": 0, "looked": 0, "given": 0}
    looks, seconds = [], []
    for pose in poses:
        picture = room.observe(pose, "both")
        pose_alone = offline.locate(picture)
        alone.append((pose_alone.q - pose) / span)
        vague = np.flatnonzero(pose_alone.spread / span > offline.senses.locate_tolerance)
        trusted["alone"] += int(pose_alone.known and vague.size == 0)
        off = np.abs(alone[-1]).max() > 0.02
        wrong["alone"] += int(pose_alone.known and vague.size == 0 and off)
        before, t0 = look.count, time.perf_counter()
        try:
            q, _ = at_hand.senses.locate(picture)
            looked.append((q - pose) / span)
            trusted["looked"] += 1
            wrong["looked"] += int(np.abs(looked[-1]).max() > 0.02)
        except vcs.PlanningError:
            pass
        looks.append(look.count - before)
        seconds.append(time.perf_counter() - t0)
        try:
            q, _ = offline.senses.locate(picture, given={int(j): float(pose[j]) for j in vague})
            given.append((q - pose) / span)
            trusted["given"] += 1
            wrong["given"] += int(np.abs(given[-1]).max() > 0.02)
        except vcs.PlanningError:
            pass
    return {
        "robot": setup,
        "joints": irep.joint_names,
        "poses": n_poses,
        "trusted": trusted,
        "wrong": wrong,
        "alone": _shares(alone),
        "looked": _shares(looked),
        "given": _shares(given),
        "looks_median": float(np.median(looks)),
        "seconds_median": float(np.median(seconds)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=40)
    parser.add_argument("--robots", nargs="+", default=list(SETUPS), choices=list(SETUPS))
    args = parser.parse_args()
    for robot in args.robots:
        r = evaluate(robot, args.poses)
        print(f"{robot}: joints {', '.join(r['joints'])}; {r['poses']} pictures")
        print(f"  trusted: {r['trusted']}; of those more than 2% off: {r['wrong']}")
        print(f"  picture alone,    RMS (max) % of range: {r['alone']}")
        print(
            f"  looking at hand,  RMS (max) % of range: {r['looked']}  "
            f"(median {r['looks_median']:.0f} pictures, {r['seconds_median']:.2f} s each)"
        )
        print(f"  vague joints given, RMS (max) % of range: {r['given']}", flush=True)


if __name__ == "__main__":
    main()
