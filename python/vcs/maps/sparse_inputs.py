"""Pictures as inputs to a net, stored as what differs from the empty scene.

A learner on raw pictures (figure 6's) spends nearly all of its time in the first layer:
a 64 x 64 colour picture is 12288 inputs, and each step multiplies a batch of them by the
layer's weights twice (forward, and for the weights' gradient). Most of those inputs are
the background, the same in every picture: a rendered robot differs from the pixel-wise
median of its sightings in 2-9% of the inputs (the disk 2.3%, the 3-link arm 3.9%, the
carrier 8.7%).

With ``r`` that median, ``mu`` the inputs' mean and ``s`` their scale, a standardised input
is ``(x - mu) / s = S + o`` with ``S = (x - r) / s`` sparse and ``o = (r - mu) / s`` the same
for every picture, so the first layer is exactly

    z = S W + (o W + b),        dL/dW = S^T d + o^T (1^T d),

and only ``S`` is multiplied: 4-10x less time than the dense products on this machine
(disk: 0.41 against 4.3 ms forward, 0.52 against 4.7 ms for the gradient, batch 128 of
12288 inputs). A real camera's noise leaves little sparse; then the dense products are
kept (:func:`sparse_enough`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from vcs._lazy import LazyModule

if TYPE_CHECKING:
    import torch
else:
    torch = LazyModule("torch")

__all__ = ["SparseRows", "sparse_enough"]

#: Inputs below which the dense product is as quick: the first layer is no bottleneck.
_MIN_WIDTH = 1024
#: Share of nonzero inputs above which the sparse products stop paying.
_MAX_DENSITY = 0.2
#: Rows the reference picture is the median of.
_REFERENCE_ROWS = 256


def _reference(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The per-input median of up to ``_REFERENCE_ROWS`` evenly spaced rows: the empty scene
    wherever the robot covers an input in fewer than half of them."""
    step = max(1, len(x) // _REFERENCE_ROWS)
    return np.median(x[::step], axis=0)


def sparse_enough(x: NDArray[np.float64]) -> bool:
    """Whether ``x`` (rows, inputs) is wide and, less its reference, sparse enough for
    :class:`SparseRows` to be quicker than dense products."""
    if x.shape[1] < _MIN_WIDTH:
        return False
    sample = x[:: max(1, len(x) // 64)]
    return float(np.mean(sample != _reference(x))) < _MAX_DENSITY


class SparseRows:
    """Standardised training inputs ``(x - mean) / scale`` kept as a sparse part and an
    offset, with the first layer's two products.

    Parameters
    ----------
    x : ndarray of shape (rows, inputs)
        The raw training inputs.
    mean, scale : ndarray of shape (inputs,)
        Their standardisation.
    """

    def __init__(
        self, x: NDArray[np.float64], mean: NDArray[np.float64], scale: NDArray[np.float64]
    ) -> None:
        self.reference, self.scale = _reference(x), scale
        self.rows = self.encode(x)
        self.offset = torch.as_tensor(((self.reference - mean) / scale).astype(np.float32))[None]

    def encode(self, x: NDArray[np.float64]) -> sp.csr_matrix:
        """The sparse part of other rows (held-out ones), against the same reference."""
        return sp.csr_matrix(((x - self.reference) / self.scale).astype(np.float32))

    def shuffled(self, order: NDArray[np.int64]) -> sp.csr_matrix:
        """The rows in ``order``, for one epoch's batches (slices of it)."""
        return self.rows[order]

    def forward(self, batch: sp.csr_matrix, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """``z = x W + b`` for every map: ``w`` (maps, inputs, units), ``b`` (maps, 1, units);
        returns (maps, rows, units)."""
        out = torch.empty(w.shape[0], batch.shape[0], w.shape[2])
        for i in range(w.shape[0]):
            out[i] = torch.from_numpy(np.asarray(batch @ w[i].numpy()))
        return out.add_(torch.matmul(self.offset, w) + b)

    def weight_gradient(
        self, batch: sp.csr_matrix, d: torch.Tensor, gw: torch.Tensor, gb: torch.Tensor
    ) -> None:
        """Fill ``gw`` = x^T d and ``gb`` = 1^T d from ``d`` (maps, rows, units)."""
        torch.sum(d, dim=1, keepdim=True, out=gb)
        transposed = batch.T.tocsr()
        for i in range(d.shape[0]):
            dense = torch.from_numpy(np.asarray(transposed @ d[i].numpy()))
            gw[i].copy_(dense.addmm_(self.offset.T, gb[i]))
