"""Landmark Isomap: the VCS from the geodesics of a few landmark sightings (de Silva and
Tenenbaum, 2003).

Exact Isomap (:class:`vcs.Isomap`) needs the geodesics between every pair of sightings: N
Dijkstra runs, an ``N x N`` matrix and its eigendecomposition. Landmark Isomap runs Dijkstra
from ``L << N`` landmarks only, embeds the landmarks by classical MDS on their ``L x L``
geodesics, and places every other sample by distance-based triangulation from its geodesics
to the landmarks: ``O(L N log N)`` time and ``O(L N)`` memory instead of ``O(N^2 log N)`` and
``O(N^2)``. With ``L = N`` it is exact Isomap.

References
----------
V. de Silva and J. B. Tenenbaum, "Global versus local methods in nonlinear dimensionality
reduction", NIPS 15 (2003); "Sparse multidimensional scaling using landmark points",
Stanford technical report (2004).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._validation import check_seed
from vcs.errors import DisconnectedGraphError, InputError
from vcs.space.graph import NeighbourhoodGraph
from vcs.space.isomap import GraphEmbedding

__all__ = ["LandmarkIsomap"]

# Bootstrap replicates of the residual-variance standard error; 200 puts the standard error's
# own relative error near 1 / sqrt(2 * 200) = 5%, enough to judge an estimate by.
_N_BOOTSTRAP = 200

# Samples triangulated at once: bounds the (n_landmarks, chunk, n_neighbors) temporary of
# ``transform`` and the (n_landmarks, chunk) one of ``fit`` to a few tens of MB.
_CHUNK = 1024


def _maxmin_landmarks(
    graph: NeighbourhoodGraph, n_landmarks: int, start: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Farthest-point (MaxMin) landmarks in geodesic distance, one Dijkstra run each.

    Each new landmark is the node farthest from all landmarks chosen so far, the greedy
    2-approximation of the smallest covering radius (de Silva and Tenenbaum's MaxMin).

    Parameters
    ----------
    graph : NeighbourhoodGraph
        A connected graph.
    n_landmarks : int
        Landmarks to choose, at most ``graph.n_nodes``.
    start : int
        The first landmark.

    Returns
    -------
    landmarks : ndarray of shape (n_landmarks,)
        Node indices in the order chosen.
    geodesics : ndarray of shape (n_landmarks, n_nodes)
        Row ``i`` holds the geodesics from ``landmarks[i]``: the Dijkstra run that chose the
        next landmark is the row kept, so the selection costs nothing beyond the rows.
    """
    n = graph.n_nodes
    landmarks = np.empty(n_landmarks, dtype=np.int64)
    geodesics = np.empty((n_landmarks, n))
    nearest = np.full(n, np.inf)
    node = int(start)
    for i in range(n_landmarks):
        landmarks[i] = node
        geodesics[i] = graph.shortest_paths(np.array([node], dtype=np.int64))[0]
        np.minimum(nearest, geodesics[i], out=nearest)
        # A chosen node can never be chosen again, even where duplicate samples tie with it
        # at distance 0 once every distinct sample is covered; minimum keeps the -1.
        nearest[node] = -1.0
        node = int(np.argmax(nearest))
    return landmarks, geodesics


def _pair_statistics(
    geodesic: NDArray[np.float64],
    embedded: NDArray[np.float64],
    groups: NDArray[np.int64],
    n_groups: int,
) -> NDArray[np.float64]:
    """Per-group sums, shape (n_groups, 3 + 3 m), from which the correlation over any union
    of groups follows: count, sum x, sum x^2, then sum y_d, sum y_d^2 and sum x y_d for
    every d.

    Both variables are centred on their overall means first, so that the sums of squares do
    not cancel catastrophically when the correlation is close to 1 (the interesting case).
    """
    x = (geodesic - geodesic.mean())[:, None]
    y = embedded - embedded.mean(axis=0)
    terms = np.hstack([np.ones_like(x), x, x * x, y, y * y, x * y])
    sums = np.zeros((n_groups, terms.shape[1]))
    np.add.at(sums, groups, terms)
    return sums


def _residual_from_sums(sums: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """``1 - r^2`` for every d from summed :func:`_pair_statistics`, shape (..., m)."""
    cnt, sx, sxx = sums[..., 0:1], sums[..., 1:2], sums[..., 2:3]
    sy, syy, sxy = sums[..., 3 : 3 + m], sums[..., 3 + m : 3 + 2 * m], sums[..., 3 + 2 * m :]
    cov = cnt * sxy - sx * sy
    var = (cnt * sxx - sx * sx) * (cnt * syy - sy * sy)
    with np.errstate(divide="ignore", invalid="ignore"):
        # No variance in one variable (all pairs at one distance): r is undefined, and NaN
        # says so rather than a number that looks like a fit.
        return np.where(var > 0.0, 1.0 - cov * cov / var, np.nan)


def _residual_variance_sample(
    geodesics: NDArray[np.float64],
    landmarks: NDArray[np.int64],
    embedding: NDArray[np.float64],
    n_pairs: int,
    rng: np.random.Generator,
    n_bootstrap: int = _N_BOOTSTRAP,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Isomap's residual variance, estimated on random (landmark, sample) pairs.

    Parameters
    ----------
    geodesics : ndarray of shape (n_landmarks, n_samples)
        Exact geodesics from each landmark to every sample.
    landmarks : ndarray of shape (n_landmarks,)
        Node index of each landmark.
    embedding : ndarray of shape (n_samples, n_components)
    n_pairs : int
        Pairs drawn, with replacement, uniformly among the ``n_landmarks * (n_samples - 1)``
        pairs of a landmark and another sample.
    rng : numpy.random.Generator
    n_bootstrap : int
        Bootstrap replicates of the standard error.

    Returns
    -------
    residual_variance : ndarray of shape (n_components,)
        ``1 - r^2`` between geodesic and embedding distance over the pairs, for the first
        ``d = 1..n_components`` coordinates.
    standard_error : ndarray of shape (n_components,)
        Its bootstrap standard error.

    Notes
    -----
    Only pairs with a landmark at one end have a known geodesic: the exact residual variance
    needs all ``N^2`` of them. The pairs of one landmark share its errors (a landmark in a
    badly embedded corner makes all its pairs poor), so the bootstrap resamples landmarks,
    each with all its drawn pairs (a cluster bootstrap), not single pairs; for random
    landmarks this also covers which landmarks were drawn. It covers sampling only: the
    estimate is that of the landmark embedding, which differs from exact Isomap's by the
    triangulation error. With ``n_landmarks = n_samples`` the pairs are a uniform sample of
    all pairs and the estimate is unbiased for exact Isomap's residual variance (the cluster
    bootstrap is then somewhat conservative: measured 0.7 to 1.0 times the spread over
    redrawn pairs). Random landmarks keep the pairs uniform; MaxMin landmarks spread evenly
    over the manifold rather than with the sample density, so with fewer of them the pairs
    weigh sparse regions more than the all-pairs average does (measured on a swiss roll with
    200 of 2000: 1 to 2 standard errors above the exact value).
    """
    n_land, n = geodesics.shape
    m = embedding.shape[1]
    slot = rng.integers(n_land, size=n_pairs)
    # The other end is any sample but the landmark itself (the all-pairs average has no
    # zero-length self-pairs either): draw among n - 1 and skip over the landmark.
    other = rng.integers(n - 1, size=n_pairs)
    other += other >= landmarks[slot]
    g = geodesics[slot, other]
    diff = embedding[landmarks[slot]] - embedding[other]
    embedded = np.sqrt(np.cumsum(diff * diff, axis=1))
    sums = _pair_statistics(g, embedded, slot, n_land)
    estimate = _residual_from_sums(sums.sum(axis=0), m)
    weights = rng.multinomial(n_land, np.full(n_land, 1.0 / n_land), size=n_bootstrap)
    replicates = _residual_from_sums(weights.astype(np.float64) @ sums, m)
    return estimate, np.std(replicates, axis=0, ddof=1)


class LandmarkIsomap(GraphEmbedding):
    """Landmark Isomap embedding of images or vectors (de Silva and Tenenbaum, 2003).

    The approximation of :class:`vcs.Isomap` for large sighting sets: geodesics are computed
    from ``n_landmarks`` landmarks only, the landmarks are embedded by classical MDS, and
    every sample is placed by triangulation from its geodesics to them. With ``n_landmarks =
    n_samples`` the embedding equals :class:`vcs.Isomap`'s up to the sign of each axis.

    Parameters
    ----------
    n_neighbors : int, default=10
        Neighbours per sample in the k-NN graph (paper, algorithm 1, step 1).
    n_components : int, default=2
        Dimension of the embedding, and the largest dimension of the residual-variance curve.
    n_landmarks : int, default=500
        Landmarks, from ``n_components + 1`` (the fewest that span ``n_components``
        dimensions) to ``n_samples``.
    landmark_selection : {"maxmin", "random"}, default="maxmin"
        ``"maxmin"`` starts from a random sample and adds, one at a time, the sample
        geodesically farthest from all landmarks so far: it covers the manifold evenly,
        boundary included, which keeps the triangulation an interpolation. ``"random"``
        draws them uniformly.
    random_state : int, default=0
        Seed of the first MaxMin landmark or of the random landmarks, of the residual-variance
        pairs and bootstrap, and of the eigensolver's start block.
    disconnected : {"raise", "connect"}, default="raise"
        What to do when the k-NN graph falls apart, as in :class:`vcs.Isomap`.
    n_pairs : int, default=20000
        (Landmark, sample) pairs on which the residual variance is estimated.
    block_size : int, default=384
        Rows per Gram block of the k-NN search, as in :class:`vcs.Isomap`.

    Attributes
    ----------
    embedding_ : ndarray of shape (n_samples, n_components)
        The VCS coordinates of the training samples.
    landmarks_ : ndarray of shape (n_landmarks,)
        Sample index of each landmark: in the order chosen for MaxMin, ascending for random.
    landmark_geodesics_ : ndarray of shape (n_landmarks, n_samples)
        Geodesic distances from each landmark to every sample.
    eigenvalues_ : ndarray of shape (n_components,)
        Top eigenvalues of the double-centred landmark kernel, descending. They grow with the
        number of landmarks: roughly ``n_landmarks / n_samples`` times exact Isomap's.
    landmark_eigenvectors_ : ndarray of shape (n_landmarks, n_components)
        The matching unit eigenvectors.
    coverage_radius_ : float
        Largest geodesic from a sample to its nearest landmark (0 when every sample is one).
    residual_variance_ : ndarray of shape (n_components,)
        Estimated ``1 - R^2`` between geodesic and embedding distances for
        ``d = 1..n_components``, on ``n_pairs`` random pairs of a landmark and a sample.
    residual_variance_std_ : ndarray of shape (n_components,)
        Standard error of ``residual_variance_`` (cluster bootstrap over landmarks).
    graph_ : NeighbourhoodGraph
        The symmetric k-NN graph, bridges included.
    knn_indices_, knn_distances_ : ndarray of shape (n_samples, n_neighbors)
        Each sample's nearest neighbours (itself excluded) and their distances.
    n_connected_components_ : int
        Components of the k-NN graph before any bridging.
    bridges_ : ndarray of shape (n_bridges, 3)
        ``(i, j, distance)`` edges added to connect the graph.
    n_features_in_ : int
        Features per sample (pixels times channels for images).
    sample_shape_ : tuple of int
        Shape of one training sample.

    Notes
    -----
    With ``D`` the landmark geodesics and ``Delta = D∘D`` squared, classical MDS of the
    ``L x L`` block ``Delta_L`` gives eigenpairs ``(lambda_i, v_i)`` of
    ``-1/2 J Delta_L J``. A sample with squared landmark geodesics ``delta_x`` is placed at

    ``y_x = -1/2 L_k^# (delta_x - delta_mu)``,

    where ``L_k^#`` has rows ``v_i^T / sqrt(lambda_i)`` (the pseudo-inverse of the landmark
    embedding ``L_k``, rows ``sqrt(lambda_i) v_i^T``) and ``delta_mu`` is the mean column of
    ``Delta_L``. It puts each landmark back at its MDS coordinates, and a sample whose
    distances to the landmarks are those of a point of their euclidean embedding at that
    point (projected on the top ``n_components`` axes where the embedding has more); the
    embedding is centred on the landmarks' mean. Fit and :meth:`transform` share this
    formula, so a training sample passed to ``transform`` lands on its own ``embedding_`` row.
    """

    def __init__(
        self,
        *,
        n_neighbors: int = 10,
        n_components: int = 2,
        n_landmarks: int = 500,
        landmark_selection: Literal["maxmin", "random"] = "maxmin",
        random_state: int = 0,
        disconnected: Literal["raise", "connect"] = "raise",
        n_pairs: int = 20000,
        block_size: int = 384,
    ) -> None:
        self.n_neighbors = n_neighbors
        self.n_components = n_components
        self.n_landmarks = n_landmarks
        self.landmark_selection = landmark_selection
        self.random_state = random_state
        self.disconnected = disconnected
        self.n_pairs = n_pairs
        self.block_size = block_size

    def _check_params(self) -> None:
        self._check_positive_ints(
            "n_neighbors", "n_components", "n_landmarks", "n_pairs", "block_size"
        )
        check_seed("random_state", self.random_state)
        if self.landmark_selection not in ("maxmin", "random"):
            raise InputError(
                f"landmark_selection must be 'maxmin' or 'random', got {self.landmark_selection!r}"
            )
        if self.n_landmarks < self.n_components + 1:
            # n_components + 1 points in general position span n_components dimensions; with
            # fewer, the landmark kernel has rank < n_components and the triangulation cannot
            # determine the remaining coordinates.
            raise InputError(
                f"n_landmarks = {self.n_landmarks} is too few for n_components = "
                f"{self.n_components}: it must be at least n_components + 1 = "
                f"{self.n_components + 1}"
            )

    def fit(self, X: ArrayLike, y: object = None) -> LandmarkIsomap:
        """Compute the landmark embedding of ``X``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features) or (n_samples, H, W[, C])
            Sightings (images of any real or uint8 dtype) or vectors.
        y : ignored

        Returns
        -------
        self : LandmarkIsomap

        Raises
        ------
        InputError
            Bad parameters, shape or dtype, NaN or inf, fewer than ``n_neighbors + 1``
            samples, or ``n_landmarks`` larger than the number of samples.
        DisconnectedGraphError
            The k-NN graph is disconnected and ``disconnected="raise"``.
        """
        self._check_params()
        n_land = int(self.n_landmarks)
        knn, n = self._fit_graph(X)
        if n_land > n:
            raise InputError(
                f"n_landmarks = {n_land} exceeds n_samples = {n}; pass at most n_samples "
                "landmarks (n_landmarks = n_samples is exact Isomap)"
            )
        return self._embed(knn.graph)

    def fit_graph(self, graph: NeighbourhoodGraph) -> LandmarkIsomap:
        """The landmark embedding of a neighbourhood graph built elsewhere: the approximate
        k-NN graph of sightings that live on disk
        (:func:`~vcs.space.approx_knn.approximate_knn_graph` over a
        :class:`vcs.io.SightingStore`), or a distributed one.

        Sets the same attributes as :meth:`fit` except those of the training samples, so
        :meth:`transform` and :meth:`kneighbors` are unavailable (they raise
        :class:`~vcs.errors.NotFittedError`).
        """
        self._check_params()
        if not isinstance(graph, NeighbourhoodGraph):
            raise InputError(f"graph must be a NeighbourhoodGraph, got {type(graph).__name__}")
        if int(self.n_landmarks) > graph.n_nodes:
            raise InputError(
                f"n_landmarks = {self.n_landmarks} exceeds the graph's {graph.n_nodes} nodes"
            )
        # A refit on a graph forgets the samples of an earlier fit(X).
        self._keep_samples(None)
        labels = graph.components()
        if labels.max() > 0:
            sizes = sorted(np.bincount(labels).tolist(), reverse=True)
            raise DisconnectedGraphError(
                f"the graph has {len(sizes)} connected components of sizes {sizes[:10]}",
                sizes,
            )
        self.graph_ = graph
        return self._embed(graph)

    def _embed(self, graph: NeighbourhoodGraph) -> LandmarkIsomap:
        m, n_land, n = int(self.n_components), int(self.n_landmarks), graph.n_nodes
        rng = np.random.default_rng(int(self.random_state))
        if self.landmark_selection == "maxmin":
            landmarks, geodesics = _maxmin_landmarks(graph, n_land, int(rng.integers(n)))
        else:
            landmarks = np.sort(rng.choice(n, size=n_land, replace=False)).astype(np.int64)
            geodesics = graph.shortest_paths(landmarks)
        coverage = float(max(geodesics.min(axis=0).max(), 0.0))

        # Dijkstra from a to b and from b to a add the same edges in opposite orders, which
        # can differ in the last bit; MDS wants the symmetric matrix.
        block = geodesics[:, landmarks]
        block = np.ascontiguousarray(0.5 * (block + block.T))
        _, evals, evecs, _, _ = _core.classical_mds(block, m, int(self.random_state))
        positive = evals > 0
        # Eigenvalues <= 0 (geodesics are not exactly euclidean, or the landmarks span fewer
        # dimensions) get zero rows, the pseudo-inverse's convention, as Isomap.transform.
        pinv = np.zeros((m, n_land))
        pinv[positive] = evecs[:, positive].T / np.sqrt(evals[positive])[:, None]
        self._pinv = pinv
        self._landmark_sq_mean = np.mean(block * block, axis=1)

        embedding = np.empty((n, m))
        for s in range(0, n, _CHUNK):
            embedding[s : s + _CHUNK] = self._triangulate(geodesics[:, s : s + _CHUNK])
        rv, rv_std = _residual_variance_sample(
            geodesics, landmarks, embedding, int(self.n_pairs), rng
        )

        self.embedding_ = embedding
        self.landmarks_ = landmarks
        self.landmark_geodesics_ = geodesics
        self.eigenvalues_ = evals
        self.landmark_eigenvectors_ = evecs
        self.coverage_radius_ = coverage
        self.residual_variance_ = rv
        self.residual_variance_std_ = rv_std
        return self

    def _triangulate(self, geodesics: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance-based triangulation of samples from their landmark geodesics
        ``(n_landmarks, n)``: ``y = -1/2 L_k^# (delta - delta_mu)``, shape (n, n_components)."""
        delta = geodesics * geodesics - self._landmark_sq_mean[:, None]
        return -0.5 * (self._pinv @ delta).T

    def landmark_geodesics_to(self, X: ArrayLike) -> NDArray[np.float64]:
        """Geodesic distances from new samples to every landmark, through their
        ``n_neighbors`` nearest training samples; shape (n_landmarks, n_new).

        A new sample ``x`` joins the graph by edges to its nearest training samples ``j``,
        so its geodesic to landmark ``l`` is ``min_j (|x - x_j| + D[l, j])``.
        """
        dist, idx = self.kneighbors(X)
        d = self.landmark_geodesics_
        out = np.empty((d.shape[0], dist.shape[0]))
        for s in range(0, dist.shape[0], _CHUNK):
            di, ii = dist[s : s + _CHUNK], idx[s : s + _CHUNK]
            through = d[:, ii.ravel()].reshape(d.shape[0], *ii.shape) + di[None]
            out[:, s : s + len(di)] = through.min(axis=2)
        return out

    def transform(self, X: ArrayLike) -> NDArray[np.float64]:
        """Place new samples in the embedding by triangulation from the landmarks.

        Parameters
        ----------
        X : array-like of shape (n_new, n_features) or (n_new, H, W[, C])

        Returns
        -------
        ndarray of shape (n_new, n_components)

        Raises
        ------
        NotFittedError
            Before ``fit``.
        InputError
            Bad shape, dtype or feature count, NaN or inf.

        Notes
        -----
        A training sample ``x_i`` lands on its own ``embedding_`` row, to rounding. It is its
        own nearest neighbour at distance 0 (the k-NN search re-ranks its candidates in exact
        arithmetic, and the query is centred with the same float64-then-float32 arithmetic
        as the training data), so ``D[l, i]`` is one of the candidates of the minimum. Every
        other candidate ``j`` is one of its k-NN graph neighbours, whose edge weight is the
        same ``|x_i - x_j|`` from the same kernel, and ``D[l, i] <= |x_i - x_j| + D[l, j]``
        is the triangle inequality that Dijkstra's distances satisfy: the minimum is
        ``D[l, i]``, the very column that fit triangulated, and the triangulation is the same
        function. Exact duplicates of ``x_i`` tie with it at distance 0; while a sample has
        fewer than ``n_neighbors`` of them, they are all its graph neighbours by zero-weight
        edges, so their geodesics, and therefore their embeddings, equal its own.
        """
        self._check_fitted()
        return self._triangulate(self.landmark_geodesics_to(X))
