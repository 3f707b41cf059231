"""Babbling in blocks on a Dask cluster, or in-process without one (:mod:`vcs._blocks`).

A block renders its sightings with a seed derived from each sighting's index, so the result
does not depend on the cluster; workers build the scene from a few-byte
:class:`SceneRecipe` instead of receiving a pickled scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vcs._blocks import _RETRIES, _aligned, _check_block, _ranges, _run_blocks, _Shared
from vcs.errors import InputError
from vcs.io.sightings import Sightings
from vcs.world.base_scene import BaseScene, What
from vcs.world.demos import DEMOS, URDF_DEMOS, demo_scene

if TYPE_CHECKING:
    import distributed

__all__ = ["SceneRecipe", "sample_blocks"]


@dataclass(frozen=True)
class SceneRecipe:
    """How to build a demo scene: its name and the keyword arguments of :func:`demo_scene`.

    A recipe is a few bytes where a pickled :class:`Scene` is some 200 KB (mostly its
    supersampled floor), and a worker builds each recipe's scene once and keeps it
    (:func:`SceneRecipe.build` is cached per process), so blocks ship only the recipe.

    Parameters
    ----------
    name : str
        One of :data:`vcs.world.DEMOS` or :data:`vcs.world.URDF_DEMOS` (a worker then builds
        its own pybullet server).
    kwargs : tuple of (str, object) pairs
        Keyword arguments of :func:`vcs.world.demo_scene`, sorted by name; use
        :meth:`demo` rather than building this by hand.

    Examples
    --------
    >>> recipe = SceneRecipe.demo("arm3", obstacles=False, noise_std=2.0)
    >>> recipe.build().noise_std
    2.0
    """

    name: str
    kwargs: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.name not in DEMOS + URDF_DEMOS:
            raise InputError(f"unknown demo {self.name!r}; choose one of {DEMOS + URDF_DEMOS}")
        try:
            # The per-worker cache is keyed by the recipe, so it must hash.
            hash(self)
        except TypeError as exc:
            raise InputError(
                f"scene recipe arguments must be hashable (tuples, not lists): {exc}"
            ) from exc

    @classmethod
    def demo(cls, name: str, **kwargs: Any) -> SceneRecipe:
        """The recipe of ``demo_scene(name, **kwargs)``."""
        return cls(name, tuple(sorted(kwargs.items())))

    def build(self) -> BaseScene:
        """The scene, built once per process and then shared (scenes are read-only while
        rendering with explicit generators)."""
        return _built_scene(self)


@lru_cache(maxsize=8)
def _built_scene(recipe: SceneRecipe) -> BaseScene:
    return demo_scene(recipe.name, **dict(recipe.kwargs))


def _noise_generator(seed: int, index: int) -> np.random.Generator:
    """The sensor-noise generator of sighting ``index``.

    One generator per sighting, rather than one per block, makes the sightings independent
    of the block size as well as of the workers. ``spawn_key=(1, index)`` is child ``index``
    of the noise seed of :func:`vcs.world.sample` (``SeedSequence(seed).spawn(2)[1]``), a
    stream of its own.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, index)))


def _render_block(
    q: NDArray[np.float64],
    start: int,
    *,
    scene: _Shared | SceneRecipe,
    seed: int,
    what: What,
) -> NDArray[np.uint8]:
    """Pictures of the poses ``q``, which are sightings ``start, start + 1, ...``."""
    world: BaseScene = scene.build() if isinstance(scene, SceneRecipe) else scene.value
    q = _aligned(q)
    images = np.empty((len(q), *world.image_shape), dtype=np.uint8)
    # A noise-free scene draws nothing: skip making the generators, a few percent of a render.
    noisy = world.noise_std > 0.0
    for i, qi in enumerate(q):
        rng = _noise_generator(seed, start + i) if noisy else None
        images[i] = world.observe(qi, what, rng)
    return images


def sample_blocks(
    scene: BaseScene | SceneRecipe,
    n: int,
    seed: int = 0,
    *,
    what: What = "robot",
    block: int = 1024,
    client: distributed.Client | None = None,
    retries: int = _RETRIES,
) -> Sightings:
    """Babble in blocks: :func:`vcs.world.sample`, with the pictures taken on a cluster.

    Parameters
    ----------
    scene : Scene or SceneRecipe
        The robot and cameras. A :class:`SceneRecipe` is rebuilt once on each worker; a
        :class:`Scene` is pickled and sent to each worker once.
    n : int
        Number of sightings.
    seed : int
        Seed of the poses and the sensor noise (non-negative).
    what : {"robot", "both"}
        As for :func:`vcs.world.sample`.
    block : int
        Sightings per task.
    client : distributed.Client, optional
        Cluster to render on; None renders here, block after block.
    retries : int
        Reruns of a block whose function raised.

    Returns
    -------
    Sightings
        ``images`` of shape ``(n,) + scene.image_shape`` (uint8) and ``q`` of shape
        ``(n, n_dof)``.

    Raises
    ------
    InputError
        Negative ``n`` or ``seed``, a bad ``what`` or ``block``.

    Notes
    -----
    The poses are drawn here, exactly as :func:`vcs.world.sample` draws them: one generator
    for all ``n``, vectorised and cheap next to the pictures (the carrier's rejection
    sampling would change its poses if split into blocks). Sighting ``i``'s sensor noise
    comes from a generator of its own, seeded by ``(seed, i)``. Hence:

    * the result depends on ``(scene, n, seed, what)`` only: not on the client, the
      workers, the order of the blocks or ``block``;
    * for a noise-free scene (``noise_std == 0``, the demos' default) it equals
      ``sample(scene, n, seed, what=what)`` bit for bit;
    * with sensor noise, the poses equal ``sample``'s and the noise is drawn from other,
      equally distributed, streams.

    The poses travel inside the tasks, ``8 n_dof`` bytes per sighting (240 MB for ``10^7``
    sightings of a 3-joint arm), against ``H W 3`` bytes per picture coming back, all of
    which must fit in this process's memory.
    """
    n = int(n)
    if n < 0:
        raise InputError(f"n must be >= 0, got {n}")
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if what not in ("robot", "both"):
        raise InputError(f"what must be 'robot' or 'both' for sightings, got {what!r}")
    block = _check_block(block)
    local = scene.build() if isinstance(scene, SceneRecipe) else scene
    if not isinstance(local, BaseScene):
        raise InputError(f"scene must be a Scene or a SceneRecipe, got {type(scene).__name__}")
    # The same generator and call as vcs.world.sample, so that the poses are the same.
    q_rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[0])
    q = np.ascontiguousarray(local.robot.sample_q(q_rng, n), dtype=np.float64)
    ranges = _ranges(n, block)
    blocks = [(q[a:b], a) for a, b in ranges]
    # A recipe is a few bytes and goes in every task; a scene is sent to each worker once.
    shared = {"scene": scene} if isinstance(scene, BaseScene) else {}
    const: dict[str, Any] = {"seed": int(seed), "what": what}
    if isinstance(scene, SceneRecipe):
        const["scene"] = scene
    parts = _run_blocks(client, _render_block, blocks, shared=shared, const=const, retries=retries)
    images = np.concatenate(parts) if parts else np.empty((0, *local.image_shape), dtype=np.uint8)
    return Sightings(images, q, local.camera_names, local.robot.joint_names)
