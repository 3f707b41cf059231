"""The Visual Configuration Space (algorithm 1, steps 1-3).

* :mod:`~vcs.space.graph` -- the k-NN graph on image distance and its geodesics (step 1);
* :mod:`~vcs.space.isomap` -- Isomap and its residual-variance curve (steps 2-3);
* :mod:`~vcs.space.dimension` -- the degrees of freedom read off that curve and local
  estimators (step 2);
* :mod:`~vcs.space.smoothing` -- the VCS's tangent smoothing (beyond the paper);
* for many sightings: :mod:`~vcs.space.landmark` (Landmark Isomap),
  :mod:`~vcs.space.approx_knn` (approximate k-NN) and :mod:`~vcs.space.distributed` (the
  graph and the geodesics in blocks on a Dask cluster).
"""

from vcs.space.dimension import DofEstimate, estimate_dof
from vcs.space.graph import Geodesics, KnnGraph, NeighbourhoodGraph, knn_graph
from vcs.space.isomap import GraphEmbedding, Isomap
from vcs.space.landmark import LandmarkIsomap
from vcs.space.smoothing import smooth_embedding

__all__ = [
    "DofEstimate",
    "Geodesics",
    "GraphEmbedding",
    "Isomap",
    "KnnGraph",
    "LandmarkIsomap",
    "NeighbourhoodGraph",
    "estimate_dof",
    "knn_graph",
    "smooth_embedding",
]
