"""The Visual Configuration Space: Isomap on the k-NN graph of sightings (paper, algorithm 1,
steps 1-3).

:class:`Isomap` is a scikit-learn estimator whose heavy steps run in the Rust core: exact k-NN
through the Gram matrix, Dijkstra from every node, the double-centred eigenproblem, and the
residual-variance curve for every target dimension from one decomposition.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import validate_data

from vcs import _core
from vcs._validation import check_choice, flatten_samples
from vcs.errors import DisconnectedGraphError, InputError, InputTypeError, NotFittedError

__all__ = [
    "Isomap",
    "NeighbourhoodGraph",
    "KnnGraph",
    "knn_graph",
    "graph_from_neighbours",
    "GraphEmbedding",
    "Geodesics",
]

# Rows of new samples whose geodesics are assembled at once in ``transform``: bounds the
# temporary (rows x k x n_fit) array to a few hundred MB.
_TRANSFORM_CHUNK = 256


_CORE_DTYPES = (np.uint8, np.float32, np.float64)


#: How geodesics travel on the neighbourhood graph (:meth:`NeighbourhoodGraph.shortest_paths`).
Geodesics = Literal["edges", "triangles"]


#: Centred varying columns, the mean of all columns, the kept columns (None: all).
_Frame = tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.int64] | None]


def _centre_varying(data: NDArray) -> _Frame:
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
        self, sources: ArrayLike | None = None, *, paths: Geodesics = "edges"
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
            removes much of that error, at about seven times the cost. These distances are
            one-way estimates; for all sources the matrix is made symmetric by keeping the
            smaller of ``d(s, t)`` and ``d(t, s)``.
        """
        check_choice("paths", paths, ("edges", "triangles"))
        src = None if sources is None else np.ascontiguousarray(sources, dtype=np.int64)
        return _core.shortest_paths(
            self.indptr, self.indices, self.weights, src, paths == "triangles"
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


#: Joins the components of a graph: ``labels -> (i, j, distance)`` of the added edges.
Bridge = Callable[[NDArray[np.int64]], tuple[NDArray[np.int64], NDArray[np.int64], NDArray]]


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


class GraphEmbedding(TransformerMixin, BaseEstimator):
    """What Isomap and its landmark variant share: input validation, the training frame
    (centred varying columns), the neighbourhood graph and the neighbour search of new
    samples. Sharing them keeps the estimators' inputs, messages and float32 arithmetic
    identical, on which ``transform``'s consistency with ``fit`` relies.

    Subclasses set ``n_neighbors``, ``block_size`` and ``disconnected`` in ``__init__``.
    """

    n_neighbors: int
    block_size: int
    disconnected: Literal["raise", "connect"]
    # uint8 training samples, kept by reference (None when fitted on floats or on a graph).
    _fit_samples: NDArray[np.uint8] | None

    def __sklearn_tags__(self):  # type: ignore[no-untyped-def]
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = False
        return tags

    def _check_positive_ints(self, *names: str) -> None:
        for name in names:
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")
        check_choice("disconnected", self.disconnected, ("raise", "connect"))

    def _fit_graph(self, X: ArrayLike) -> tuple[KnnGraph, int]:
        """Validate the training samples, set the training frame, build the graph; returns
        it and the number of samples."""
        k = int(self.n_neighbors)
        data, sample_shape = self._validate(X, reset=True)
        n = data.shape[0]
        if n < k + 1:
            raise InputError(
                f"Found array with {n} sample(s) (n_samples = {n}); {type(self).__name__} "
                f"with n_neighbors = {k} needs at least n_neighbors + 1 = {k + 1} samples"
            )
        block = int(self.block_size)
        if data.dtype == np.uint8:
            # Bytes, as a camera gives them: exact integer distances in the core, and no
            # float copy of the samples. The float frame that new samples are searched in is
            # built when first needed; until then the estimator keeps a reference to X, as
            # scikit-learn's neighbour estimators do.
            self._keep_samples(data)
            idx, dist = _core.knn_u8(data, k, block)
            knn = graph_from_neighbours(
                idx,
                dist,
                self.disconnected,
                lambda labels: _core.closest_pairs_between_components(
                    self._training_frame()[0], labels, block
                ),
            )
        else:
            frame = _centre_varying(data)
            self._keep_samples(None, frame)
            knn = knn_graph(frame[0], k, self.disconnected, block)
        self.graph_ = knn.graph
        self.knn_indices_ = knn.indices
        self.knn_distances_ = knn.distances
        self.n_connected_components_ = knn.n_components
        self.bridges_ = knn.bridges
        self.n_features_in_ = data.shape[1]
        self.sample_shape_ = sample_shape
        return knn, n

    def _keep_samples(self, samples: NDArray[np.uint8] | None, frame: _Frame | None = None) -> None:
        """What new samples are searched against: uint8 training samples by reference (their
        float frame built when first asked for), or the float frame itself; neither after a
        fit on a graph."""
        self._fit_samples = samples
        if frame is None:
            self.__dict__.pop("_frame", None)
        else:
            self._frame = frame

    def _training_frame(self) -> _Frame:
        """The training samples centred, without their constant columns, the mean of all
        columns and the kept columns' indices (:func:`_centre_varying`), built once."""
        if "_frame" not in self.__dict__:
            samples = getattr(self, "_fit_samples", None)
            if samples is None:
                raise NotFittedError(
                    f"this {type(self).__name__} was fitted on a graph, without its samples: "
                    "there is nothing to search new samples against; use fit(X)"
                )
            self._frame = _centre_varying(samples)
        return self._frame

    def _check_fitted(self) -> None:
        if not hasattr(self, "embedding_"):
            raise NotFittedError(
                f"this {type(self).__name__} instance is not fitted yet; call fit before using it"
            )

    def fit_transform(self, X: ArrayLike, y: object = None) -> NDArray[np.float64]:
        """Fit and return ``embedding_``."""
        return self.fit(X).embedding_

    def _validate(self, X: ArrayLike, *, reset: bool) -> tuple[NDArray, tuple[int, ...]]:
        """Samples as a C-contiguous numeric (n, D) array, and the shape of one sample.

        Image stacks are flattened first; scikit-learn's ``validate_data`` then gives the
        messages (and feature-count bookkeeping) that its users and its estimator checks
        expect, re-raised as :class:`~vcs.errors.InputError`.
        """
        sample_shape: tuple[int, ...] = ()
        if not sp.issparse(X):
            X = np.asarray(X)
            if X.ndim == 1:
                raise InputError(
                    f"X must be 2-D (n_samples, n_features) or an image stack (n, H, W[, C]), "
                    f"got shape {X.shape}. Reshape your data with X.reshape(-1, 1) for one "
                    "feature or X.reshape(1, -1) for one sample."
                )
            sample_shape = tuple(int(v) for v in X.shape[1:])
            if X.ndim > 2:
                X, _ = flatten_samples(X, "X")
        try:
            # dtype="numeric" keeps uint8 images as they are: the core reads them directly.
            data = validate_data(self, X, reset=reset, dtype="numeric", order="C")
        except (TypeError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            kind = InputTypeError if isinstance(exc, TypeError) else InputError
            raise kind(str(exc)) from exc
        return data, sample_shape

    def _as_new_samples(self, X: ArrayLike) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """New samples in the training frame: centred varying columns, and the squared
        distance each has on the columns that never varied in training (the same to every
        training sample, so it changes distances but not which neighbours are nearest)."""
        data, _ = self._validate(X, reset=False)
        # The same arithmetic as the core's centring (float64, then float32), so that a
        # training sample queried again lands exactly on itself.
        _, mean, columns = self._training_frame()
        centred = (data.astype(np.float64) - mean).astype(np.float32)
        if columns is None:
            return centred, np.zeros(len(centred))
        varying = np.ascontiguousarray(centred[:, columns])
        rest = np.einsum("ij,ij->i", centred, centred, dtype=np.float64)
        rest -= np.einsum("ij,ij->i", varying, varying, dtype=np.float64)
        return varying, np.maximum(rest, 0.0)

    def kneighbors(
        self, X: ArrayLike, n_neighbors: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Nearest training samples of new samples: ``(distances, indices)``, nearest first,
        in the order of scikit-learn's ``kneighbors``."""
        self._check_fitted()
        k = self.n_neighbors if n_neighbors is None else n_neighbors
        training = self._training_frame()[0]
        queries, constant_sq = self._as_new_samples(X)
        idx, dist = _core.knn_query(queries, training, int(k), int(self.block_size))
        if constant_sq.any():
            dist = np.sqrt(dist**2 + constant_sq[:, None])
        return dist, idx


class Isomap(GraphEmbedding):
    """Isomap embedding of images or vectors, computed by the Rust core.

    Equal to :class:`sklearn.manifold.Isomap` on the same data and neighbourhood graph (up to
    the sign of each axis; with the default ``geodesics="edges"``), and additionally reports
    the residual variance of every target dimension ``d = 1..n_components`` from the one
    eigendecomposition.

    Parameters
    ----------
    n_neighbors : int, default=10
        Neighbours per sample in the k-NN graph (paper, algorithm 1, step 1).
    n_components : int, default=2
        Dimension of the embedding, and the largest dimension of the residual-variance curve.
    geodesics : {"edges", "triangles"}, default="edges"
        How geodesics travel on the graph (:meth:`NeighbourhoodGraph.shortest_paths`):
        ``"edges"`` is scikit-learn's Dijkstra; ``"triangles"`` also crosses the graph's
        triangles (fast marching), which removes most of the zigzag error of edge paths and
        gives a smoother embedding, at about seven times the geodesic cost. :meth:`transform`
        still reaches new samples along the edges to their nearest training samples, so a
        training sample passed to it lands next to its ``embedding_`` row, not exactly on it.
    disconnected : {"raise", "connect"}, default="raise"
        What to do when the k-NN graph falls apart. ``"raise"`` raises
        :class:`~vcs.errors.DisconnectedGraphError` with the component sizes (a broken
        sighting set usually means too few sightings or too few neighbours, which a user
        should know); ``"connect"`` joins the components by their closest pairs of samples,
        as scikit-learn's Isomap does since 1.0, but only by the shortest bridges that
        connect them all (a spanning tree over the components): joining every pair, as
        scikit-learn does, bridges pieces far apart on the manifold, and geodesics cut
        across. The two agree for two components.
    block_size : int, default=384
        Rows per Gram block of the k-NN search; memory per thread is ``block_size**2``
        floats.
    random_state : int, default=0
        Seed of the eigensolver's start block (results are deterministic for a seed).

    Attributes
    ----------
    embedding_ : ndarray of shape (n_samples, n_components)
        The VCS coordinates v of the training samples.
    residual_variance_ : ndarray of shape (n_components,)
        ``1 - R^2`` between geodesic and embedding distances for ``d = 1..n_components``.
    eigenvalues_ : ndarray of shape (n_components,)
        Top eigenvalues of the double-centred kernel, descending.
    eigenvectors_ : ndarray of shape (n_samples, n_components)
        The matching unit eigenvectors.
    dist_matrix_ : ndarray of shape (n_samples, n_samples)
        Geodesic distances on the neighbourhood graph.
    graph_ : NeighbourhoodGraph
        The symmetric k-NN graph, bridges included.
    knn_indices_ : ndarray of shape (n_samples, n_neighbors)
        Each sample's nearest neighbours (itself excluded), nearest first.
    knn_distances_ : ndarray of shape (n_samples, n_neighbors)
        Their euclidean distances.
    n_connected_components_ : int
        Components of the k-NN graph before any bridging.
    bridges_ : ndarray of shape (n_bridges, 3)
        ``(i, j, distance)`` edges added to connect the graph (empty unless
        ``disconnected="connect"`` had to act).
    n_features_in_ : int
        Features per sample (pixels times channels for images).
    sample_shape_ : tuple of int
        Shape of one training sample, e.g. ``(64, 64, 3)`` for images.

    Notes
    -----
    With ``G`` the geodesic distance matrix, ``B = -1/2 J G∘G J`` with ``J = I - 11^T/n``, and
    ``(lambda_i, u_i)`` its top eigenpairs, the embedding is ``u_i sqrt(lambda_i)``
    (Tenenbaum, de Silva and Langford, 2000). The residual variance at dimension ``d`` is
    ``1 - r^2`` with ``r`` the correlation over all pairs between ``G`` and the euclidean
    distances of the first ``d`` coordinates. The paper estimates the robot's degrees of
    freedom from this curve (algorithm 1, step 2); see :func:`vcs.estimate_dof` for a
    more robust estimate.

    8-bit images (``uint8``, as cameras give them) are searched in exact integer arithmetic
    on CPUs with AVX-512 VNNI; other dtypes in float32 with exact re-ranking. For ``uint8``
    input the fitted estimator keeps a reference to ``X`` (as scikit-learn's neighbour
    estimators do) instead of a float copy: change ``X`` in place after ``fit`` and
    ``transform`` sees the change.
    """

    def __init__(
        self,
        *,
        n_neighbors: int = 10,
        n_components: int = 2,
        geodesics: Geodesics = "edges",
        disconnected: Literal["raise", "connect"] = "raise",
        block_size: int = 384,
        random_state: int = 0,
    ) -> None:
        self.n_neighbors = n_neighbors
        self.n_components = n_components
        self.geodesics = geodesics
        self.disconnected = disconnected
        self.block_size = block_size
        self.random_state = random_state

    def _check_params(self) -> None:
        self._check_positive_ints("n_neighbors", "n_components", "block_size")
        check_choice("geodesics", self.geodesics, ("edges", "triangles"))

    def fit(self, X: ArrayLike, y: object = None) -> Isomap:
        """Compute the embedding of ``X``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features) or (n_samples, H, W[, C])
            Sightings (images of any real or uint8 dtype) or vectors.
        y : ignored

        Returns
        -------
        self : Isomap

        Raises
        ------
        InputError
            Bad shape/dtype, NaN or inf, fewer than ``n_neighbors + 1`` samples, or
            ``n_components`` larger than the number of samples.
        DisconnectedGraphError
            The k-NN graph is disconnected and ``disconnected="raise"``.
        """
        self._check_params()
        m = int(self.n_components)
        knn, n = self._fit_graph(X)
        if m > n:
            raise InputError(f"n_components = {m} exceeds n_samples = {n}")
        graph = knn.graph
        geodesic = graph.shortest_paths(paths=self.geodesics)
        emb, evals, evecs, col_means, grand_mean = _core.classical_mds(
            geodesic, m, int(self.random_state)
        )
        self.residual_variance_ = _core.residual_variance(geodesic, emb)
        self.embedding_ = emb
        self.eigenvalues_ = evals
        self.eigenvectors_ = evecs
        self.dist_matrix_ = geodesic
        self._kernel_col_means = col_means
        self._kernel_grand_mean = grand_mean
        return self

    def geodesics_to(self, X: ArrayLike) -> NDArray[np.float64]:
        """Geodesic distances from new samples to every training sample, through their
        ``n_neighbors`` nearest training samples; shape (n_new, n_samples)."""
        dist, idx = self.kneighbors(X)
        out = np.empty((dist.shape[0], self.dist_matrix_.shape[0]))
        for s in range(0, dist.shape[0], _TRANSFORM_CHUNK):
            d, i = dist[s : s + _TRANSFORM_CHUNK], idx[s : s + _TRANSFORM_CHUNK]
            out[s : s + len(d)] = np.min(self.dist_matrix_[i] + d[:, :, None], axis=1)
        return out

    def transform(self, X: ArrayLike) -> NDArray[np.float64]:
        """Place new samples in the embedding without refitting (out-of-sample extension).

        Geodesics of a new sample run through its nearest training samples; the kernel row
        ``-1/2 G^2`` is centred with the training statistics and projected on the
        eigenvectors, as scikit-learn's ``Isomap.transform`` does.

        Parameters
        ----------
        X : array-like of shape (n_new, n_features) or (n_new, H, W[, C])

        Returns
        -------
        ndarray of shape (n_new, n_components)
        """
        g = self.geodesics_to(X)
        kernel = -0.5 * g**2
        kernel -= self._kernel_col_means[None, :]
        # KernelCenterer.transform computes K - colmeans - rowmean(K) + grand. After the
        # line above the row mean is already rowmean(K) - grand, so subtracting it completes
        # the centring.
        kernel -= kernel.mean(axis=1, keepdims=True)
        positive = self.eigenvalues_ > 0
        scaled = np.zeros_like(self.eigenvectors_)
        scaled[:, positive] = self.eigenvectors_[:, positive] / np.sqrt(self.eigenvalues_[positive])
        return kernel @ scaled

    def reconstruction_error(self) -> float:
        """scikit-learn's Isomap reconstruction error,
        ``sqrt(|B|_F^2 - sum(lambda^2)) / n``, with ``B`` the double-centred kernel."""
        self._check_fitted()
        g = self.dist_matrix_
        n = g.shape[0]
        c, gm = self._kernel_col_means, self._kernel_grand_mean
        total = 0.0
        for s in range(0, n, _TRANSFORM_CHUNK):
            b = -0.5 * g[s : s + _TRANSFORM_CHUNK] ** 2 - c[s : s + _TRANSFORM_CHUNK, None] - c + gm
            total += float(np.sum(b * b))
        return float(np.sqrt(max(total - float(np.sum(self.eigenvalues_**2)), 0.0)) / n)
