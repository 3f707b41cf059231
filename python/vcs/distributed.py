"""The embarrassingly parallel stages on a Dask cluster, or in-process without one.

Four stages of the paper's pipeline split into independent blocks: babbling (rendering the
sightings, section I), rows of the exact k-NN search (algorithm 1, step 1), geodesics from
landmarks (step 2 of Landmark Isomap) and the node tests of an obstacle on the Visual Roadmap
(algorithm 2, step 2). Each function here takes ``client``: a :class:`distributed.Client` runs
the blocks on its cluster, ``None`` runs the very same block function in this process, one
block after another. Either way the result is the same, bit for bit.

Why the results cannot depend on the cluster
--------------------------------------------
A block is a pure function of its arguments: the shared inputs (scattered once to every
worker), the block's own rows, and for babbling a seed derived from the sighting's index.
Nothing depends on which worker runs a block, in which order, or how many times. That is
also what makes the cluster fault tolerant: when a worker dies, the scheduler reruns its
blocks (and recomputes results it held) on the survivors; ``retries`` additionally reruns a
block whose function raised (a transient ``MemoryError``, say).

Pointing it at a cluster
------------------------
Start a scheduler and workers where ``vcs`` is installed (``dask scheduler`` on one machine,
``dask worker tcp://scheduler:8786 --nthreads 1`` on each, or dask-jobqueue / dask-kubernetes),
then pass ``distributed.Client("tcp://scheduler:8786")``. The Rust kernels release the GIL and
parallelise with rayon inside a block; give a worker either one Dask thread and let rayon use
the cores, or one Dask thread per core with ``RAYON_NUM_THREADS=1``, not both.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs.errors import InputError
from vcs.manifold import NeighbourhoodGraph
from vcs.query import _not_self
from vcs.world.demos import DEMOS, demo_scene
from vcs.world.scene import Scene, What
from vcs.world.sightings import Sightings

if TYPE_CHECKING:
    import distributed

__all__ = [
    "SceneRecipe",
    "sample_blocks",
    "knn_blocks",
    "landmark_geodesics",
    "obstacle_hits",
]

# Reruns of a block whose function raised. A worker that dies is handled apart from this: the
# scheduler reschedules its blocks on its own, up to ``distributed.scheduler.allowed-failures``
# deaths per block (3 by default).
_RETRIES = 2


# --------------------------------------------------------------------------------------------
# Scenes on the workers


@dataclass(frozen=True)
class SceneRecipe:
    """How to build a demo scene: its name and the keyword arguments of :func:`demo_scene`.

    A recipe is a few bytes where a pickled :class:`Scene` is some 200 KB (mostly its
    supersampled floor), and a worker builds each recipe's scene once and keeps it
    (:func:`SceneRecipe.build` is cached per process), so blocks ship only the recipe.

    Parameters
    ----------
    name : str
        One of :data:`vcs.world.DEMOS`.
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
        if self.name not in DEMOS:
            raise InputError(f"unknown demo {self.name!r}; choose one of {DEMOS}")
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

    def build(self) -> Scene:
        """The scene, built once per process and then shared (scenes are read-only while
        rendering with explicit generators)."""
        return _built_scene(self)


@lru_cache(maxsize=8)
def _built_scene(recipe: SceneRecipe) -> Scene:
    return demo_scene(recipe.name, **dict(recipe.kwargs))


# --------------------------------------------------------------------------------------------
# One way to run blocks, with or without a cluster


class _Shared:
    """An input that every block reads, sent to each worker once.

    Dask hands a worker the arrays it receives as views into its network buffers, at any
    byte offset: often not aligned even to the element size, which the Rust core refuses
    (and numpy runs slowly on). The wrapper realigns its array once when it is unpickled on
    a worker, including a replacement worker that fetches it from a peer, rather than once
    per block.
    """

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value

    def __reduce__(self) -> tuple[Callable[[Any], _Shared], tuple[Any]]:
        return (_arrive, (self.value,))


def _arrive(value: Any) -> _Shared:
    return _Shared(_aligned(value))


def _aligned(value: Any) -> Any:
    """``value``, as a C-contiguous aligned array if it is an array (copied only if not)."""
    if isinstance(value, np.ndarray):
        return np.require(value, requirements=("C", "A"))
    return value


def _run_blocks(
    client: distributed.Client | None,
    fn: Callable[..., Any],
    blocks: Sequence[tuple[Any, ...]],
    *,
    shared: Mapping[str, Any] | None = None,
    const: Mapping[str, Any] | None = None,
    retries: int = _RETRIES,
) -> list[Any]:
    """``[fn(*args, **shared, **const) for args in blocks]``, on ``client``'s cluster if any.

    ``shared`` holds the large inputs every block reads, each passed to ``fn`` as a
    :class:`_Shared`: they are sent to every worker once (``broadcast=True``) rather than
    once per block, and a replica surviving on another worker is what lets a block rerun
    after its worker died. ``const`` holds small arguments, embedded in each task. The
    blocks' own arguments are embedded too, so that the scheduler can always recompute a
    lost block from its task alone (data scattered to one worker would be lost with it);
    ``fn`` must realign them (:func:`_aligned`).
    """
    wrapped = {name: _Shared(value) for name, value in (shared or {}).items()}
    const = dict(const or {})
    if client is None:
        return [fn(*args, **wrapped, **const) for args in blocks]
    if not blocks:
        return []
    # hash=False: a random key, so that dask does not pickle a large input only to name it.
    futures_shared = {
        name: client.scatter(value, broadcast=True, hash=False) for name, value in wrapped.items()
    }
    futures = client.map(fn, *zip(*blocks, strict=True), retries=retries, **futures_shared, **const)
    return list(client.gather(futures))


def _check_block(block: int, name: str = "block") -> int:
    if not isinstance(block, int | np.integer) or isinstance(block, bool) or block < 1:
        raise InputError(f"{name} must be a positive integer, got {block!r}")
    return int(block)


def _ranges(n: int, block: int) -> list[tuple[int, int]]:
    return [(s, min(s + block, n)) for s in range(0, n, block)]


# --------------------------------------------------------------------------------------------
# Babbling (paper, section I)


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
    world: Scene = scene.build() if isinstance(scene, SceneRecipe) else scene.value
    q = _aligned(q)
    images = np.empty((len(q), *world.image_shape), dtype=np.uint8)
    # A noise-free scene draws nothing: skip the generators (11 us each, 3% of a 64x64 picture).
    noisy = world.noise_std > 0.0
    for i, qi in enumerate(q):
        rng = _noise_generator(seed, start + i) if noisy else None
        images[i] = world.observe(qi, what, rng)
    return images


def sample_blocks(
    scene: Scene | SceneRecipe,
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
    if not isinstance(local, Scene):
        raise InputError(f"scene must be a Scene or a SceneRecipe, got {type(scene).__name__}")
    # The same generator and call as vcs.world.sample, so that the poses are the same.
    q_rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[0])
    q = np.ascontiguousarray(local.robot.sample_q(q_rng, n), dtype=np.float64)
    ranges = _ranges(n, block)
    blocks = [(q[a:b], a) for a, b in ranges]
    # A recipe is a few bytes and goes in every task; a scene is sent to each worker once.
    shared = {"scene": scene} if isinstance(scene, Scene) else {}
    const: dict[str, Any] = {"seed": int(seed), "what": what}
    if isinstance(scene, SceneRecipe):
        const["scene"] = scene
    parts = _run_blocks(client, _render_block, blocks, shared=shared, const=const, retries=retries)
    images = np.concatenate(parts) if parts else np.empty((0, *local.image_shape), dtype=np.uint8)
    return Sightings(images, q, local.camera_names, local.robot.joint_names)


# --------------------------------------------------------------------------------------------
# Exact k-NN in row blocks (paper, algorithm 1, step 1)


def _drop_self(
    idx: NDArray[np.int64], dist: NDArray[np.float64], start: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """A block's ``k + 1`` neighbours without each row's own index (row ``r`` is sample
    ``start + r``), keeping ``k``, with their distances."""
    keep = _not_self(idx, start)
    m, k = idx.shape[0], idx.shape[1] - 1
    return idx[keep].reshape(m, k), dist[keep].reshape(m, k)


def _knn_block(
    start: int, stop: int, *, x: _Shared, k: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    data = x.value
    # A row slice of a C-order array is C-contiguous: no copy.
    idx, dist = _core.knn_query(data[start:stop], data, k + 1)
    return _drop_self(idx, dist, start)


def knn_blocks(
    X: ArrayLike,
    k: int,
    *,
    block: int = 4096,
    client: distributed.Client | None = None,
    retries: int = _RETRIES,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Exact ``k`` nearest neighbours of every sample, itself excluded, in blocks of rows.

    Parameters
    ----------
    X : array_like of shape (n_samples, n_features)
        Centred samples (:func:`vcs.manifold._centre_varying`), converted to C-contiguous
        float32; sent to every worker once.
    k : int
        Neighbours per sample.
    block : int
        Query rows per task; each task searches all ``n_samples`` rows.
    client : distributed.Client, optional
        Cluster to search on; None searches here.
    retries : int
        Reruns of a block whose function raised.

    Returns
    -------
    indices : ndarray of shape (n_samples, k), int64
        Nearest first, ties by index.
    distances : ndarray of shape (n_samples, k), float64
        Euclidean distances, recomputed exactly.

    Raises
    ------
    InputError
        ``X`` not 2-D or not finite, ``k < 1``, fewer than ``k + 1`` samples, bad ``block``.

    Notes
    -----
    Equal to ``_core.knn(X, k)`` wherever distances are not tied; with ties the two may pick
    different samples at the same distance, because each task's float32 Gram search
    shortlists candidates before the exact re-ranking. A task costs ``2 block n D`` flops
    and the full search ``2 n^2 D``, twice what ``_core.knn`` needs on one machine (it
    multiplies each pair of blocks once, for both): the price of independent tasks.
    """
    x = np.ascontiguousarray(X, dtype=np.float32)
    if x.ndim != 2:
        raise InputError(f"X must be 2-D (n_samples, n_features), got shape {x.shape}")
    if not np.isfinite(x).all():
        raise InputError("X must be finite (no NaN or inf)")
    k = _check_block(k, "k")
    n = x.shape[0]
    if n < k + 1:
        raise InputError(f"X has {n} samples; k = {k} needs at least k + 1 = {k + 1}")
    block = _check_block(block)
    parts = _run_blocks(
        client, _knn_block, _ranges(n, block), shared={"x": x}, const={"k": k}, retries=retries
    )
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
    )


# --------------------------------------------------------------------------------------------
# Geodesics from landmarks (Landmark Isomap, step 2)


def _geodesic_block(
    sources: NDArray[np.int64], *, indptr: _Shared, indices: _Shared, weights: _Shared
) -> NDArray[np.float64]:
    return _core.shortest_paths(indptr.value, indices.value, weights.value, _aligned(sources))


def landmark_geodesics(
    graph: NeighbourhoodGraph,
    sources: ArrayLike,
    *,
    block: int = 64,
    client: distributed.Client | None = None,
    retries: int = _RETRIES,
) -> NDArray[np.float64]:
    """Dijkstra distances on the neighbourhood graph from each source, in blocks of sources.

    Parameters
    ----------
    graph : NeighbourhoodGraph
        The k-NN graph; its CSR arrays are sent to every worker once.
    sources : array_like of int, shape (n_sources,)
        Source nodes (the landmarks).
    block : int
        Sources per task.
    client : distributed.Client, optional
        Cluster to run on; None runs here.
    retries : int
        Reruns of a block whose function raised.

    Returns
    -------
    ndarray of shape (n_sources, n_nodes), float64
        Equal to ``graph.shortest_paths(sources)``; ``inf`` where a node is unreachable.

    Raises
    ------
    InputError
        Sources not 1-D integers in ``[0, n_nodes)``, bad ``block``.
    """
    src = np.asarray(sources)
    if src.ndim != 1 or (src.size and not np.issubdtype(src.dtype, np.integer)):
        raise InputError(
            f"sources must be a 1-D array of node indices, got {src.dtype} {src.shape}"
        )
    src = np.ascontiguousarray(src, dtype=np.int64)
    n = graph.n_nodes
    if src.size and (src.min() < 0 or src.max() >= n):
        raise InputError(f"sources must lie in [0, {n}), got [{src.min()}, {src.max()}]")
    block = _check_block(block)
    csr = {
        "indptr": np.ascontiguousarray(graph.indptr, dtype=np.int64),
        "indices": np.ascontiguousarray(graph.indices, dtype=np.int64),
        "weights": np.ascontiguousarray(graph.weights, dtype=np.float64),
    }
    blocks = [(src[a:b],) for a, b in _ranges(len(src), block)]
    parts = _run_blocks(client, _geodesic_block, blocks, shared=csr, retries=retries)
    return np.concatenate(parts) if parts else np.empty((0, n), dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Node tests of obstacles (paper, algorithm 2, step 2)


def _hits_block(nodes: NDArray[np.uint64], *, obstacles: _Shared) -> NDArray[np.bool_]:
    return _core.overlap_any(_aligned(nodes), obstacles.value)


def _check_bits(bits: ArrayLike, name: str) -> NDArray[np.uint64]:
    arr = np.asarray(bits)
    if arr.dtype != np.uint64 or arr.ndim != 2:
        raise InputError(
            f"{name} must be 2-D uint64 packed masks (vcs.pack_masks), got {arr.dtype} "
            f"of shape {arr.shape}"
        )
    return np.ascontiguousarray(arr)


def obstacle_hits(
    node_bits: ArrayLike,
    obstacle_bits: ArrayLike,
    *,
    block: int = 65536,
    client: distributed.Client | None = None,
    retries: int = _RETRIES,
) -> NDArray[np.bool_]:
    """Which node silhouettes overlap which obstacle silhouettes, in blocks of nodes.

    The Visual Collision Theorem's test (paper, algorithm 2, step 2) for one camera: a node
    whose silhouette shares a pixel with an obstacle's may collide with it.

    Parameters
    ----------
    node_bits : array_like of shape (n_nodes, n_words), uint64
        Packed node silhouettes (``_core.pack_masks``), one camera.
    obstacle_bits : array_like of shape (n_obstacles, n_words), uint64
        Packed obstacle silhouettes of the same camera; sent to every worker once.
    block : int
        Nodes per task. The test reads 8 bytes per word and does almost nothing with them,
        so blocks are large: a task must outweigh its scheduling (about a millisecond).
    client : distributed.Client, optional
        Cluster to test on; None tests here.
    retries : int
        Reruns of a block whose function raised.

    Returns
    -------
    ndarray of shape (n_nodes, n_obstacles), bool
        Equal to ``_core.overlap_any(node_bits, obstacle_bits)``.

    Raises
    ------
    InputError
        Not 2-D uint64, different word counts, bad ``block``.
    """
    nodes = _check_bits(node_bits, "node_bits")
    obstacles = _check_bits(obstacle_bits, "obstacle_bits")
    if nodes.shape[1] != obstacles.shape[1]:
        raise InputError(
            f"node_bits and obstacle_bits must have the same words per mask, got "
            f"{nodes.shape[1]} and {obstacles.shape[1]}"
        )
    block = _check_block(block)
    blocks = [(nodes[a:b],) for a, b in _ranges(len(nodes), block)]
    parts = _run_blocks(
        client, _hits_block, blocks, shared={"obstacles": obstacles}, retries=retries
    )
    return np.concatenate(parts) if parts else np.zeros((0, len(obstacles)), dtype=bool)
