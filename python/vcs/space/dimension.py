"""How many degrees of freedom does the robot have? (Section III, algorithm 1 step 2.)

The paper reads the DOF off the residual-variance curve of Isomap: the lowest target dimension
that adequately explains the geodesic distances. Measured on rendered robots that curve alone
is fragile: a 2-link arm with joints in +-135 degrees has no elbow at 2, tori and curved image
manifolds keep the residual variance falling past the true dimension, and a DOF with a small
visual extent (a small tool rotating) barely moves it at all. :func:`estimate_dof` therefore
combines it with three local intrinsic-dimension estimators that look only at k-NN
neighbourhoods, after an image preprocessing that makes pixel distance track pose distance:

* :func:`twonn_dimension` -- TwoNN (Facco et al. 2017), from the ratio of the two nearest
  neighbour distances, and its generalisation :func:`gride_dimension` (GRIDE, Denti et al.
  2022) to the ratio of the ``n2``-th and ``n1``-th;
* :func:`mle_dimension` -- Levina-Bickel maximum likelihood with the MacKay-Ghahramani
  averaging of inverses, optionally censored below a neighbour rank;
* :func:`local_pca_dimension` -- the number of principal components needed to explain a
  fraction of the variance of each k-NN neighbourhood;
* :func:`residual_variance_elbow` -- the paper's rule on the residual-variance curve.

Real cameras add sensor noise, which all three local estimators read, at the scale of the
nearest neighbours, as extra dimensions: noise of a few grey levels adds a floor ``delta``
to every distance between sightings that is larger than the distance between neighbouring
poses of a robot whose motion covers few pixels. :func:`estimate_dof` therefore measures the
pixel noise (:func:`estimate_noise_std`), turns it into that floor in feature space, removes
it from the distances, counts only the neighbourhood directions that stand above the noise's
own spectrum, and reads the two ratio estimators at the smallest neighbour rank that stands
clear of the floor.

The combination rule is documented in :data:`RULE` and in :func:`estimate_dof`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from vcs import _core
from vcs._progress import stage_bar
from vcs.errors import DisconnectedGraphError, InputError
from vcs.sense.features import estimate_noise_std, preprocess_images
from vcs.space.graph import NeighbourhoodGraph, Neighbours, exact_neighbours
from vcs.space.isomap import Isomap

__all__ = [
    "DofEstimate",
    "NoiseModel",
    "RULE",
    "estimate_dof",
    "estimate_dof_from_features",
    "gride_dimension",
    "local_pca_dimension",
    "mle_dimension",
    "neighbours_needed",
    "noise_model",
    "residual_variance",
    "residual_variance_elbow",
    "twonn_dimension",
]

LOCAL_ESTIMATORS = ("twonn", "mle", "local_pca")

RULE = (
    "Each local estimator (TwoNN, Levina-Bickel MLE with MacKay-Ghahramani averaging, local "
    "PCA at 90% explained variance) is computed on the k-NN graph of the preprocessed images"
    "; local PCA, which is biased low from d = 3 on (90% of the variance leaves out the last "
    "direction), is calibrated by mapping its value through the values it gives on a flat "
    "d-torus with the same number of samples and neighbours, d = 1..max_dim+1. dof = the "
    "median of the (calibrated) values, rounded to the nearest integer, rounding down when "
    "it lies within 0.1 of a half-integer (up when the noise floor moved the rank, n1 > 1), "
    "clipped to "
    "1..max_dim. The residual-variance elbow (lowest d with RV(d) <= max(0.005, min RV + "
    "0.1 (RV(1) - min RV))) confirms: it has no vote, but when it disagrees the confidence is "
    "multiplied by 0.8 and the disagreement is reported. confidence = mean over the local "
    "estimators of max(0, 1 - |calibrated - dof|), times that factor. Sensor noise: the pixel "
    "noise sigma is measured on the images (Immerkaer's Laplacian-difference mask, robust "
    "spread); its contribution delta^2 = 2 E|L n|^2 to every squared distance, L the "
    "preprocessing, is subtracted from the k-NN distances; local PCA counts only the "
    "eigenvalues of its Gram matrices above the 99% quantile of the largest eigenvalue of "
    "pure-noise neighbourhoods (measured on noise probes), each less delta^2 / 2, and leaves "
    "out neighbourhoods with none (no vote if none is left). TwoNN and the MLE are then "
    "read at the smallest neighbour rank n1 in 1, 2, 4, .., 32 whose median distance is at "
    "least 1.5 delta: GRIDE on r_{2 n1} / r_{n1} in place of TwoNN, and the MLE censored "
    "below rank n1 over n_neighbors ranks. If no rank clears the floor, the confidence is "
    "halved."
)


@dataclass(frozen=True)
class DofEstimate:
    """The DOF of the robot, with the evidence behind it.

    Attributes
    ----------
    dof : int
        The estimated number of degrees of freedom.
    residual_variance : ndarray of shape (max_dim,)
        Isomap residual variance ``1 - R^2`` for target dimensions ``1..max_dim``.
    estimates : dict of str to float
        Calibrated value of every estimator: ``"twonn"``, ``"mle"``, ``"local_pca"`` and the
        residual-variance elbow ``"residual_variance"`` (an integer, stored as float); not
        finite for one that found nothing to read above the noise.
    raw_estimates : dict of str to float
        The local estimators before calibration.
    confidence : float
        In [0, 1]: how well the local estimators agree on ``dof`` (see :data:`RULE`).
    disagreement : bool
        True when some estimator, rounded, names a different dimension than ``dof``.
    evidence : str
        Human-readable account of who said what, and of anything unusual (duplicates, a
        disconnected graph, sensor noise).
    rule : str
        The rule that turned the evidence into ``dof``.
    noise_std : float
        Pixel noise used, in the units of ``X`` (grey levels for uint8 images); 0 when none
        was found or given.
    noise_floor : float
        Its contribution ``delta`` to every distance between preprocessed sightings.
    scale : int
        The neighbour rank ``n1`` at which TwoNN (GRIDE) and the MLE were read: 1 without
        noise.
    """

    dof: int
    residual_variance: NDArray[np.float64]
    estimates: dict[str, float]
    raw_estimates: dict[str, float]
    confidence: float
    disagreement: bool
    evidence: str
    rule: str = field(default=RULE, repr=False)
    noise_std: float = 0.0
    noise_floor: float = 0.0
    scale: int = 1


# --------------------------------------------------------------------------------------------
# Local estimators. All take k-NN distances of shape (n_samples, k), sorted, self excluded.


def _positive_rows(knn_distances: NDArray[np.float64]) -> NDArray[np.float64]:
    # Duplicated samples have a zero first distance; their ratios carry no scale information
    # (log 0), so they are left out rather than allowed to drive the estimate to zero.
    return knn_distances[knn_distances[:, 0] > 0]


def twonn_dimension(knn_distances: ArrayLike, discard_fraction: float = 0.1) -> float:
    """TwoNN intrinsic dimension (Facco, d'Errico, Rodriguez and Laio 2017).

    Parameters
    ----------
    knn_distances : array-like of shape (n_samples, k), k >= 2
        Sorted distances to the nearest neighbours, self excluded.
    discard_fraction : float, default=0.1
        Fraction of the largest ratios left out of the fit; they come from points whose
        second neighbour lies across a gap or a fold and follow the tail least well.

    Returns
    -------
    float
        The slope ``d`` of ``-log(1 - F(mu)) = d log(mu)`` fitted through the origin.

    Notes
    -----
    For a locally uniform density the ratio ``mu = r2 / r1`` is Pareto distributed,
    ``F(mu) = 1 - mu^-d``, independently of the density, which makes the estimate robust to
    curvature and density variation but sensitive to noise at the scale of ``r1``.
    """
    d = _positive_rows(np.asarray(knn_distances, dtype=np.float64))
    mu = np.sort(d[:, 1] / d[:, 0])
    n = mu.size
    keep = max(2, int(np.floor((1.0 - discard_fraction) * n)))
    x = np.log(mu[:keep])
    y = -np.log1p(-np.arange(1, keep + 1) / n)
    denom = float(x @ x)
    return float(x @ y / denom) if denom > 0 else float("inf")


def gride_dimension(knn_distances: ArrayLike, n1: int = 1, n2: int = 2) -> float:
    """GRIDE maximum-likelihood dimension from ``r_n2 / r_n1`` (Denti et al. 2022).

    Parameters
    ----------
    knn_distances : array-like of shape (n_samples, k), k >= n2
        Sorted distances to the nearest neighbours, self excluded.
    n1, n2 : int, default=1, 2
        Neighbour ranks, ``1 <= n1 < n2 <= k``; ``(1, 2)`` is the TwoNN likelihood.

    Returns
    -------
    float
        The root of the score of the likelihood below (it is strictly decreasing in ``d``,
        so the root exists and is unique); ``nan`` if no sample has ``0 < r_n1 < r_n2``.

    Notes
    -----
    For a locally uniform density in dimension ``d`` the ratio ``mu = r_n2 / r_n1`` has the
    density ``f(mu) = d (mu^d - 1)^(n2-n1-1) / (mu^((n2-1) d + 1) B(n2-n1, n1))``, again
    independent of the density. Reading it at ``n1 > 1`` moves the estimate to the scale of
    the ``n1``-th neighbour, above a noise floor that hides the first ones; ``n2 = 2 n1``
    keeps the ratio as informative as TwoNN's (Denti, Doimo, Laio and Mira, Sci. Rep. 12,
    20005, 2022).
    """
    d = np.asarray(knn_distances, dtype=np.float64)
    n1, n2 = int(n1), int(n2)
    if not 1 <= n1 < n2 <= d.shape[1]:
        raise InputError(f"n1, n2: need 1 <= n1 < n2 <= {d.shape[1]}, got {n1}, {n2}")
    a, b = d[:, n1 - 1], d[:, n2 - 1]
    ok = a > 0
    lm = np.log(b[ok] / a[ok])
    lm = lm[lm > 0]  # a tie r_n1 = r_n2 has zero likelihood for n2 > n1 + 1
    if lm.size == 0:
        return float("nan")
    n, total = lm.size, float(lm.sum())

    def score(dim: float) -> float:
        # mu^d / (mu^d - 1) = -1 / expm1(-d log mu), stable for large d log mu
        return n / dim - (n2 - n1 - 1) * float(np.sum(lm / np.expm1(-dim * lm))) - (n2 - 1) * total

    lo, hi = 1e-3, 1e3
    if score(hi) >= 0:
        return float("inf")
    return float(brentq(score, lo, hi, xtol=1e-10))


def mle_dimension(
    knn_distances: ArrayLike, n_neighbors: int | None = None, *, min_rank: int = 1
) -> float:
    """Levina-Bickel maximum-likelihood dimension, MacKay-Ghahramani averaged.

    Parameters
    ----------
    knn_distances : array-like of shape (n_samples, k), k >= 3
        Sorted distances to the nearest neighbours, self excluded.
    n_neighbors : int, optional
        Number of neighbours ``k`` used; default all columns.
    min_rank : int, default=1
        Neighbours of rank below ``min_rank`` are censored: the likelihood uses only that
        they lie within ``T_min_rank``, not their distances (which noise has scrambled).

    Returns
    -------
    float
        ``1 / mean_x(1 / m_k(x))``; ``nan`` when no sample has ``T_min_rank > 0``.

    Notes
    -----
    ``1 / m_k(x) = 1/(k-1) sum_{j<k} log(T_k(x) / T_j(x))`` is an unbiased estimate of ``1/d``
    for a locally uniform density (the ``d log(T_k/T_j)`` are ``k-1`` unit exponentials), so
    MacKay and Ghahramani (2005) average these inverses over the points rather than the
    per-point dimensions ``m_k``, whose mean is biased upwards.

    Censored below ``n1 = min_rank`` (type-II censoring of the ``k-1`` uniform variables
    ``(T_j/T_k)^d``), the maximum-likelihood inverse is
    ``1/m = ((n1-1) log(T_k/T_n1) + sum_{n1<=j<k} log(T_k/T_j)) / (k - n1)``, again unbiased;
    ``min_rank = 1`` is the estimator above.
    """
    d = np.asarray(knn_distances, dtype=np.float64)
    k = d.shape[1] if n_neighbors is None else int(n_neighbors)
    r = int(min_rank)
    if not 1 <= r < k:
        raise InputError(f"min_rank: need 1 <= min_rank < n_neighbors = {k}, got {min_rank}")
    t = d[:, :k]
    t = t[t[:, r - 1] > 0]
    if len(t) == 0:
        return float("nan")  # every sample's first ranks are duplicates or under the noise
    y = np.log(t[:, -1:] / t[:, r - 1 : -1])  # ranks r..k-1
    inv = ((r - 1) * y[:, 0] + y.sum(axis=1)) / (k - r)
    mean_inv = float(inv.mean())
    return 1.0 / mean_inv if mean_inv > 0 else float("inf")


def local_pca_dimension(
    X: ArrayLike,
    knn_indices: ArrayLike,
    threshold: float = 0.9,
    batch: int = 512,
    *,
    noise_variance: float = 0.0,
    noise_edge: float = 0.0,
) -> float:
    """Mean number of principal components explaining ``threshold`` of each neighbourhood.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
    knn_indices : array-like of shape (n_samples, k)
        Neighbours of each sample, self excluded; the neighbourhood is the sample and these.
    threshold : float, default=0.9
        Fraction of the neighbourhood variance the components must explain.
    batch : int, default=512
        Neighbourhoods processed at once (memory ``batch * (k+1)^2``).
    noise_variance : float, default=0.0
        Expected squared norm ``E|n|^2`` of the noise of one sample, subtracted from every
        eigenvalue of the Gram matrix before counting.
    noise_edge : float, default=0.0
        Eigenvalues at or below it are taken for noise and dropped before counting; it is
        the largest eigenvalue pure noise reaches (see Notes). A neighbourhood with none
        above it carries no information and is left out of the mean.

    Returns
    -------
    float
        The mean over samples of the per-neighbourhood count, a continuous value so that
        calibration and the median can see how close it is to the next integer; ``nan``
        when no neighbourhood rises above ``noise_edge``.

    Notes
    -----
    The spectra come from the ``(k+1) x (k+1)`` Gram matrix of the centred neighbourhood,
    which has the same non-zero eigenvalues as its covariance and is far smaller when
    ``n_features`` is large (image pixels). Independent noise of squared norm ``tau`` adds
    ``tau C`` to that Gram matrix in expectation, ``C`` the centring projector, so it raises
    each of its ``k`` non-trivial eigenvalues by ``tau``: ``noise_variance`` takes it off.
    That is right on average only. The noise eigenvalues spread about ``tau`` by a factor of
    order ``(1 +- sqrt(k / D_eff))^2`` (Marchenko-Pastur, ``D_eff`` the effective number of
    independent noise features: ~70 for blurred 64 x 64 images), and those above it survive
    the subtraction as extra directions: a densely filmed 1-DOF arm under 2 grey levels of
    noise read 3.3. With ``noise_edge`` set to the largest eigenvalue that pure noise
    reaches, only the directions standing above the noise are counted.
    """
    X = np.asarray(X, dtype=np.float64)
    idx = np.asarray(knn_indices, dtype=np.int64)
    hood = np.concatenate([np.arange(len(X))[:, None], idx], axis=1)
    return _mean_pca_count(
        lambda rows: X[hood[rows]],
        len(X),
        threshold,
        batch,
        float(noise_variance),
        float(noise_edge),
    )


def _mean_pca_count(
    neighbourhoods,
    n: int,
    threshold: float,
    batch: int,
    noise_variance: float = 0.0,
    noise_edge: float = 0.0,
) -> float:
    """Mean component count over the neighbourhoods with a direction above ``noise_edge``;
    ``neighbourhoods(rows)`` gives their points, (len(rows), k+1, D)."""
    counts = np.full(n, np.nan)
    for start in range(0, n, batch):
        rows = np.arange(start, min(start + batch, n))
        p = neighbourhoods(rows)
        p = p - p.mean(axis=1, keepdims=True)
        ev = np.linalg.eigvalsh(p @ p.transpose(0, 2, 1))[:, ::-1]
        ev = np.where(ev > noise_edge, ev - noise_variance, 0.0).clip(min=0.0)
        total = ev.sum(axis=1, keepdims=True)
        frac = np.cumsum(ev, axis=1) / np.where(total > 0, total, 1.0)
        informative = total[:, 0] > 0
        counts[rows[informative]] = (frac[informative] < threshold - 1e-12).sum(axis=1) + 1
    return float(np.nanmean(counts)) if np.isfinite(counts).any() else float("nan")


# --------------------------------------------------------------------------------------------
# Residual variance (the paper's estimator).


def residual_variance(
    geodesic: ArrayLike, embedding: ArrayLike, max_dim: int | None = None
) -> NDArray[np.float64]:
    """Isomap residual variance ``1 - R^2`` for target dimensions ``1..max_dim``.

    Parameters
    ----------
    geodesic : array-like of shape (n_samples, n_samples)
        Graph (geodesic) distances.
    embedding : array-like of shape (n_samples, n_components)
        Embedding with columns sorted by decreasing eigenvalue; dimension ``d`` uses the
        first ``d`` columns of this one fit (Tenenbaum et al. 2000).
    max_dim : int, optional
        Default ``n_components``.

    Returns
    -------
    ndarray of shape (max_dim,)
        ``1 - corr(G_ij, ||y_i - y_j||)^2`` over all pairs ``i < j``.
    """
    g = np.ascontiguousarray(geodesic, dtype=np.float64)
    y = np.asarray(embedding, dtype=np.float64)
    m = y.shape[1] if max_dim is None else int(max_dim)
    # The Rust kernel (one pass over the pairs for every d) is what Isomap itself uses.
    return _core.residual_variance(g, np.ascontiguousarray(y[:, :m]))


def residual_variance_elbow(
    rv: ArrayLike, relative_tol: float = 0.1, absolute_tol: float = 0.005
) -> int:
    """The paper's rule: lowest dimension whose residual variance adequately explains the data.

    "Adequately" is ``RV(d) <= max(absolute_tol, min RV + relative_tol (RV(1) - min RV))``: the
    curve has made all but ``relative_tol`` of its total drop, or is already negligible (the
    Nao trajectory of figure 2 reaches 1e-5 at d = 1).
    """
    v = np.asarray(rv, dtype=np.float64)
    lo = float(v.min())
    bar = max(absolute_tol, lo + relative_tol * (float(v[0]) - lo))
    return int(np.flatnonzero(v <= bar + 1e-15)[0]) + 1


# --------------------------------------------------------------------------------------------
# Sensor noise.

NOISE_MARGIN = 1.5  # the ratio estimators are read where the median distance is >= 1.5 delta
MAX_NOISE_RANK = 32


def _noise_features(
    shape: tuple[int, ...],
    sigma: float,
    blur: float,
    downsample: bool,
    mask: ArrayLike | None,
    n_probes: int,
    seed: int = 0,
) -> NDArray[np.float64]:
    """``n_probes`` pictures of pure i.i.d. Gaussian noise of std ``sigma``, shaped like one
    sighting of ``shape`` and pushed through :func:`preprocess_images`: the sensor's noise as
    the estimators see it. Per-sample masks are taken by the probes in turn."""
    rng = np.random.default_rng(seed)
    probes = rng.standard_normal((n_probes, *shape[1:]), dtype=np.float32) * np.float32(sigma)
    m = None
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.ndim == 3:
            m = m[np.arange(n_probes) % len(m)]
    return preprocess_images(probes, blur, downsample=downsample, mask=m).astype(np.float64)


def _noise_floor(
    shape: tuple[int, ...],
    sigma: float,
    blur: float,
    downsample: bool,
    mask: ArrayLike | None,
    n_probes: int = 64,
) -> float:
    """``delta = sqrt(2 E|L n|^2)``: what i.i.d. noise ``n`` of std ``sigma`` adds, in
    quadrature, to the distance between two preprocessed sightings.

    :func:`preprocess_images` is linear (mask, blur, area resize), so noise and image add in
    feature space and ``E|x_i + L n_i - x_j - L n_j|^2 = |x_i - x_j|^2 + 2 E|L n|^2``. The
    expectation is taken over seeded Gaussian probes pushed through that same function, which
    keeps it exact for any blur, downsampling or mask (64 probes: ~4% in delta at 64 x 64).
    """
    if sigma <= 0.0:
        return 0.0
    feats = _noise_features(shape, sigma, blur, downsample, mask, n_probes)
    return math.sqrt(2.0 * float(np.einsum("ij,ij->", feats, feats)) / n_probes)


NOISE_EDGE_QUANTILE = 0.99  # a pure-noise neighbourhood shows a direction 1% of the time


def _noise_edge_ratio(noise: Callable[[int, int], NDArray[np.float64]], size: int) -> float:
    """How far the largest eigenvalue of a pure-noise neighbourhood rises above the noise's
    mean squared norm ``tau``: the :data:`NOISE_EDGE_QUANTILE` quantile of that eigenvalue
    of the centred Gram matrix of ``size`` noise samples, over 256 such neighbourhoods, in
    units of ``tau``. ``noise(count, seed)`` draws the samples, shape (count, D).

    Measured rather than taken from the Marchenko-Pastur edge because the preprocessing
    correlates the noise (blur, area resize), whose spectrum is then far from white.
    """
    top, norms = [], []
    for seed in range(8):  # 8 x 32 neighbourhoods bound the probes to ~20 MB at 64 x 64
        f = noise(32 * size, seed + 1).reshape(32, size, -1)
        norms.append(np.einsum("ijk,ijk->", f, f) / (32 * size))
        f = f - f.mean(axis=1, keepdims=True)
        top.append(np.linalg.eigvalsh(f @ f.transpose(0, 2, 1))[:, -1])
    tau = float(np.mean(norms))
    return float(np.quantile(np.concatenate(top), NOISE_EDGE_QUANTILE)) / tau


def _noise_rank(median_distance: NDArray[np.float64], delta: float, max_rank: int) -> int:
    """Smallest rank n1 in 1, 2, 4, ... whose median k-NN distance is >= NOISE_MARGIN delta."""
    n1 = 1
    while n1 < max_rank and median_distance[n1 - 1] < NOISE_MARGIN * delta:
        n1 *= 2
    return n1


# --------------------------------------------------------------------------------------------
# Isomap and the k-NN graph, both from the Rust core.


def _isomap(
    X: NDArray, n_neighbors: int, n_components: int
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Residual variance ``(n_components,)`` and the k-NN indices and distances ``(N, k)`` of
    one :class:`vcs.space.isomap.Isomap` fit; raises :class:`DisconnectedGraphError`."""
    iso = Isomap(n_neighbors=n_neighbors, n_components=n_components).fit(X)
    return (
        np.asarray(iso.residual_variance_, dtype=np.float64),
        np.asarray(iso.knn_indices_, dtype=np.int64),
        np.asarray(iso.knn_distances_, dtype=np.float64),
    )


def _largest_component(neighbours: Neighbours) -> NDArray[np.int64]:
    """Indices of the samples in the largest connected component of the k-NN graph."""
    n, k = neighbours.indices.shape
    rows = np.repeat(np.arange(n, dtype=np.int64), k)
    graph = NeighbourhoodGraph.from_edges(
        n, rows, neighbours.indices.ravel(), neighbours.distances.ravel()
    )
    return np.flatnonzero(graph.components() == 0)  # label 0 is the largest


# --------------------------------------------------------------------------------------------
# Calibration against flat tori and the combination rule.


def _local_estimates(
    X: NDArray,
    idx: NDArray[np.int64],
    dist: NDArray[np.float64],
    n_neighbors: int,
    delta: float = 0.0,
    n1: int = 1,
    edge_ratio: float = 0.0,
) -> dict[str, float]:
    """The three local estimators; with a noise floor ``delta``, on the distances with
    ``delta^2`` removed, TwoNN and the MLE read at rank ``n1`` (GRIDE and censoring), and
    local PCA counting only the directions above ``edge_ratio`` times the noise's
    ``tau = delta^2 / 2`` (:func:`_noise_edge_ratio`)."""
    k = int(n_neighbors)
    tau = 0.5 * delta * delta
    if delta > 0.0:
        dist = np.sqrt(np.maximum(dist * dist - delta * delta, 0.0))
    return {
        "twonn": twonn_dimension(dist[:, :2]) if n1 == 1 else gride_dimension(dist, n1, 2 * n1),
        "mle": mle_dimension(dist, n1 + k - 1, min_rank=n1),
        "local_pca": local_pca_dimension(
            X, idx[:, :k], noise_variance=tau, noise_edge=edge_ratio * tau
        ),
    }


#: Neighbourhoods of the torus reference that are averaged.
_REFERENCE_ROWS = 1024


@functools.lru_cache(maxsize=32)
def _torus_reference(n: int, k: int, max_d: int, seed: int) -> dict[str, tuple[float, ...]]:
    """Each local estimator on ``n`` uniform samples of the flat d-torus, d = 1..max_d.

    A flat torus has neither boundary nor curvature, so what it shows is the estimator's
    bias from finite ``n`` and ``k`` alone, which grows with d (local PCA at 10 neighbours and
    90% reads a 4-manifold as about 3.6).
    """
    rng = np.random.default_rng(seed)
    ref: dict[str, list[float]] = {name: [] for name in LOCAL_ESTIMATORS}
    for d in range(1, max_d + 1):
        # the unit cube with periodic distances: flat exactly, unlike a product of circles
        # in R^2d, whose extrinsic curvature at high d is comparable to the neighbour spacing
        pts = rng.uniform(0.0, 1.0, size=(n, d))
        # The mean over the neighbourhoods of the first _REFERENCE_ROWS samples (a random
        # sample already): at n = 4000 it moves the curve by at most 0.017, less than
        # another seed does (0.02), and the search at d = 6, 7 was 0.8 s of the estimate.
        rows = min(n, _REFERENCE_ROWS)
        _, idx = cKDTree(pts, boxsize=1.0).query(pts[:rows], k=k + 1)
        hood = idx  # self first: all distances are distinct almost surely

        def offsets(rows, pts=pts, hood=hood):
            delta = pts[hood[rows]] - pts[rows][:, None, :]
            return delta - np.round(delta)  # unwrap around the torus

        # TwoNN and the MLE are unbiased on a flat torus up to sampling noise, which a
        # calibration against one reference sample would only add to: they are used as is
        ref["twonn"].append(float(d))
        ref["mle"].append(float(d))
        ref["local_pca"].append(_mean_pca_count(offsets, rows, 0.9, 512))
    return {name: tuple(v) for name, v in ref.items()}


def _calibrate(value: float, reference: tuple[float, ...]) -> float:
    """Invert the reference curve d -> estimator(d) by linear interpolation (and
    extrapolation with the end slopes)."""
    r = np.maximum.accumulate(np.asarray(reference))
    d = np.arange(1, r.size + 1, dtype=np.float64)
    if value <= r[0]:
        return float(value / r[0])  # through the origin: an estimate of 0.5 means 0.5
    if value >= r[-1]:
        slope = (d[-1] - d[-2]) / max(r[-1] - r[-2], 1e-12)
        return float(d[-1] + (value - r[-1]) * slope)
    return float(np.interp(value, r, d))


def _validate(X: ArrayLike, n_neighbors: int, max_dim: int) -> NDArray:
    try:
        arr = np.asarray(X)
    except Exception as exc:  # ragged nested lists and the like
        raise InputError(f"X: cannot be read as an array ({exc})") from exc
    if arr.size == 0:
        raise InputError("X: is empty")
    if arr.ndim not in (2, 3, 4):
        raise InputError(
            f"X: must be (n_samples, n_features) or images (n_samples, height, width[, "
            f"channels]); got ndim={arr.ndim}"
        )
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InputError(f"X: must have a real or uint8 dtype, got {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise InputError("X: contains NaN or infinite values")
    if int(n_neighbors) < 3:
        raise InputError(f"n_neighbors: must be >= 3, got {n_neighbors}")
    if int(max_dim) < 1:
        raise InputError(f"max_dim: must be >= 1, got {max_dim}")
    if arr.shape[0] < n_neighbors + 1:
        raise InputError(
            f"X: too few samples ({arr.shape[0]}) for n_neighbors={n_neighbors}; need at "
            f"least {n_neighbors + 1}"
        )
    if arr.shape[0] <= max_dim:
        raise InputError(f"X: too few samples ({arr.shape[0]}) for max_dim={max_dim}")
    return arr


def estimate_dof(
    X: ArrayLike,
    max_dim: int = 6,
    n_neighbors: int = 10,
    *,
    blur: float = 0.09,
    downsample: bool = True,
    mask: ArrayLike | None = None,
    noise_std: float | Literal["auto"] = "auto",
    random_state: int | None = None,
) -> DofEstimate:
    """Estimate the robot's degrees of freedom from unordered sightings.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features) or (n_samples, height, width[, channels])
        Sightings: flattened feature vectors, or images of any real or uint8 dtype. Only
        images are preprocessed (blur, downsampling, mask).
    max_dim : int, default=6
        Largest dimension considered; the residual variance is reported for ``1..max_dim``.
    n_neighbors : int, default=10
        Neighbours of the k-NN graph, shared by Isomap and the local estimators.
    blur : float, default=0.09
        Gaussian sigma as a fraction of the image side (see :func:`preprocess_images`). In the
        sweep (benches/dof_sweep.py) 0.09 beat 0.06 on 3- and 4-link arms, whose thin distal
        links saturate the pixel distance, and still resolved a SCARA tool 10% of the image.
    downsample : bool, default=True
        Downsample after blurring.
    mask : array-like of bool, optional
        Foreground mask, (height, width) or (n_samples, height, width).
    noise_std : float or "auto", default="auto"
        Standard deviation of i.i.d. sensor noise in the units of ``X`` (grey levels for
        uint8 images). "auto" measures it on images with :func:`estimate_noise_std` and
        assumes none for feature vectors; 0 turns the noise handling off.
    random_state : int, optional
        Seed of the reference tori used for calibration; None means seed 0, so that the same
        sightings always give the same estimate.

    Returns
    -------
    DofEstimate

    Raises
    ------
    InputError
        Empty input, wrong ndim or dtype, NaN or inf, fewer than ``n_neighbors + 1`` samples.

    Notes
    -----
    The rule (:data:`RULE`): the three local estimators are calibrated against flat tori of
    the same size and their median is rounded (down, within 0.1 of a half-integer); the
    residual-variance elbow of the paper confirms, lowering the confidence when it disagrees.
    It is given no vote, nor the tie-break, because it errs both ways on robots: above the DOF
    on curved or toroidal image manifolds (the 2-link arm's curve still falls at 3 and 4) and
    below it when one DOF moves few pixels (a body rotating a little changes the residual
    variance by less than 0.001).

    Sensor noise. I.i.d. noise of ``sigma`` per pixel adds ``delta^2 = 2 E|L n|^2`` to the
    expected squared distance between any two preprocessed sightings (``L`` the linear
    preprocessing; ``delta = sqrt(2 D) sigma`` for ``D`` raw features). On a robot whose
    motion covers few pixels this floor exceeds the distance between neighbouring poses
    (the world carrier at 64 x 64 and 2000 sightings: nearest neighbours 0.6 delta apart at
    2 grey levels of noise), so every neighbourhood looks like a ball of noise and TwoNN read
    6.8 for a 2-manifold. With ``delta > 0`` the estimators see ``sqrt(r^2 - delta^2)`` for
    every k-NN distance ``r``. Local PCA (:func:`local_pca_dimension`) counts only the
    eigenvalues that stand above the largest one pure noise reaches in 99% of neighbourhoods
    (measured on noise probes through the same preprocessing), less ``delta^2 / 2``: taking
    the mean off every eigenvalue left the spread of the noise spectrum in, and a densely
    filmed 1-DOF arm read 3.3 at 2 grey levels. The spread of the noise still scrambles the
    nearest ranks of the distances, so TwoNN and the MLE are read at the smallest
    rank ``n1`` whose median distance is ``1.5 delta`` or more: GRIDE on ``r_2n1 / r_n1``
    (:func:`gride_dimension`) and the MLE censored below ``n1``. A larger ``n1`` is a
    coarser scale, where curvature biases the estimate down; when rank 32 does not clear the
    floor the confidence is halved and the evidence says so. Without noise (``delta = 0``)
    all of this reduces to the plain estimators.

    If the k-NN graph is disconnected, the residual variance is computed on its largest
    component and the evidence says so; the local estimators use all distinct samples.
    """
    arr = _validate(X, n_neighbors, max_dim)
    noise = noise_model(arr, noise_std, blur, downsample=downsample, mask=mask)
    feats = (
        arr.astype(np.float64)
        if arr.ndim == 2
        else preprocess_images(arr, blur, downsample=downsample, mask=mask)
    )
    rv, notes = _residual_variance_of(feats, int(n_neighbors), int(max_dim))
    return estimate_dof_from_features(
        feats,
        rv,
        noise,
        max_dim=max_dim,
        n_neighbors=n_neighbors,
        random_state=random_state,
        notes=notes,
    )


@dataclass(frozen=True)
class NoiseModel:
    """The camera's noise as the DOF estimators see it.

    Attributes
    ----------
    sigma : float
        Pixel noise, in the units of the sightings (grey levels for uint8 images).
    delta : float
        What it adds, in quadrature, to every distance between two sightings' features.
    draw : callable
        ``(count, seed) -> (count, n_features)``: pure-noise features through the same
        preprocessing.
    """

    sigma: float
    delta: float
    draw: Callable[[int, int], NDArray[np.float64]]


def noise_model(
    X: NDArray,
    noise_std: float | Literal["auto"] = "auto",
    blur: float = 0.09,
    *,
    downsample: bool = True,
    mask: ArrayLike | None = None,
) -> NoiseModel:
    """Measure (``"auto"``) or take the sightings' pixel noise and carry it into feature space
    (see :func:`estimate_dof`, Notes). ``X`` is feature vectors ``(n, D)`` (no noise assumed
    under ``"auto"``) or images."""
    arr = np.asarray(X)
    if not (isinstance(noise_std, str) and noise_std == "auto"):
        try:
            sigma = float(noise_std)
        except (TypeError, ValueError) as exc:
            raise InputError(f'noise_std: must be a number or "auto", got {noise_std!r}') from exc
        if not (np.isfinite(sigma) and sigma >= 0):
            raise InputError(f"noise_std: must be finite and >= 0, got {noise_std}")
    else:
        sigma = estimate_noise_std(arr) if arr.ndim > 2 and min(arr.shape[1:3]) >= 3 else 0.0
    if arr.ndim == 2:
        width = arr.shape[1]

        def draw(count: int, seed: int) -> NDArray[np.float64]:
            return np.random.default_rng(seed).standard_normal((count, width)) * sigma

        return NoiseModel(sigma, math.sqrt(2.0 * width) * sigma, draw)
    unit = 1.0 / 255.0 if arr.dtype == np.uint8 else 1.0  # as preprocess_images scales
    shape = arr.shape

    def draw_images(count: int, seed: int) -> NDArray[np.float64]:
        return _noise_features(shape, sigma * unit, blur, downsample, mask, count, seed)

    return NoiseModel(sigma, _noise_floor(shape, sigma * unit, blur, downsample, mask), draw_images)


def neighbours_needed(n_samples: int, n_neighbors: int, noise: NoiseModel) -> int:
    """How many neighbours per sighting :func:`estimate_dof_from_features` reads: ``k``, or
    under noise enough for GRIDE up to ``r_64 / r_32`` and the MLE censored beyond it."""
    k = int(n_neighbors)
    if noise.delta <= 0.0:
        return k
    return min(n_samples - 1, max(k, 2 * MAX_NOISE_RANK, MAX_NOISE_RANK + k - 1))


def _residual_variance_of(
    feats: NDArray, n_neighbors: int, max_dim: int
) -> tuple[NDArray[np.float64], list[str]]:
    """The Isomap residual-variance curve ``1..max_dim`` of the features; on a disconnected
    graph, of its largest component (said in the notes)."""
    try:
        return _isomap(feats, n_neighbors, max_dim)[0], []
    except DisconnectedGraphError as exc:
        note = f"disconnected graph ({exc}); residual variance on the largest component"
        big = _largest_component(exact_neighbours(feats, n_neighbors))
        if big.size <= max(n_neighbors, max_dim) + 1:
            return np.full(max_dim, np.nan), [note]
        # every neighbour of a sample in the component is in it: same graph, restricted
        return _isomap(feats[big], n_neighbors, max_dim)[0], [note]


def _noise_scale(
    dist: NDArray[np.float64], n_neighbors: int, noise: NoiseModel, notes: list[str]
) -> tuple[int, bool]:
    """The neighbour rank ``n1`` at which the ratio estimators clear the noise floor, and
    whether rank :data:`MAX_NOISE_RANK` did clear it; the notes say what was done."""
    delta, sigma = noise.delta, noise.sigma
    big_k = dist.shape[1]
    med = np.median(dist, axis=0)
    max_rank = 1
    while 2 * max_rank <= min(MAX_NOISE_RANK, big_k // 2, big_k - n_neighbors + 1):
        max_rank *= 2
    n1 = _noise_rank(med, delta, max_rank)
    cleared = bool(med[n1 - 1] >= NOISE_MARGIN * delta)
    floor = (
        f"sensor noise sigma {sigma:.3g} -> distance floor {delta:.3g} (median r1 "
        f"{med[0] / delta:.2f} floor); estimators on sqrt(r^2 - floor^2)"
    )
    notes.append(
        f"{floor}, TwoNN as GRIDE r{2 * n1}/r{n1} and the MLE censored below rank {n1}"
        if n1 > 1
        else floor
    )
    if not cleared:
        notes.append(
            f"noise floor not cleared: median r{n1} is {med[n1 - 1] / delta:.2f} floor "
            f"< {NOISE_MARGIN}; estimates unreliable, confidence halved"
        )
    return n1, cleared


def estimate_dof_from_features(
    feats: NDArray,
    residual_variance: ArrayLike,
    noise: NoiseModel,
    *,
    max_dim: int = 6,
    n_neighbors: int = 10,
    neighbours: Neighbours | None = None,
    random_state: int | None = None,
    notes: Sequence[str] = (),
    progress: bool = False,
) -> DofEstimate:
    """:func:`estimate_dof` on products made elsewhere: the sightings' features, the
    residual-variance curve of their Isomap, their noise (:func:`noise_model`) and,
    optionally, their exact neighbours (at least :func:`neighbours_needed` of each), which
    :func:`vcs.discover` computes once for the graph, this estimate and visual querying.

    The local estimators see each distinct sighting once: a duplicate is not only its twin's
    zero first distance but a tie ``r1 = r2`` for every sample near the pair, which TwoNN
    reads as infinite dimension (a slow joint rendered at 32 px repeats whole images). With
    duplicates present the neighbours are therefore searched again among the distinct ones.
    ``progress`` names each stage on a bar (on a terminal only).
    """
    notes = list(notes)
    rv = np.asarray(residual_variance, dtype=np.float64)
    k = int(n_neighbors)
    with stage_bar(_DOF_STAGES, desc="DOF", enabled=progress) as stage:
        stage("distinct sightings")
        distinct = np.unique(feats, axis=0)
        n_dup = len(feats) - len(distinct)
        if n_dup:
            notes.append(f"{n_dup} samples duplicate another; the local estimators see each once")
        if len(distinct) < k + 2:
            raise InputError(f"X: only {len(distinct)} distinct samples for n_neighbors={k}")
        needed = neighbours_needed(len(distinct), k, noise)
        if neighbours is None or n_dup or neighbours.k < needed:
            stage("nearest neighbours")
            neighbours = exact_neighbours(distinct, needed)
            points = distinct
        else:
            points = np.asarray(feats)
        stage("local estimates")
        idx, dist = neighbours.indices[:, :needed], neighbours.distances[:, :needed]
        n1, cleared = _noise_scale(dist, k, noise, notes) if noise.delta > 0.0 else (1, True)
        edge_ratio = _noise_edge_ratio(noise.draw, k + 1) if noise.delta > 0.0 else 0.0
        raw = _local_estimates(points, idx, dist, k, noise.delta, n1, edge_ratio)
        stage("torus reference")
        seed = 0 if random_state is None else int(random_state)
        ref = _torus_reference(len(distinct), k, int(max_dim) + 1, seed)
    return _combine(raw, ref, rv, int(max_dim), n1, cleared, noise, notes)


#: What the DOF estimate does, as its progress bar names it.
_DOF_STAGES = ("distinct sightings", "nearest neighbours", "local estimates", "torus reference")


def _combine(
    raw: dict[str, float],
    ref: dict[str, tuple[float, ...]],
    rv: NDArray[np.float64],
    max_dim: int,
    n1: int,
    cleared: bool,
    noise: NoiseModel,
    notes: list[str],
) -> DofEstimate:
    """The rule (:data:`RULE`): the calibrated local estimates' median, rounded, confirmed or
    questioned by the residual-variance elbow."""
    cal = {name: _calibrate(raw[name], ref[name]) for name in LOCAL_ESTIMATORS}
    # an estimator with nothing to read (every neighbourhood within the noise) has no vote
    usable = {name: v for name, v in cal.items() if np.isfinite(v)}
    notes += [
        f"{name} read nothing above the noise ({raw[name]}); it has no vote"
        for name in LOCAL_ESTIMATORS
        if name not in usable
    ]
    if not usable:
        raise InputError(
            "X: no local estimator could read a dimension; the sightings are lost in their "
            f"noise (sigma {noise.sigma:.3g}). Pass noise_std=0 to read them as they are"
        )
    median = float(np.median(list(usable.values())))
    elbow = residual_variance_elbow(rv) if np.isfinite(rv).all() else None

    # Near a half-integer the lower dimension wins: what bias is left after calibration on
    # images (curvature, saturation, rendering noise) pushes the local estimates up. Once the
    # noise floor has moved TwoNN and the MLE to a coarser rank the bias left runs the other
    # way (the nearest neighbours under noise are those whose noise happened to be small, so
    # sqrt(r^2 - delta^2) comes out short and the ratios long; curvature grows with the
    # scale): measured 0.05-0.25 below the noise-free values on every robot of the sweep, so
    # there the upper dimension wins.
    frac = median - np.floor(median)
    up = n1 > 1
    dof = int(np.floor(median)) + int(frac >= 0.4 if up else frac > 0.6)
    if abs(frac - 0.5) <= 0.1:
        way = "up (noise scale)" if up else "down"
        notes.append(f"median {median:.2f} is near a half-integer; rounded {way}")
    dof = int(np.clip(dof, 1, max_dim))

    # an estimator without a reading counts as one that disagrees completely
    confidence = float(np.mean([max(0.0, 1.0 - abs(usable.get(n, np.inf) - dof)) for n in cal]))
    if elbow is not None and elbow != dof:
        confidence *= 0.8
    if not cleared:
        confidence *= 0.5
    votes = {name: int(np.clip(np.floor(v + 0.5), 1, max_dim)) for name, v in usable.items()}
    if elbow is not None:
        votes["residual_variance"] = elbow
    dissent = {name: v for name, v in votes.items() if v != dof}
    parts = [
        f"{name} {raw[name]:.2f} -> {cal[name]:.2f} (votes {votes.get(name, 'none')})"
        for name in LOCAL_ESTIMATORS
    ]
    if n1 > 1:
        parts[0] = f"twonn (GRIDE r{2 * n1}/r{n1}) " + parts[0][len("twonn ") :]
    rv_text = " ".join(f"{v:.3f}" for v in rv)
    parts.append(f"residual-variance elbow {elbow} (RV {rv_text})")
    if dissent:
        parts.append(
            "disagree with dof="
            + str(dof)
            + ": "
            + ", ".join(f"{k}={v}" for k, v in dissent.items())
        )
    estimates = {**cal, "residual_variance": float(elbow) if elbow is not None else float("nan")}
    return DofEstimate(
        dof=dof,
        residual_variance=rv,
        estimates=estimates,
        raw_estimates=raw,
        confidence=float(np.clip(confidence, 0.0, 1.0)),
        disagreement=bool(dissent),
        evidence="; ".join(parts + notes),
        noise_std=float(noise.sigma),
        noise_floor=float(noise.delta),
        scale=int(n1),
    )
