"""An obstacle's node tests (algorithm 2, step 2) in blocks on a Dask cluster, or in-process
without one (:mod:`vcs._blocks`): for roadmaps whose silhouettes live on disk."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._blocks import _RETRIES, _aligned, _check_block, _ranges, _run_blocks, _Shared
from vcs.errors import InputError

if TYPE_CHECKING:
    import distributed

__all__ = ["obstacle_hits"]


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
