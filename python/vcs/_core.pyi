"""Type stubs of the Rust extension ``vcs._core`` (kept honest by ``python -m mypy.stubtest``).

Arrays must be C-contiguous and of the dtype shown; the Python layer (``vcs.space.isomap``,
``vcs.sense.segmentation``) converts and validates before calling these.
"""

from typing import final

import numpy as np
from numpy.typing import NDArray

__version__: str
__all__ = [
    "__version__",
    "Counter",
    "centre_varying",
    "classical_mds",
    "closest_pairs_between_components",
    "double_centre",
    "exact_byte_kernel",
    "foreground_u8",
    "graph_components",
    "graph_from_edges",
    "knn",
    "knn_query",
    "median_u8",
    "overlap_any",
    "pack_masks",
    "residual_variance",
    "shortest_paths",
    "top_eigenpairs",
]

def knn(
    x: NDArray[np.uint8] | NDArray[np.float32], n_neighbors: int, block: int = 384
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Exact k nearest neighbours of every row, itself excluded; uint8 rows take exact integer
    distances where the CPU allows. Other dtypes raise InputError."""

def exact_byte_kernel() -> bool:
    """Whether the exact 8-bit kernel (AVX-512 VNNI) runs on this CPU.

    Exposed so that the tests can tell which path ``knn`` takes on uint8 samples (the integer
    kernel or the float32 fallback) and hold it to that path's tolerance.
    """

def knn_query(
    queries: NDArray[np.float32], data: NDArray[np.float32], n_neighbors: int, block: int = 384
) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...
def graph_from_edges(
    n: int, rows: NDArray[np.int64], cols: NDArray[np.int64], weights: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]: ...
def graph_components(
    indptr: NDArray[np.int64], indices: NDArray[np.int64], weights: NDArray[np.float64]
) -> NDArray[np.int64]: ...
def closest_pairs_between_components(
    x: NDArray[np.float32], labels: NDArray[np.int64], block: int = 384
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]: ...
def shortest_paths(
    indptr: NDArray[np.int64],
    indices: NDArray[np.int64],
    weights: NDArray[np.float64],
    sources: NDArray[np.int64] | None = None,
    through_triangles: bool = False,
    counter: Counter | None = None,
) -> NDArray[np.float64]: ...

@final
class Counter:
    """A count a kernel adds to while it runs without the GIL (rows of a geodesic search)."""

    def __init__(self) -> None: ...
    @property
    def value(self) -> int: ...

def double_centre(
    g: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Double centring of -1/2 G**2: (B, column means of K, grand mean of K).

    Exposed so that the tests can compare the explicit B (the dense path of ``classical_mds``,
    which returns only its eigenpairs) with scikit-learn's ``KernelCenterer`` entry by entry.
    """

def top_eigenpairs(
    b: NDArray[np.float64], n_components: int, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``n_components`` largest eigenpairs of a symmetric matrix (values descending).

    Exposed so that the tests can compare the block Krylov eigensolver with
    ``numpy.linalg.eigh`` directly, on matrices of both signs that no distance matrix gives.
    """

def classical_mds(
    g: NDArray[np.float64], n_components: int, seed: int = 0
) -> tuple[
    NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float
]: ...
def centre_varying(
    x: NDArray[np.uint8] | NDArray[np.float32] | NDArray[np.float64],
) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.int64]]: ...
def residual_variance(
    g: NDArray[np.float64], embedding: NDArray[np.float64]
) -> NDArray[np.float64]: ...
def pack_masks(masks: NDArray[np.uint8]) -> NDArray[np.uint64]: ...
def median_u8(stack: NDArray[np.uint8]) -> NDArray[np.uint8]: ...
def foreground_u8(
    images: NDArray[np.uint8], background: NDArray[np.uint8], threshold: float
) -> NDArray[np.bool_]: ...
def overlap_any(nodes: NDArray[np.uint64], obstacles: NDArray[np.uint64]) -> NDArray[np.bool_]: ...
