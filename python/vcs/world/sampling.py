"""Motor babbling: random valid poses and what the cameras see of them (paper, section I)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from vcs.errors import InputError
from vcs.world.scene import Scene, What
from vcs.world.sightings import Sightings

__all__ = ["sample", "obstacle_pictures"]


def sample(
    scene: Scene, n: int, seed: int = 0, *, what: What = "robot", progress: bool = True
) -> Sightings:
    """Babble: move the robot to ``n`` random valid poses and take a picture of each.

    Parameters
    ----------
    scene : Scene
        Robot and cameras; the scene's lighting and sensor noise apply.
    n : int
        Number of sightings.
    seed : int
        Seed for the poses and the sensor noise: the same seed gives the same sightings.
    what : {"robot", "both"}
        ``"robot"`` (default) pictures the robot in the empty workspace, as the paper acquires
        its images before any obstacle is introduced; ``"both"`` includes the scene's obstacles.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Sightings
        ``images`` of shape ``(n,) + scene.image_shape`` (uint8) and ``q`` of shape
        ``(n, n_dof)`` (float64).
    """
    n = int(n)
    if n < 0:
        raise InputError(f"n must be >= 0, got {n}")
    if what not in ("robot", "both"):
        raise InputError(f"what must be 'robot' or 'both' for sightings, got {what!r}")
    q_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    q = np.ascontiguousarray(scene.robot.sample_q(q_rng, n), dtype=np.float64)
    images = np.empty((n, *scene.image_shape), dtype=np.uint8)
    for i in tqdm(range(n), desc="sightings", disable=not progress, leave=False):
        images[i] = scene.observe(q[i], what, noise_rng)
    return Sightings(images, q, scene.camera_names, scene.robot.joint_names)


def obstacle_pictures(scene: Scene, n: int = 6, seed: int = 0) -> list[NDArray[np.uint8]]:
    """Pictures of the workspace with its obstacles and the robot in ``n`` free poses far apart.

    How a user photographs the obstacles of a robot that cannot leave the scene (a fixed
    base): the robot moves between pictures, and :func:`vcs.segment_obstacle` keeps what stays
    in all of them. Poses far apart (greedy max-min over random free poses, in joint ranges)
    leave few pixels that the robot covers in every picture; such a pixel would be taken for
    an obstacle.

    Returns
    -------
    list of ndarray of shape (n, H, W, 3)
        One stack per camera, in the scene's camera order.
    """
    rng = np.random.default_rng(seed)
    candidates = scene.robot.sample_q(rng, 40 * n)
    candidates = candidates[[not scene.collides(q) for q in candidates]]
    if len(candidates) < n:
        raise InputError(f"found {len(candidates)} free poses to picture, need {n}")
    span = np.ptp(candidates, axis=0)
    scaled = candidates / np.where(span > 0, span, 1.0)
    chosen = [0]
    gap = np.linalg.norm(scaled - scaled[0], axis=1)
    while len(chosen) < n:
        chosen.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(scaled - scaled[chosen[-1]], axis=1))
    views = np.stack([scene.observe(candidates[i], "both", rng) for i in chosen])
    if views.ndim == 4:
        views = views[:, None]
    return [np.ascontiguousarray(views[:, c]) for c in range(views.shape[1])]
