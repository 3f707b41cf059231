"""Visual querying, growing the sighting set, and the visual-distinguishability check.

Visual querying is algorithm 1, step 5 of the paper: a new image is written as an affine
combination of its ``k`` nearest sightings in image space, ``I ~ sum_j w_j I^(j)`` with
``sum_j w_j = 1``, and the same weights place it in the VCS, ``v = sum_j w_j v^(j)``; the
inverse sensorimotor map then gives ``q = f^-1(v)`` (done by :class:`vcs.IRepresentation`).
The weights are those of locally linear embedding (Roweis and Saul, 2000), with its Tikhonov
regularisation. How well the neighbours reconstruct the image is returned as a scale-free
residual, so that an image unlike any sighting is flagged rather than silently mapped.

The same weights let new sightings join the set without refitting the manifold (section V-A):
each new sighting gets the ``v`` of its weights and edges to its neighbours in the
neighbourhood graph.

The distinguishability check looks for the failure of the paper's note 1 (figure 3): pairs of
sightings that are neighbours in image space although their commands ``q`` are far apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._validation import check_images
from vcs.errors import InputError, NotFittedError
from vcs.sense.features import preprocess_images
from vcs.space.graph import Neighbours, exact_neighbours, rerank

__all__ = [
    "DEFAULT_REG",
    "LOCATE_TOLERANCE",
    "QueryBatch",
    "QueryResult",
    "VisualQuery",
    "reconstruction_weights",
]

DEFAULT_REG = 1e-3
#: A located pose is trusted when its command is stable within this share of each joint's
#: sighted range (:attr:`QueryResult.spread`): the project's fidelity target.
LOCATE_TOLERANCE = 0.02
# Queries whose neighbour differences are held in memory at once: bounds the (rows, k, D)
# float64 temporary to ~100 MB even for raw 64x64x3 features.
_CHUNK = 128
# The default threshold on the normalised residual: this many times the 99th percentile of
# the sightings' own leave-one-out residuals. Held-out images of the robot have residuals
# distributed like the leave-one-out ones (that is what leave-one-out is), so a factor on a
# high quantile leaves few of them flagged, while an image of something else reconstructs
# many times worse (an empty scene or noise: tens of times, see tests/test_query.py).
_THRESHOLD_FACTOR = 2.0
_THRESHOLD_QUANTILE = 0.99


# --------------------------------------------------------------------------------------------
# The LLE weights.


def reconstruction_weights(
    x: ArrayLike, neighbours: ArrayLike, reg: float = DEFAULT_REG
) -> NDArray[np.float64]:
    """Affine reconstruction weights of points from their neighbours (LLE, Roweis and Saul).

    Parameters
    ----------
    x : array-like of shape (n, D)
        The points.
    neighbours : array-like of shape (n, k, D)
        The ``k`` neighbours of each point.
    reg : float, default=1e-3
        Tikhonov regularisation, relative to the trace of each local Gram matrix.

    Returns
    -------
    ndarray of shape (n, k)
        Weights summing to one on every row.

    Notes
    -----
    With ``Z = [x_j - x]`` the ``k x D`` differences and ``C = Z Z^T`` their Gram matrix, the
    weights solve ``min_w w^T (C + lambda I) w`` subject to ``sum w = 1``, where
    ``w^T C w = |x - sum_j w_j x_j|^2`` on that constraint and ``lambda = reg * trace(C)``
    (``reg`` itself when the trace is 0). The solution is ``w = (C + lambda I)^-1 1``,
    normalised to sum to one. When ``k > D`` or the neighbours are affinely dependent ``C`` is
    singular; the regulariser picks the smallest-norm weights among the near-optimal ones.

    A point equal to one of its neighbours gets that neighbour alone (weight 1): that is the
    exact reconstruction and the limit of the regularised solution as ``lambda -> 0``.
    """
    X = np.asarray(x, dtype=np.float64)
    N = np.asarray(neighbours, dtype=np.float64)
    if X.ndim != 2 or N.ndim != 3 or N.shape[0] != X.shape[0] or N.shape[2] != X.shape[1]:
        raise InputError(f"x must be (n, D) and neighbours (n, k, D); got {X.shape}, {N.shape}")
    if not float(reg) > 0:
        raise InputError(f"reg must be > 0, got {reg!r}")
    n, k, _ = N.shape
    out = np.empty((n, k))
    eye = np.eye(k)
    for s in range(0, n, _CHUNK):
        Z = N[s : s + _CHUNK] - X[s : s + _CHUNK, None, :]
        C = np.einsum("nkd,njd->nkj", Z, Z)
        trace = np.trace(C, axis1=1, axis2=2)
        lam = np.where(trace > 0, float(reg) * trace, float(reg))
        w = np.linalg.solve(C + lam[:, None, None] * eye, np.ones((len(Z), k, 1)))[..., 0]
        w /= w.sum(axis=1, keepdims=True)
        exact = np.einsum("nkd,nkd->nk", Z, Z) == 0.0
        hit = exact.any(axis=1)
        if hit.any():
            w[hit] = 0.0
            w[hit, np.argmax(exact[hit], axis=1)] = 1.0
        out[s : s + len(Z)] = w
    return out


def _residual_norms(
    x: NDArray[np.float64], neighbours: NDArray[np.float64], w: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``|x - sum_j w_j x_j|`` for every row."""
    out = np.empty(len(x))
    for s in range(0, len(x), _CHUNK):
        rec = np.einsum("nk,nkd->nd", w[s : s + _CHUNK], neighbours[s : s + _CHUNK])
        out[s : s + len(rec)] = np.linalg.norm(x[s : s + _CHUNK] - rec, axis=1)
    return out


# --------------------------------------------------------------------------------------------
# Results.


@dataclass(frozen=True)
class QueryResult:
    """Where one image lies in the VCS, and how much to trust it.

    Attributes
    ----------
    v : ndarray of shape (dof,)
        VCS coordinates, ``sum_j w_j v^(j)``.
    q : ndarray of shape (n_joints,)
        Estimated motor command, ``f^-1(v)``.
    residual : float
        Reconstruction residual in units of the sightings' typical leave-one-out residual
        (see :class:`VisualQuery`): about 1 for an image like the sightings.
    known : bool
        ``residual <= threshold`` and every joint ``resolved``: False means the image is
        unlike any sighting, or locates a joint no better than ``tolerance`` of its range,
        and ``q`` should not be trusted (``resolved`` says which joints).
    neighbours : ndarray of shape (k,)
        Indices of the sightings used, nearest first.
    weights : ndarray of shape (k,)
        Their reconstruction weights (summing to one).
    q_local : ndarray of shape (n_joints,)
        The same weights applied to the neighbours' commands, ``sum_j w_j q^(j)``. It needs
        neither the VCS nor ``f^-1``, so it stays right where the embedding folds a joint
        away (the 3-link arm's last joint, measured in ``docs/paper-reproduction.md``); the
        planner starts from it.
    spread : ndarray of shape (n_joints,)
        How uncertain ``q`` is, per joint, in the joints' units: the jackknife standard
        error of the neighbours' commands (how much ``q_local`` moves when one neighbour is
        left out); with a picture model, the larger of its held-out error and how far
        another command lies whose expected picture fits as well.
    resolved : ndarray of bool, shape (n_joints,)
        ``spread`` within the query's tolerance (:data:`LOCATE_TOLERANCE` of each joint's
        sighted range, unless the query was given another).
    camera : str or None
        What changed in the camera beyond what the query corrects (it moved too far, the
        light changed in part of the scene, something new is in view), in one line; None
        when the picture was brought back to the sightings' camera
        (:class:`~vcs.sense.camera_model.CameraModel`). Such a picture is not ``known``.
    """

    v: NDArray[np.float64]
    q: NDArray[np.float64]
    residual: float
    known: bool
    neighbours: NDArray[np.int64]
    weights: NDArray[np.float64]
    q_local: NDArray[np.float64]
    spread: NDArray[np.float64]
    resolved: NDArray[np.bool_]
    camera: str | None = None


@dataclass(frozen=True)
class QueryBatch:
    """:class:`QueryResult` of many images, as stacked arrays (row ``i`` is image ``i``)."""

    v: NDArray[np.float64]
    q: NDArray[np.float64]
    residual: NDArray[np.float64]
    known: NDArray[np.bool_]
    neighbours: NDArray[np.int64]
    weights: NDArray[np.float64]
    q_local: NDArray[np.float64]
    spread: NDArray[np.float64]
    resolved: NDArray[np.bool_]
    camera: tuple[str | None, ...] = ()

    def __len__(self) -> int:
        return len(self.v)

    def __getitem__(self, i: int) -> QueryResult:
        return QueryResult(
            v=self.v[i],
            q=self.q[i],
            residual=float(self.residual[i]),
            known=bool(self.known[i]),
            neighbours=self.neighbours[i],
            weights=self.weights[i],
            q_local=self.q_local[i],
            spread=self.spread[i],
            resolved=self.resolved[i],
            camera=self.camera[i] if self.camera else None,
        )


# --------------------------------------------------------------------------------------------
# The querying procedure.


class VisualQuery:
    """The visual-querying procedure over a (growing) set of sightings.

    Parameters
    ----------
    n_neighbors : int, default=10
        Sightings each query is reconstructed from.
    reg : float, default=1e-3
        LLE regularisation relative to the trace of the local Gram matrix.
    blur : float, default=0.09
        Image preprocessing (:func:`vcs.space.dimension.preprocess_images`): Gaussian sigma as a
        fraction of the image side, then downsampling. The same preprocessing must give the
        features of the sightings and of the queries, so the procedure owns it.
    threshold : float, optional
        Normalised residual above which a query is flagged unknown; default
        ``2 x`` the 99th percentile of the sightings' leave-one-out residuals.

    Attributes
    ----------
    features_ : ndarray of shape (n_sightings, n_features), float32
        Preprocessed sightings, the fitted ones first, then those added.
    v_ : ndarray of shape (n_sightings, dof)
        Their VCS coordinates.
    knn_indices_, knn_distances_ : ndarray of shape (n_sightings, n_neighbors)
        Each sighting's nearest other sightings in feature space, nearest first (updated as
        sightings are added).
    loo_residuals_ : ndarray of shape (n_fitted,)
        Leave-one-out residual of every fitted sighting, normalised (median 1).
    residual_scale_ : float
        The median raw leave-one-out residual, the unit of all residuals.
    threshold_ : float
        The threshold in use.
    n_fitted_ : int
        Sightings given to :meth:`fit`.

    Notes
    -----
    The residual of a query ``x`` with neighbours ``x_j`` and weights ``w`` is
    ``|x - sum_j w_j x_j| / s``, with ``s`` the median over the fitted sightings of the same
    quantity for each sighting reconstructed from its ``k`` nearest *other* sightings. It is
    scale-free (multiplying all images by a constant leaves it unchanged) and reads as "how
    many times worse than a typical sighting is this image explained by its neighbours".
    A held-out image of the robot scores about 1; the threshold separates the tail.
    """

    def __init__(
        self,
        *,
        n_neighbors: int = 10,
        reg: float = DEFAULT_REG,
        blur: float = 0.09,
        threshold: float | None = None,
    ) -> None:
        self.n_neighbors = n_neighbors
        self.reg = reg
        self.blur = blur
        self.threshold = threshold

    # -- features -------------------------------------------------------------------------

    def preprocess(self, images: ArrayLike) -> NDArray[np.float32]:
        """Features of images, ``(n, H, W, 3)`` uint8 -> ``(n, n_features)`` float32."""
        return preprocess_images(check_images(images), float(self.blur))

    def _check_fitted(self) -> None:
        if not hasattr(self, "features_"):
            raise NotFittedError("this VisualQuery is not fitted; call fit first")

    # -- fitting --------------------------------------------------------------------------

    def fit(
        self,
        features: ArrayLike,
        v: ArrayLike,
        neighbours: Neighbours | None = None,
    ) -> VisualQuery:
        """Take the fitted sightings and calibrate the residual.

        Parameters
        ----------
        features : array-like of shape (n, n_features)
            Preprocessed sightings (:meth:`preprocess`).
        v : array-like of shape (n, dof)
            Their VCS coordinates.
        neighbours : Neighbours, optional
            Each sighting's ``n_neighbors`` (or more) nearest other sightings with exact
            distances (:func:`vcs.space.graph.exact_neighbours`, as :func:`vcs.discover`
            computes them for its graph); searched here when absent.

        Returns
        -------
        self : VisualQuery
        """
        k = self.n_neighbors
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise InputError(f"n_neighbors must be a positive integer, got {k!r}")
        F = np.ascontiguousarray(features, dtype=np.float32)
        V = np.asarray(v, dtype=np.float64)
        if F.ndim != 2 or V.ndim != 2 or len(F) != len(V):
            raise InputError(f"features (n, D) and v (n, dof) must match; got {F.shape}, {V.shape}")
        if len(F) < k + 1:
            raise InputError(
                f"{len(F)} sightings; visual querying with n_neighbors = {k} needs at least {k + 1}"
            )
        if not (np.isfinite(F).all() and np.isfinite(V).all()):
            raise InputError("features and v must be finite")
        self.features_ = F
        self.v_ = V.copy()
        self.n_fitted_ = len(F)
        self.mean_ = F.mean(axis=0, dtype=np.float64).astype(np.float32)
        if neighbours is None:
            neighbours = exact_neighbours(F, k)
        idx = np.asarray(neighbours.indices, dtype=np.int64)[:, :k]
        dist = np.asarray(neighbours.distances, dtype=np.float64)[:, :k]
        if idx.shape != (len(F), k) or dist.shape != idx.shape:
            raise InputError(f"neighbours must hold ({len(F)}, >= {k}) indices and distances")
        if idx.min() < 0 or idx.max() >= len(F) or not np.isfinite(dist).all():
            raise InputError("neighbours must be sighting indices with finite distances")
        self.knn_indices_ = idx
        self.knn_distances_ = dist
        x = F.astype(np.float64)
        raw = np.empty(len(F))
        for s in range(0, len(F), _CHUNK):
            rows = slice(s, s + _CHUNK)
            nb = x[self.knn_indices_[rows]]
            w = reconstruction_weights(x[rows], nb, self.reg)
            raw[rows] = _residual_norms(x[rows], nb, w)
        scale = float(np.median(raw))
        if not scale > 0:
            # Every sighting sits exactly in the span of its neighbours (duplicates): any
            # positive unit keeps the residual finite; the median distance is a natural one.
            scale = float(np.median(self.knn_distances_)) or 1.0
        self.residual_scale_ = scale
        self.loo_residuals_ = raw / scale
        self.threshold_ = (
            self._default_threshold() if self.threshold is None else float(self.threshold)
        )
        return self

    def _default_threshold(self) -> float:
        return float(_THRESHOLD_FACTOR * np.quantile(self.loo_residuals_, _THRESHOLD_QUANTILE))

    @classmethod
    def from_state(
        cls,
        params: dict[str, float | int | None],
        features: NDArray[np.float32],
        v: NDArray[np.float64],
        knn_indices: NDArray[np.int64],
        knn_distances: NDArray[np.float64],
        loo_residuals: NDArray[np.float64],
        residual_scale: float,
        threshold: float,
        n_fitted: int,
    ) -> VisualQuery:
        """Rebuild a fitted procedure from stored arrays (no recalibration)."""
        vq = cls(**params)  # type: ignore[arg-type]
        vq.features_ = np.ascontiguousarray(features, dtype=np.float32)
        vq.v_ = np.asarray(v, dtype=np.float64)
        vq.knn_indices_ = np.asarray(knn_indices, dtype=np.int64)
        vq.knn_distances_ = np.asarray(knn_distances, dtype=np.float64)
        vq.loo_residuals_ = np.asarray(loo_residuals, dtype=np.float64)
        vq.residual_scale_ = float(residual_scale)
        vq.threshold_ = float(threshold)
        vq.n_fitted_ = int(n_fitted)
        vq.mean_ = vq.features_[: vq.n_fitted_].mean(axis=0, dtype=np.float64).astype(np.float32)
        return vq

    # -- searching and locating -----------------------------------------------------------

    def _search(
        self, queries: NDArray[np.float32], k: int
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Exact k-NN of ``queries`` among all sightings (Rust core, float32 Gram identity).

        Both sides are centred on the fitted sightings' mean first: it removes the shared
        background, most of each image's norm, which keeps the Gram identity accurate.
        """
        data = np.ascontiguousarray(self.features_ - self.mean_)
        q = np.ascontiguousarray(queries - self.mean_)
        idx, dist = _core.knn_query(q, data, int(min(k, len(data))))
        return np.asarray(idx, dtype=np.int64), np.asarray(dist, dtype=np.float64)

    def locate_features(
        self, features: ArrayLike, *, exclude: ArrayLike | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """VCS coordinates of preprocessed queries.

        Parameters
        ----------
        features : array-like of shape (n, n_features)
        exclude : array-like of int, shape (n,), optional
            A sighting each query must not be reconstructed from: the query's own, to locate
            a sighting as if it were new (leave-one-out).

        Returns
        -------
        v : ndarray of shape (n, dof)
        residual : ndarray of shape (n,)
            Normalised reconstruction residual.
        neighbours : ndarray of shape (n, k), int64
        weights : ndarray of shape (n, k)
        """
        self._check_fitted()
        F = np.asarray(features)
        if F.ndim != 2 or F.shape[1] != self.features_.shape[1]:
            raise InputError(
                f"query features must be (n, {self.features_.shape[1]}), got {F.shape}"
            )
        F = np.ascontiguousarray(F, dtype=np.float32)
        if not np.isfinite(F).all():
            raise InputError("query features contain NaN or infinity")
        k = int(min(self.n_neighbors, len(self.features_) - (exclude is not None)))
        cand, _ = self._search(F, k + (exclude is not None))
        if exclude is not None:
            own = np.asarray(exclude, dtype=np.int64).reshape(-1)
            if own.shape != (len(F),):
                raise InputError(f"exclude must hold one sighting per query, got {own.shape}")
            keep = cand != own[:, None]
            keep[keep.all(axis=1), -1] = False  # the own sighting was not among the candidates
            cand = cand[keep].reshape(len(F), k)
        # Nearest first by exact distance: the core's float32 order can swap near-ties.
        idx = rerank(F, self.features_, cand, k).indices
        return self._reconstruct(F, idx)

    def locate_fitted(
        self, indices: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """Fitted sightings located as if they were new (leave-one-out), from the neighbours
        the fit found: what ``locate_features(features_[indices], exclude=indices)`` gives,
        without a new search. Valid while no sightings were added (their neighbours are not
        in the fit's lists); the returns are those of :meth:`locate_features`."""
        self._check_fitted()
        rows = np.asarray(indices, dtype=np.int64).reshape(-1)
        if rows.size and (rows.min() < 0 or rows.max() >= self.n_fitted_):
            raise InputError(f"indices must be fitted sightings, 0..{self.n_fitted_ - 1}")
        if self.n_fitted_ != len(self.features_):
            raise InputError("sightings were added since the fit; use locate_features")
        idx = np.ascontiguousarray(self.knn_indices_[rows, : self.n_neighbors])
        return self._reconstruct(np.ascontiguousarray(self.features_[rows]), idx)

    def _reconstruct(
        self, F: NDArray[np.float32], idx: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """Reconstruction weights of each query from its neighbours ``idx``, and the VCS
        coordinates and residual they give."""
        k = idx.shape[1]
        v = np.empty((len(F), self.v_.shape[1]))
        residual = np.empty(len(F))
        w = np.empty((len(F), k))
        for s in range(0, len(F), _CHUNK):
            rows = slice(s, s + _CHUNK)
            x = F[rows].astype(np.float64)
            nb = self.features_[idx[rows]].astype(np.float64)
            w[rows] = reconstruction_weights(x, nb, self.reg)
            residual[rows] = _residual_norms(x, nb, w[rows]) / self.residual_scale_
            v[rows] = np.einsum("nk,nkd->nd", w[rows], self.v_[idx[rows]])
        return v, residual, idx, w

    def locate(
        self, images: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """:meth:`locate_features` of images ``(n, H, W, C)``."""
        return self.locate_features(self.preprocess(images))

    # -- growing --------------------------------------------------------------------------

    def add_features(
        self, features: ArrayLike
    ) -> tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.int64],
        NDArray[np.float64],
        list[tuple[int, int, float]],
    ]:
        """Add sightings one at a time, each placed by the weights of its neighbours among
        all sightings before it (the fitted ones and those added earlier).

        Returns
        -------
        v : ndarray of shape (n_new, dof)
            The VCS coordinates given to the new sightings.
        residual : ndarray of shape (n_new,)
            Their normalised residuals at the time they were added.
        neighbours, weights : ndarray of shape (n_new, k)
            The sightings each was reconstructed from, and the weights.
        edges : list of (int, int, float)
            New neighbourhood-graph edges ``(i, j, distance)``: each new sighting to its ``k``
            nearest, and existing sightings to the new one when it enters their ``k``
            nearest.
        """
        self._check_fitted()
        F = np.ascontiguousarray(features, dtype=np.float32)
        if F.ndim != 2 or F.shape[1] != self.features_.shape[1]:
            raise InputError(f"features must be (n, {self.features_.shape[1]}), got {F.shape}")
        k = int(self.n_neighbors)
        vs: list[NDArray[np.float64]] = []
        res: list[float] = []
        nbs: list[NDArray[np.int64]] = []
        ws: list[NDArray[np.float64]] = []
        edges: list[tuple[int, int, float]] = []
        all_f = self.features_.astype(np.float64)
        kth = self.knn_distances_[:, -1].copy()
        idx_rows = list(self.knn_indices_)
        dist_rows = list(self.knn_distances_)
        all_v = self.v_
        for f in F.astype(np.float64):
            d = np.linalg.norm(all_f - f, axis=1)
            nn = np.argsort(d, kind="stable")[:k]
            nb = all_f[nn][None]
            w = reconstruction_weights(f[None], nb, self.reg)
            r = float(_residual_norms(f[None], nb, w)[0]) / self.residual_scale_
            v_new = w[0] @ all_v[nn]
            new = len(all_f)
            edges.extend((new, int(j), float(d[j])) for j in nn)
            # Existing sightings that now have the new one among their k nearest.
            closer = np.flatnonzero(d < kth)
            for j in closer:
                edges.append((int(j), new, float(d[j])))
                pos = int(np.searchsorted(dist_rows[j], d[j]))
                idx_rows[j] = np.insert(idx_rows[j], pos, new)[:k]
                dist_rows[j] = np.insert(dist_rows[j], pos, d[j])[:k]
                kth[j] = dist_rows[j][-1]
            idx_rows.append(nn.astype(np.int64))
            dist_rows.append(d[nn])
            kth = np.append(kth, d[nn][-1])
            all_f = np.vstack([all_f, f[None]])
            all_v = np.vstack([all_v, v_new[None]])
            vs.append(v_new)
            res.append(r)
            nbs.append(nn.astype(np.int64))
            ws.append(w[0])
        self.features_ = np.ascontiguousarray(np.vstack([self.features_, F]))
        self.v_ = all_v
        self.knn_indices_ = np.stack(idx_rows).astype(np.int64)
        self.knn_distances_ = np.stack(dist_rows)
        return (
            np.array(vs).reshape(len(F), -1),
            np.array(res),
            np.array(nbs).reshape(len(F), k),
            np.array(ws).reshape(len(F), k),
            edges,
        )
