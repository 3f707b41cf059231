"""Tangent smoothing: take the geodesic jitter out of a VCS without bending it.

Isomap's coordinates inherit the error of the graph geodesics it decomposes. Paths on a k-NN
graph zigzag, and how much longer than the true geodesic each one runs varies from node to
node, so ``v`` carries a jitter at the scale of a few neighbourhoods. On the 2-link arm that
jitter, not the manifold learner's global distortion, limits how precisely ``v`` determines
``q``.

Local tangent space alignment (Zhang and Zha, "Principal manifolds and nonlinear dimension
reduction via local tangent space alignment", SIAM J. Sci. Comput. 26, 2004) scores an
embedding ``Y`` by how far each neighbourhood's coordinates are from an affine function of
that neighbourhood's own tangent coordinates, found by PCA of its samples:

    Phi(Y) = sum_i || Y[N_i] W_i ||^2,    W_i = I - G_i G_i^T,

with ``G_i`` the constant vector and the top ``dim`` principal directions of neighbourhood
``N_i``, orthonormalised. ``Phi`` is zero for every embedding that is locally affine in the
samples, so penalising it removes jitter but, unlike a graph Laplacian (which penalises
gradients), never pulls a smooth embedding in at its borders or flattens it. Anchored to
Isomap's coordinates, the smoothed embedding is the solution of one sparse symmetric positive
definite system,

    (I + strength * B) Y = Y_isomap,    B = sum_i S_i W_i S_i^T,

which keeps Isomap's global layout (its lowest-frequency content) and replaces the rest by
what the images say locally. Each neighbourhood's term is weighted by how clearly its samples
span ``dim`` directions (:func:`tangent_confidence`), so neighbourhoods whose tangent plane
is noise leave the embedding alone.

Where the motor commands of the samples are known (the robot's babbling), the tangent plane
need not be guessed from the pictures' spread. A neighbourhood's local PCA is led by its
largest motion: where one joint sweeps the whole picture beside a last link that changes few
pixels, the large joint's curvature outweighs the small joint's motion, the small joint is
left out of the plane, and smoothing along that plane erases it (on the 3-link arm it took
the inverse map's error on the last joint from 4.5% of its range to 5.1%). With ``commands``,
the plane is instead the image change that the neighbourhood's commands explain linearly
(least squares of the features on the commands): every joint the camera sees spans it,
however few pixels it moves, and a joint it does not see adds nothing
(``tangent_alignment_matrix``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.linalg import splu

from vcs._progress import stage_bar
from vcs._validation import check_number, flatten_samples
from vcs.errors import InputError

__all__ = [
    "tangent_alignment_matrix",
    "tangent_confidence",
    "smooth_embedding",
    "CLEAR_TANGENT_RATIO",
]

# Bytes of float64 neighbourhood patches held at once while the local PCAs run.
_PATCH_BYTES = 1 << 26

#: Ratio of a neighbourhood's last tangent variance to its first normal one above which its
#: tangent plane counts in full (:func:`tangent_confidence`). On the built-in robots the
#: median ratio is 41 (disk), 21 (2-link arm), 12 (carrier) and 4.7 (the densely filmed
#: 1-DOF trajectory, whose neighbourhoods are dominated by rendering aliasing).
CLEAR_TANGENT_RATIO = 10.0


def _check_neighbours(neighbours: ArrayLike, n: int) -> NDArray[np.int64]:
    nb = np.asarray(neighbours)
    if nb.ndim != 2 or len(nb) != n:
        raise InputError(f"neighbours must have shape ({n}, k), got {nb.shape}")
    if not np.issubdtype(nb.dtype, np.integer):
        raise InputError(f"neighbours must be integer indices, got dtype {nb.dtype}")
    if nb.size and (nb.min() < 0 or nb.max() >= n):
        raise InputError(f"neighbours must index the {n} samples, got values outside [0, {n})")
    return nb.astype(np.int64, copy=False)


def _check_features(X: ArrayLike) -> NDArray:
    feats, _ = flatten_samples(X)
    if not np.all(np.isfinite(feats)):
        raise InputError("X contains NaN or infinite values")
    return feats


def _check_commands(commands: ArrayLike, n: int) -> NDArray[np.float64]:
    q = np.asarray(commands, dtype=np.float64)
    if q.ndim != 2 or len(q) != n:
        raise InputError(f"commands must have shape ({n}, n_joints), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("commands contain NaN or infinite values")
    return q


def _explained_by(hoods: NDArray[np.float64]) -> NDArray[np.float64]:
    """For each neighbourhood's commands ``(m, n_joints)``, the ``m x m`` projection onto
    the affine functions of them without the constant: applied to the neighbourhood's
    centred features, it keeps the part a linear function of the commands explains."""
    centred = hoods - hoods.mean(axis=1, keepdims=True)
    # An orthonormal basis of each column space; directions the commands barely take
    # (joints that move together, a joint held still) are dropped, not amplified.
    u, sv, _ = np.linalg.svd(centred, full_matrices=False)
    kept = sv > 1e-9 * np.maximum(sv[:, :1], 1e-300)
    u = u * kept[:, None, :]
    return u @ u.transpose(0, 2, 1)


def tangent_confidence(last_tangent: NDArray, first_normal: NDArray) -> NDArray[np.float64]:
    """How much a neighbourhood's tangent plane can be trusted, in [0, 1].

    ``last_tangent`` and ``first_normal`` are the neighbourhood's ``dim``-th and
    ``dim + 1``-th principal variances. A neighbourhood counts in full once the first is
    ``CLEAR_TANGENT_RATIO`` times the second; below that its weight falls with the square of
    the ratio, and a neighbourhood with no spread at all (identical pictures) does not count.
    Where noise or rendering aliasing rivals the motion inside a neighbourhood (a 1-DOF robot
    filmed densely), its principal direction is noise and the alignment would add jitter
    instead of removing it.
    """
    a = np.asarray(last_tangent, dtype=np.float64)
    b = np.asarray(first_normal, dtype=np.float64)
    ratio = np.divide(a, b, out=np.full_like(a, np.inf), where=b > 0)
    return np.where(a > 0, np.minimum(1.0, ratio / CLEAR_TANGENT_RATIO) ** 2, 0.0)


def tangent_alignment_matrix(
    X: ArrayLike, neighbours: ArrayLike, dim: int, commands: ArrayLike | None = None
) -> sp.csr_matrix:
    """The alignment matrix ``B`` of local tangent space alignment.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features) or an image stack (n_samples, H, W[, C])
        The samples the neighbourhoods' tangent planes are estimated from (the features the
        neighbourhood graph was built on).
    neighbours : array-like of int, shape (n_samples, k)
        Each sample's ``k`` nearest neighbours, itself excluded; the neighbourhood ``N_i`` is
        the sample and its neighbours.
    dim : int
        Dimension of the tangent planes: the embedding's.
    commands : array-like of shape (n_samples, n_joints), optional
        The motor commands that produced the samples, each joint scaled to a comparable
        range. Given, each neighbourhood's tangent plane is the leading ``dim`` directions of
        the part of its samples' spread that its commands explain linearly, instead of the
        spread itself (see the module docstring).

    Returns
    -------
    scipy.sparse.csr_matrix of shape (n_samples, n_samples)
        Symmetric positive semi-definite; ``trace(Y^T B Y)`` is the alignment cost of ``Y``,
        each neighbourhood's term weighted by :func:`tangent_confidence`.
    """
    feats = _check_features(X)
    n = len(feats)
    nb = np.column_stack([np.arange(n), _check_neighbours(neighbours, n)])
    m = nb.shape[1]
    if not 1 <= int(dim) < m - 1:
        raise InputError(
            f"tangent smoothing in {dim} dimensions needs at least {int(dim) + 1} neighbours per "
            f"sample (with the sample itself, one more than an affine fit in {dim}-D has "
            f"parameters), got {m - 1}"
        )
    d = int(dim)
    moves = None if commands is None else _check_commands(commands, n)
    local = np.empty((n, m, m))
    chunk = max(1, _PATCH_BYTES // (8 * m * feats.shape[1]))
    for start in range(0, n, chunk):
        patch = feats[nb[start : start + chunk]].astype(np.float64)
        patch -= patch.mean(axis=1, keepdims=True)
        # The patch's Gram matrix has the same leading eigenvectors as its PCA in sample
        # space, at (k+1)^2 instead of n_features^2 cost.
        gram = patch @ patch.transpose(0, 2, 1)
        if moves is not None:
            explained = _explained_by(moves[nb[start : start + chunk]])
            gram = explained @ gram @ explained
        variances, vecs = np.linalg.eigh(gram)
        basis = np.concatenate([np.full((len(patch), m, 1), m**-0.5), vecs[:, :, -d:]], axis=2)
        weight = tangent_confidence(variances[:, -d], variances[:, -d - 1])
        local[start : start + chunk] = weight[:, None, None] * (
            np.eye(m) - basis @ basis.transpose(0, 2, 1)
        )
    rows = np.repeat(nb, m, axis=1).ravel()
    cols = np.tile(nb, (1, m)).ravel()
    # Duplicates (a pair shared by several neighbourhoods) are summed by the conversion.
    return sp.coo_matrix((local.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def smooth_embedding(
    X: ArrayLike,
    embedding: ArrayLike,
    neighbours: ArrayLike,
    strength: float = 100.0,
    *,
    commands: ArrayLike | None = None,
    progress: bool = False,
) -> NDArray[np.float64]:
    """Smooth an embedding along the samples' tangent planes (see the module docstring).

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features) or an image stack (n_samples, H, W[, C])
        The samples (the features the neighbourhood graph was built on).
    embedding : array-like of shape (n_samples, dim) or (n_samples,)
        Their coordinates, e.g. ``Isomap.embedding_``.
    neighbours : array-like of int, shape (n_samples, k)
        Each sample's nearest neighbours, itself excluded (``Isomap.knn_indices_``); ``k``
        must exceed ``dim``.
    strength : float, default=100.0
        Weight of the alignment cost against staying at ``embedding``; 0 returns a copy.
        Frequencies whose alignment cost exceeds about ``1 / strength`` are removed. The
        result changes little across a decade either side of the default on the built-in
        robots, and coordinates that are already locally affine are left as they are at any
        strength.
    commands : array-like of shape (n_samples, n_joints), optional
        The samples' motor commands, each joint scaled to a comparable range: the tangent
        planes are then the image change the commands explain
        (:func:`tangent_alignment_matrix`).
    progress : bool, default=False
        Name each stage on a bar (on a terminal only): at N = 16000 smoothing takes seconds.

    Returns
    -------
    ndarray of float64, the shape of ``embedding``

    Examples
    --------
    >>> import vcs
    >>> from vcs.sense import preprocess_images
    >>> s = vcs.sample(vcs.demo_scene("disk", obstacles=False), 300, seed=0, progress=False)
    >>> X = preprocess_images(s.images)
    >>> iso = vcs.Isomap(n_neighbors=10, n_components=2, geodesics="triangles").fit(X)
    >>> v = vcs.smooth_embedding(X, iso.embedding_, iso.knn_indices_)
    >>> v.shape
    (300, 2)
    """
    Y = np.asarray(embedding, dtype=np.float64)
    flat = Y.ndim == 1
    Y2 = Y[:, None] if flat else Y
    if Y2.ndim != 2 or len(Y2) == 0:
        raise InputError(f"embedding must have shape (n_samples, dim), got {Y.shape}")
    if not np.all(np.isfinite(Y2)):
        raise InputError("embedding contains NaN or infinite values")
    s = check_number("strength", strength, minimum=0.0)
    n_feat = np.shape(X)[0] if np.ndim(X) else 0
    if n_feat != len(Y2):
        raise InputError(f"X ({n_feat} samples) and embedding ({len(Y2)}) must have one row each")
    if s == 0:
        return Y.copy()
    with stage_bar(("tangent planes", "sparse solve"), desc="smoothing", enabled=progress) as stage:
        stage("tangent planes")
        B = tangent_alignment_matrix(X, neighbours, Y2.shape[1], commands)
        stage("sparse solve")
        system = (sp.identity(len(Y2), format="csc") + s * B).tocsc()
        out = splu(system).solve(np.ascontiguousarray(Y2))
    return out[:, 0] if flat else out
