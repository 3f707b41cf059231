"""Motor babbling: random valid poses and what the cameras see of them (paper, section I)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs._joints import joint_span
from vcs._progress import progress_bar
from vcs.errors import InputError
from vcs.io.sightings import Sightings
from vcs.io.store import _META, SightingStore
from vcs.sense.segmentation import BackgroundSubtractor
from vcs.world.base_scene import BaseScene, What

__all__ = ["sample", "obstacle_pictures", "sample_to_store"]


def sample(
    scene: BaseScene, n: int, seed: int = 0, *, what: What = "robot", progress: bool = True
) -> Sightings:
    """Babble: move the robot to ``n`` random valid poses and take a picture of each.

    Parameters
    ----------
    scene : BaseScene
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
    for i in progress_bar(range(n), desc="sightings", enabled=progress):
        images[i] = scene.observe(q[i], what, noise_rng)
    return Sightings(images, q, scene.camera_names, scene.robot.joint_names)


def obstacle_pictures(scene: BaseScene, n: int = 6, seed: int = 0) -> list[NDArray[np.uint8]]:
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
    scaled = candidates / joint_span(candidates)
    chosen = [0]
    gap = np.linalg.norm(scaled - scaled[0], axis=1)
    while len(chosen) < n:
        chosen.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(scaled - scaled[chosen[-1]], axis=1))
    views = np.stack([scene.observe(candidates[i], "both", rng) for i in chosen])
    if views.ndim == 4:
        views = views[:, None]
    return [np.ascontiguousarray(views[:, c]) for c in range(views.shape[1])]


def _scene_fingerprint(scene: BaseScene) -> dict[str, Any]:
    """What identifies a scene's pictures well enough to refuse resuming with another one."""
    # The camera's imaging only when it does something: stores made before it existed match.
    imaging = {} if scene.imaging.is_ideal else {"imaging": repr(scene.imaging)}
    return {
        **imaging,
        "scene": repr(scene),
        "image_shape": list(scene.image_shape),
        "noise_std": scene.noise_std,
        "brightness": scene.brightness,
        "supersample": scene.supersample,
        "joint_limits": np.asarray(scene.robot.joint_limits, dtype=float).tolist(),
    }


def _layout_matches(store: SightingStore, scene: BaseScene, n: int, masks: bool) -> bool:
    return (
        len(store) == n
        and store.image_shape == tuple(scene.image_shape)
        and store.joint_names == tuple(scene.robot.joint_names)
        and store.camera_names == scene.camera_names
        and (store.masks is not None) == bool(masks)
    )


def _segmenters(scene: BaseScene) -> list[BackgroundSubtractor]:
    """One background subtractor per camera, fitted on the scene's empty workspace."""
    bg = scene.background()
    views = [bg] if bg.ndim == 3 else list(bg)
    return [BackgroundSubtractor().fit(v) for v in views]


def _silhouettes(subs: list[BackgroundSubtractor], images: NDArray[np.uint8]) -> NDArray:
    if len(subs) == 1:
        return subs[0].transform(images)
    return np.stack([s.transform(images[:, c]) for c, s in enumerate(subs)], axis=1)


def sample_to_store(
    scene: BaseScene,
    n: int,
    folder: str | os.PathLike[str],
    seed: int = 0,
    chunk: int = 2048,
    progress: bool = True,
    *,
    what: What = "robot",
    masks: bool = False,
    on_chunk: Callable[[SightingStore], None] | None = None,
) -> SightingStore:
    """Babble ``n`` sightings into a store on disk, chunk by chunk, resumably.

    The poses and images are those of :func:`vcs.world.sample` with the same ``scene``,
    ``n``, ``seed`` and ``what``, bit for bit, but at most one chunk of images is in memory.
    After each chunk the store is committed (arrays flushed, then ``meta.json`` replaced
    with the new ``complete`` and the sensor-noise generator's state). Called again on the
    folder of an interrupted run, it checks that the scene, ``n``, ``seed`` and ``what`` are
    the same and continues from ``complete``; on a finished store it does nothing.

    Parameters
    ----------
    scene : BaseScene
        Robot and cameras.
    n : int
        Number of sightings, at least 1.
    folder : path-like
        The store's folder (created, or resumed).
    seed : int, default 0
        Seed of the poses and the sensor noise, as for :func:`vcs.world.sample`.
    chunk : int, default 2048
        Sightings rendered and committed at a time (2048 64x64 RGB images: 25 MB).
    progress : bool, default True
        Show a tqdm progress bar.
    what : {"robot", "both"}, default "robot"
        As for :func:`vcs.world.sample`.
    masks : bool, default False
        Also store the robot's silhouettes, by background subtraction against the scene's
        empty workspace (:meth:`Scene.background`) with the settings :func:`vcs.discover`
        uses (``threshold=40``, ``min_area=4``): what ``discover(...,
        background=scene.background())`` computes.
    on_chunk : callable, optional
        Called with the store after each chunk is committed (progress reports, tests).

    Returns
    -------
    SightingStore
        The finished store, open read-only.

    Raises
    ------
    InputError
        Bad ``n``, ``chunk`` or ``what``; or ``folder`` holds a store of other sightings (a
        store filled by hand, another scene, ``n``, ``seed``, ``what`` or ``masks``).
    FileFormatError
        ``folder`` holds a damaged store.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise InputError(f"n must be a positive integer, got {n!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise InputError(f"chunk must be a positive integer, got {chunk!r}")
    if what not in ("robot", "both"):
        raise InputError(f"what must be 'robot' or 'both' for sightings, got {what!r}")
    n, folder = int(n), Path(folder)
    recipe = {
        "seed": int(seed),
        "n": n,
        "what": what,
        "masks": bool(masks),
        **_scene_fingerprint(scene),
    }
    # Exactly vcs.world.sample's generators: poses from the first child seed, all n drawn at
    # once (a few MB even for 200000 poses; drawing them in chunks would change them), noise
    # from the second, consumed one observation after another.
    q_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    q = np.ascontiguousarray(scene.robot.sample_q(q_rng, n), dtype=np.float64)

    fresh = {**recipe, "noise_state": noise_rng.bit_generator.state}
    if (folder / _META).exists():
        store = SightingStore.open(folder, "r+")
        done = store.sampling
        recorded = None if done is None else {k: v for k, v in done.items() if k != "noise_state"}
        if done is None and store.complete == 0 and _layout_matches(store, scene, n, masks):
            # An empty store of these sightings' layout whose recipe was never recorded:
            # creation cut short between its two meta.json writes, or made by hand. Nothing
            # is in it yet, so filling it loses nothing.
            store._commit(0, fresh)
        elif recorded != recipe:
            raise InputError(
                f"{folder} holds a store of other sightings (recorded recipe {recorded}, "
                f"asked for {recipe}); use another folder"
            )
        elif not np.array_equal(np.asarray(store.q[: store.complete]), q[: store.complete]):
            raise InputError(f"{folder}: the stored poses are not those of seed {seed}")
        else:
            assert done is not None  # recorded == recipe
            noise_rng.bit_generator.state = done["noise_state"]
    else:
        store = SightingStore.create(
            folder,
            n,
            scene.image_shape,
            scene.robot.n_dof,
            joint_names=scene.robot.joint_names,
            camera_names=scene.camera_names,
            masks=masks,
        )
        store._commit(0, fresh)

    subs = _segmenters(scene) if masks else None
    bar = progress_bar(total=n, initial=store.complete, desc="sightings", enabled=progress)
    try:
        for start in range(store.complete, n, int(chunk)):
            stop = min(start + int(chunk), n)
            images = np.empty((stop - start, *scene.image_shape), dtype=np.uint8)
            for i in range(start, stop):
                images[i - start] = scene.observe(q[i], what, noise_rng)
            sil = _silhouettes(subs, images) if subs is not None else None
            store._put(start, images, q[start:stop], sil)
            # The generator's state after row stop - 1 goes into the same atomic meta.json
            # as complete = stop: a resumed run draws row stop's noise from exactly there.
            store._commit(stop, {**recipe, "noise_state": noise_rng.bit_generator.state})
            bar.update(stop - start)
            if on_chunk is not None:
                on_chunk(store)
    finally:
        bar.close()
    store.close()
    return SightingStore.open(folder, "r")
