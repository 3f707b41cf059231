"""Isomap's coordinates without the harmonics: one coordinate per direction of the manifold.

Classical MDS orders eigenvectors by variance. When one direction of the manifold is much
longer than another (a base joint that sweeps the whole picture beside a short last link),
the long direction's harmonics (``cos 2 theta``-like functions of the same coordinate) carry
more variance than the short direction itself and come first: the first ``d`` coordinates
then describe the long joint twice and the short one not at all. Dsilva, Talmon, Coifman and
Kevrekidis (2018, "Parsimonious representation of nonlinear dynamical systems through
manifold learning", ACHA 44) tell them apart by local linear regression: a harmonic is a
function of the coordinates before it, a new direction is not.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vcs.errors import InputError

__all__ = ["harmonic_residuals", "nonharmonic_axes"]

#: Neighbours of each sample in the local regressions: enough to fit an affine function of a
#: few coordinates with room to spare, few enough to stay local.
_REGRESSION_NEIGHBOURS = 40


def _local_linear_fit(
    inputs: NDArray[np.float64], target: NDArray[np.float64], k: int
) -> NDArray[np.float64]:
    """Leave-one-out local linear regression of ``target`` on ``inputs``: each sample's value
    predicted from its ``k`` nearest other samples in ``inputs`` by a Gaussian-weighted
    affine fit (kernel width the median distance to the ``k``-th neighbour)."""
    n = len(inputs)
    k = min(k, n - 1)
    dist, idx = cKDTree(inputs).query(inputs, k=k + 1)
    dist, idx = dist[:, 1:], idx[:, 1:]
    width = float(np.median(dist[:, -1])) or 1.0
    weight = np.exp(-((dist / width) ** 2))[:, :, None]
    design = np.concatenate([np.ones((n, k, 1)), inputs[idx] - inputs[:, None, :]], axis=2)
    normal = np.einsum("nki,nkj->nij", design * weight, design)
    # A ridge of 1e-9 of the normal matrix's scale keeps degenerate neighbourhoods solvable.
    normal += 1e-9 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(design.shape[2])
    rhs = np.einsum("nki,nk->ni", design * weight, target[idx])
    return np.linalg.solve(normal, rhs[..., None])[:, 0, 0]


def harmonic_residuals(
    embedding: NDArray[np.floating], n_neighbors: int = _REGRESSION_NEIGHBOURS
) -> NDArray[np.float64]:
    """For each coordinate, the share of it that the coordinates before it do not explain.

    Parameters
    ----------
    embedding : ndarray of shape (n_samples, n_coordinates)
        Coordinates in decreasing order of variance (Isomap's).
    n_neighbors : int, default=40
        Neighbours of each local regression.

    Returns
    -------
    ndarray of shape (n_coordinates,)
        ``r_k = |phi_k - LLR(phi_k | phi_0..k-1)| / |phi_k - mean|``: near 1 for a new
        direction, near 0 for a harmonic; ``r_0 = 1``.
    """
    emb = np.asarray(embedding, dtype=np.float64)
    if emb.ndim != 2 or len(emb) < 3:
        raise InputError(f"embedding must be (n_samples >= 3, n_coordinates), got {emb.shape}")
    out = np.ones(emb.shape[1])
    for j in range(1, emb.shape[1]):
        col = emb[:, j]
        spread = float(np.linalg.norm(col - col.mean()))
        if spread == 0.0:
            out[j] = 0.0
            continue
        pred = _local_linear_fit(emb[:, :j], col, n_neighbors)
        out[j] = float(np.linalg.norm(col - pred)) / spread
    return out


def nonharmonic_axes(
    embedding: NDArray[np.floating], n: int, n_neighbors: int = _REGRESSION_NEIGHBOURS
) -> NDArray[np.int64]:
    """The ``n`` coordinates that are most nearly new directions, in their original order.

    The first coordinate always counts (nothing comes before it); the others are ranked by
    :func:`harmonic_residuals`, so that a harmonic of an earlier coordinate gives its place to
    the next coordinate that describes something else.
    """
    emb = np.asarray(embedding, dtype=np.float64)
    if not 1 <= n <= emb.shape[1]:
        raise InputError(f"n must be in 1..{emb.shape[1]}, got {n}")
    residuals = harmonic_residuals(emb, n_neighbors)
    ranked = np.argsort(-residuals, kind="stable")
    return np.sort(ranked[:n]).astype(np.int64)
