"""The neighbourhood graph on image distance (algorithm 1, step 1) and its geodesics.

Every search of the sightings for their nearest neighbours goes through here: the exact k-NN
of the Rust core (:func:`exact_neighbours`, made float64-exact by :func:`rerank`), the
symmetric graph it spans (:class:`NeighbourhoodGraph`, :func:`graph_from_neighbours`), and
what to do when that graph falls apart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._memory import memory_budget, require_memory
from vcs._progress import counted_run
from vcs._validation import check_choice
from vcs.errors import DisconnectedGraphError

__all__ = [
    "Bridge",
    "Geodesics",
    "KnnGraph",
    "NeighbourhoodGraph",
    "Frame",
    "Neighbours",
    "command_neighbours",
    "centre_varying",
    "exact_neighbours",
    "graph_from_neighbours",
    "knn_graph",
    "rerank",
]

_CORE_DTYPES = (np.uint8, np.float32, np.float64)


#: Joins the components of a graph: ``labels -> (i, j, distance)`` of the added edges.
Bridge = Callable[[NDArray[np.int64]], tuple[NDArray[np.int64], NDArray[np.int64], NDArray]]


#: How geodesics travel on the neighbourhood graph (:meth:`NeighbourhoodGraph.shortest_paths`).
Geodesics = Literal["edges", "triangles"]


#: Centred varying columns, the mean of all columns, the kept columns (None: all).
Frame = tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.int64] | None]


def check_geodesics_fit(n_sources: int, n_nodes: int) -> None:
    """Refuse (:class:`~vcs.errors.TooLargeError`) geodesics from ``n_sources`` to
    ``n_nodes`` sightings whose float64 matrix would not fit in memory, saying how many
    sightings would: the exact path keeps all of them at once."""
    fits = int(np.sqrt(memory_budget() / 8.0))
    require_memory(
        8.0 * n_sources * n_nodes,
        f"geodesic distances from {n_sources} to {n_nodes} sightings ({n_sources} x "
        f"{n_nodes} float64)",
        remedy=f"about {fits} sightings fit all pairs; take fewer, or embed them with "
        "vcs.LandmarkIsomap, whose geodesics run from a few landmarks only",
    )


def centre_varying(data: NDArray) -> Frame:
    """Centre the samples and drop the columns that never vary (Rust, one parallel pass).

    Subtracting the mean sighting removes the shared background, most of each image's norm,
    which keeps the Gram identity of the k-NN search accurate in float32. A pixel that no
    pose ever changes adds nothing to any distance, so dropping it is exact and saves its
    share of the Gram flops (about 40% on the built-in arms).

    Returns the centred varying columns, the mean of all columns, and the indices of the
    varying columns (None when all vary).
    """
    if data.dtype not in _CORE_DTYPES:
        data = data.astype(np.float32)
    centred, mean, columns = _core.centre_varying(np.ascontiguousarray(data))
    return centred, mean, (None if columns.size == data.shape[1] else columns)


class NeighbourhoodGraph:
    """The symmetric k-NN graph of the sightings, in CSR form (both directions stored).

    Attributes
    ----------
    indptr, indices : ndarray of int64
        CSR structure; the neighbours of node ``i`` are ``indices[indptr[i]:indptr[i + 1]]``.
    weights : ndarray of float64
        Euclidean image distance of each edge.
    """

    def __init__(
        self, indptr: NDArray[np.int64], indices: NDArray[np.int64], weights: NDArray[np.float64]
    ) -> None:
        self.indptr = indptr
        self.indices = indices
        self.weights = weights

    @classmethod
    def from_edges(
        cls, n: int, rows: ArrayLike, cols: ArrayLike, weights: ArrayLike
    ) -> NeighbourhoodGraph:
        """Symmetric graph of undirected edges; a repeated edge keeps its smaller weight."""
        indptr, indices, w = _core.graph_from_edges(
            n,
            np.ascontiguousarray(rows, dtype=np.int64),
            np.ascontiguousarray(cols, dtype=np.int64),
            np.ascontiguousarray(weights, dtype=np.float64),
        )
        return cls(indptr, indices, w)

    @property
    def n_nodes(self) -> int:
        return int(self.indptr.shape[0] - 1)

    def neighbours(self, i: int) -> NDArray[np.int64]:
        """Indices of the neighbours of node ``i``."""
        return self.indices[self.indptr[i] : self.indptr[i + 1]]

    def components(self) -> NDArray[np.int64]:
        """Connected-component label of every node, 0 for the largest component."""
        return _core.graph_components(self.indptr, self.indices, self.weights)

    def shortest_paths(
        self,
        sources: ArrayLike | None = None,
        *,
        paths: Geodesics = "edges",
        progress: bool = False,
    ) -> NDArray[np.float64]:
        """Geodesic distances from ``sources`` (all nodes if None), shape (n_sources, n_nodes);
        ``inf`` where a node cannot be reached.

        Parameters
        ----------
        sources : array-like of int, optional
            Source nodes; default all, in order.
        paths : {"edges", "triangles"}, default="edges"
            ``"edges"``: Dijkstra along the edges, scikit-learn's geodesics. ``"triangles"``:
            a node may also be reached through any point of the segment between two joined
            neighbours, with the distance interpolated along it (fast marching on the graph's
            triangles). Edge paths zigzag from sample to sample and overestimate the geodesic
            by an amount that depends on how the samples happen to lie; crossing triangles
            removes much of that error, at about three times the cost (2.0 s against 0.6 s for all
            pairs of the 2-link arm's 4000 sightings on 2 cores). These distances are
            one-way estimates; for all sources the matrix is made symmetric by keeping the
            smaller of ``d(s, t)`` and ``d(t, s)``.
        progress : bool, default=False
            Show the sources searched so far on a bar (on a terminal only): at N = 16000
            the search across triangles takes most of a minute.
        """
        check_choice("paths", paths, ("edges", "triangles"))
        src = None if sources is None else np.ascontiguousarray(sources, dtype=np.int64)
        check_geodesics_fit(self.n_nodes if src is None else len(src), self.n_nodes)
        args = (self.indptr, self.indices, self.weights, src, paths == "triangles")
        return counted_run(
            _core.shortest_paths,
            *args,
            total=self.n_nodes if src is None else len(src),
            desc="geodesics",
            unit="source",
            enabled=progress,
        )

    def to_scipy(self) -> sp.csr_matrix:
        """The graph as a ``scipy.sparse.csr_matrix`` of edge weights."""
        n = self.n_nodes
        return sp.csr_matrix((self.weights, self.indices, self.indptr), shape=(n, n))


@dataclass(frozen=True)
class KnnGraph:
    """The neighbourhood graph of step 1 and what built it.

    Attributes
    ----------
    graph : NeighbourhoodGraph
        Symmetric k-NN graph, bridges included.
    indices, distances : ndarray of shape (n, k)
        Each sample's nearest neighbours (itself excluded), nearest first, and distances.
    n_components : int
        Connected components before bridging.
    bridges : ndarray of shape (n_bridges, 3)
        ``(i, j, distance)`` edges added to connect the components.
    """

    graph: NeighbourhoodGraph
    indices: NDArray[np.int64]
    distances: NDArray[np.float64]
    n_components: int
    bridges: NDArray[np.float64]


@dataclass(frozen=True)
class Neighbours:
    """Each sample's nearest other samples, nearest first, with float64-exact distances.

    Attributes
    ----------
    indices : ndarray of shape (n, k), int64
    distances : ndarray of shape (n, k), float64
    """

    indices: NDArray[np.int64]
    distances: NDArray[np.float64]

    @property
    def k(self) -> int:
        """Neighbours per sample."""
        return int(self.indices.shape[1])

    def first(self, k: int) -> Neighbours:
        """The ``k`` nearest of each sample's neighbours."""
        return Neighbours(self.indices[:, :k], self.distances[:, :k])


# Float64 neighbour rows re-ranked at once: bounds the (rows, candidates, D) temporary to 32 MB.
_RERANK_VALUES = 1 << 22


def rerank(queries: NDArray, data: NDArray, candidates: NDArray[np.int64], k: int) -> Neighbours:
    """The ``k`` candidates nearest to each query, by float64 distance (ties to the earlier
    candidate).

    The core searches in float32 through the Gram identity, whose distances are off by about
    ``sqrt(eps_32) |x|``: negligible for the graph, but not for what reads ratios of the
    smallest distances (TwoNN and the MLE, where near-duplicate sightings of a slow joint came
    out as exact duplicates) or the order of near-ties (the reconstruction weights of visual
    querying). This is the one place where the core's candidates are made exact.
    """
    cand = np.asarray(candidates, dtype=np.int64)
    x = np.asarray(queries).astype(np.float64, copy=False)
    y = np.asarray(data).astype(np.float64, copy=False)
    exact = np.empty(cand.shape)
    step = max(1, min(1024, _RERANK_VALUES // max(1, cand.shape[1] * x.shape[1])))
    for start in range(0, len(x), step):
        rows = slice(start, start + step)
        diff = y[cand[rows]] - x[rows][:, None, :]
        exact[rows] = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    order = np.argsort(exact, axis=1, kind="stable")[:, :k]
    return Neighbours(
        np.take_along_axis(cand, order, axis=1), np.take_along_axis(exact, order, axis=1)
    )


def exact_neighbours(features: NDArray, k: int, block_size: int = 384) -> Neighbours:
    """Each sample's ``k`` nearest other samples with float64-exact distances: the core's
    exact float32 search for ``2 k`` candidates (Rust), re-ranked by :func:`rerank`."""
    data = np.asarray(features)
    m = min(2 * int(k), len(data) - 1)
    centred, _, _ = centre_varying(data)
    cand, _ = _core.knn(centred, m, int(block_size))
    return rerank(data, data, cand, int(k))


def command_neighbours(
    features: NDArray, q_scaled: NDArray, k: int, candidates: int | None = None
) -> Neighbours:
    """Each sample's ``k`` nearest other samples in the features among its ``candidates``
    (default ``1.5 k``) nearest in the commands, with float64 feature distances.

    The graph this gives joins pictures whose poses are near, with the lengths the camera
    sees between them. The image-distance graph joins pictures that look alike, which is
    the same thing only while every joint moves the picture about equally: a joint that
    changes few pixels (a short last link) spreads a picture's image neighbours far along
    it, and poses that look alike at the features' blur (a folded link mirrored) become
    neighbours, so Isomap's geodesics shortcut across the joint and the VCS loses it. A
    joint the camera does not see still gets edges of (near) zero length, so the VCS keeps
    only what the camera sees.
    """
    from scipy.spatial import cKDTree  # local: scipy.spatial is slow to import

    qs = np.asarray(q_scaled, dtype=np.float64)
    n = len(qs)
    kk = min((int(1.5 * int(k)) if candidates is None else int(candidates)) + 1, n)
    _, near = cKDTree(qs).query(qs, k=kk)
    near = np.asarray(near, dtype=np.int64).reshape(n, kk)
    own = near == np.arange(n)[:, None]
    # Without the sample itself: it is among its nearest commands, first unless duplicated.
    keep = np.where(own.any(axis=1)[:, None], ~own, np.arange(kk)[None, :] < kk - 1)
    cand = near[keep].reshape(n, kk - 1)
    return rerank(features, features, cand, min(int(k), kk - 1))


def graph_from_neighbours(
    indices: NDArray[np.int64],
    distances: NDArray[np.float64],
    disconnected: Literal["raise", "connect"],
    bridge: Bridge,
    what: str = "k-NN graph",
    advice: str = (
        "raise n_neighbors or add sightings if they are sparse, or pass "
        "disconnected='connect' if the pieces are one motion split by runs of near-identical "
        "samples"
    ),
) -> KnnGraph:
    """The symmetric graph of each sample's neighbours, connected by ``bridge`` or refused.

    Raises
    ------
    DisconnectedGraphError
        The graph falls apart and ``disconnected="raise"``; it carries the component sizes.
    """
    n, k = indices.shape
    rows = np.repeat(np.arange(n, dtype=np.int64), k)
    graph = NeighbourhoodGraph.from_edges(n, rows, indices.ravel(), distances.ravel())
    labels = graph.components()
    n_comp = int(labels.max()) + 1
    bridges = np.empty((0, 3))
    if n_comp > 1:
        sizes = sorted(np.bincount(labels).tolist(), reverse=True)
        if disconnected == "raise":
            raise DisconnectedGraphError(
                f"the {what} of {n} samples with n_neighbors = {k} has {n_comp} connected "
                f"components of sizes {sizes[:10]}{'...' if n_comp > 10 else ''}; {advice}",
                sizes,
            )
        bi, bj, bd = _spanning_bridges(labels, *bridge(labels))
        bridges = np.column_stack([bi, bj, bd]).astype(np.float64)
        graph = NeighbourhoodGraph.from_edges(
            n,
            np.concatenate([rows, bi]),
            np.concatenate([indices.ravel(), bj]),
            np.concatenate([distances.ravel(), bd]),
        )
    return KnnGraph(graph, indices, distances, n_comp, bridges)


def _spanning_bridges(
    labels: NDArray[np.int64], rows: NDArray, cols: NDArray, dist: NDArray
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Of the closest pairs between components, the shortest ones that join every component
    (Kruskal's minimum spanning tree over the components).

    Joining every pair of components, as scikit-learn does, adds an edge between pieces that
    lie far apart on the manifold; where image distance saturates such an edge is shorter
    than the way round, and geodesics take it. With two components the two rules agree.
    """
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    dist = np.asarray(dist, np.float64)
    parent = np.arange(int(labels.max()) + 1)

    def root(c: int) -> int:
        while parent[c] != c:
            parent[c] = parent[parent[c]]
            c = int(parent[c])
        return c

    keep = []
    for e in np.argsort(dist, kind="stable"):
        a, b = root(int(labels[rows[e]])), root(int(labels[cols[e]]))
        if a != b:
            parent[a] = b
            keep.append(e)
    kept = np.asarray(keep, dtype=np.int64)
    return rows[kept], cols[kept], dist[kept]


def knn_graph(
    centred: NDArray[np.float32],
    n_neighbors: int,
    disconnected: Literal["raise", "connect"] = "raise",
    block_size: int = 384,
) -> KnnGraph:
    """Exact symmetric k-NN graph of centred samples (Rust), connected by the closest pair
    between components (as scikit-learn does) or refused.

    Raises
    ------
    DisconnectedGraphError
        The graph falls apart and ``disconnected="raise"``; it carries the component sizes.
    """
    idx, dist = _core.knn(centred, int(n_neighbors), int(block_size))
    return graph_from_neighbours(
        idx,
        dist,
        disconnected,
        lambda labels: _core.closest_pairs_between_components(centred, labels, int(block_size)),
    )
