"""The Visual Configuration Space: Isomap on the k-NN graph of sightings (paper, algorithm 1,
steps 1-3).

:class:`Isomap` is a scikit-learn estimator whose heavy steps run in the Rust core: exact k-NN
through the Gram matrix, Dijkstra from every node, the double-centred eigenproblem, and the
residual-variance curve for every target dimension from one decomposition.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import validate_data

from vcs import _core
from vcs._progress import stage_bar
from vcs._validation import check_choice, check_seed, flatten_samples
from vcs.errors import DisconnectedGraphError, InputError, InputTypeError, NotFittedError
from vcs.space.graph import (
    Frame,
    Geodesics,
    KnnGraph,
    NeighbourhoodGraph,
    centre_varying,
    graph_from_neighbours,
    knn_graph,
)

__all__ = ["GraphEmbedding", "Isomap"]

# Rows of new samples whose geodesics are assembled at once in ``transform``: bounds the
# temporary (rows x k x n_fit) array to a few hundred MB.
_TRANSFORM_CHUNK = 256

#: What an embedding does after its graph, as its progress bar names it.
_STAGES = ("geodesics", "double-centred eigendecomposition", "residual variance")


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
            idx, dist = _core.knn(data, k, block)
            knn = graph_from_neighbours(
                idx,
                dist,
                self.disconnected,
                lambda labels: _core.closest_pairs_between_components(
                    self._training_frame()[0], labels, block
                ),
            )
        else:
            frame = centre_varying(data)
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

    def _keep_samples(self, samples: NDArray[np.uint8] | None, frame: Frame | None = None) -> None:
        """What new samples are searched against: uint8 training samples by reference (their
        float frame built when first asked for), or the float frame itself; neither after a
        fit on a graph."""
        self._fit_samples = samples
        if frame is None:
            self.__dict__.pop("_frame", None)
        else:
            self._frame = frame

    def _training_frame(self) -> Frame:
        """The training samples centred, without their constant columns, the mean of all
        columns and the kept columns' indices (:func:`centre_varying`), built once."""
        if "_frame" not in self.__dict__:
            samples = getattr(self, "_fit_samples", None)
            if samples is None:
                raise NotFittedError(
                    f"this {type(self).__name__} was fitted on a graph, without its samples: "
                    "there is nothing to search new samples against; use fit(X)"
                )
            self._frame = centre_varying(samples)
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
        gives a smoother embedding, at about three times the geodesic cost. :meth:`transform`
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
        check_seed("random_state", self.random_state)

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
        knn, _ = self._fit_graph(X)
        return self._embed(knn.graph)

    def fit_graph(self, graph: NeighbourhoodGraph, *, progress: bool = False) -> Isomap:
        """The embedding of a neighbourhood graph built elsewhere: :func:`vcs.discover`
        builds the sightings' graph once, for the DOF estimate, this embedding and visual
        querying.

        Sets the same attributes as :meth:`fit` except those of the training samples, so
        :meth:`transform` and :meth:`kneighbors` are unavailable (they raise
        :class:`~vcs.errors.NotFittedError`). ``progress`` shows the geodesic search on a
        bar (on a terminal only).

        Raises
        ------
        InputError
            Not a :class:`NeighbourhoodGraph`, or fewer nodes than ``n_components``.
        DisconnectedGraphError
            The graph has several connected components.
        """
        self._check_params()
        if not isinstance(graph, NeighbourhoodGraph):
            raise InputError(f"graph must be a NeighbourhoodGraph, got {type(graph).__name__}")
        labels = graph.components()
        if labels.max() > 0:
            sizes = sorted(np.bincount(labels).tolist(), reverse=True)
            raise DisconnectedGraphError(
                f"the graph has {len(sizes)} connected components of sizes {sizes[:10]}",
                sizes,
            )
        self._keep_samples(None)
        self.graph_ = graph
        return self._embed(graph, progress=progress)

    def _embed(self, graph: NeighbourhoodGraph, *, progress: bool = False) -> Isomap:
        m, n = int(self.n_components), graph.n_nodes
        if m > n:
            raise InputError(f"n_components = {m} exceeds n_samples = {n}")
        # At N = 16000 the geodesics take most of a minute, and each later stage seconds.
        with stage_bar(_STAGES, desc="Isomap", enabled=progress) as stage:
            stage("geodesics")
            geodesic = graph.shortest_paths(paths=self.geodesics, progress=progress)
            stage("double-centred eigendecomposition")
            emb, evals, evecs, col_means, grand_mean = _core.classical_mds(
                geodesic, m, int(self.random_state)
            )
            stage("residual variance")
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
