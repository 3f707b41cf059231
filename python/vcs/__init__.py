"""vcs: a robot discovers its own configuration space from pictures.

An implementation of "The Baby at One Month: Visuo-motor discovery in the infant robot":
from an unordered set of images of a robot in random poses, with no knowledge of its kinematics
or geometry, discover its degrees of freedom and a low-dimensional Visual Configuration Space
(VCS), learn maps between motor commands and that space, and plan motions on a Visual Roadmap.

The modules follow the paper: :mod:`vcs.world` (the simulated robots and cameras),
:mod:`vcs.sensing` (background subtraction, silhouettes), :mod:`vcs.manifold` (the VCS:
k-NN graph and Isomap, algorithm 1 steps 1-3), :mod:`vcs.smoothing` (the VCS's tangent
smoothing), :mod:`vcs.dimension` (degrees of freedom),
:mod:`vcs.maps` (the sensorimotor maps f and f^-1, step 4), :mod:`vcs.query` (visual querying,
step 5), :mod:`vcs.irep` (the i-representation: algorithm 1 end to end, saved and loaded),
:mod:`vcs.figure6` (the paper's figure 6) and :mod:`vcs.roadmap` (the Visual Roadmap,
algorithm 2).
"""

from typing import TYPE_CHECKING

from vcs import sensing, world
from vcs._core import __version__
from vcs.dimension import DofEstimate, estimate_dof
from vcs.errors import (
    DisconnectedGraphError,
    FileFormatError,
    InputError,
    InputTypeError,
    KernelError,
    NotFittedError,
    PlanningError,
    VcsError,
)
from vcs.landmark import LandmarkIsomap
from vcs.manifold import Isomap, NeighbourhoodGraph
from vcs.query import DistinguishabilityReport, QueryBatch, QueryResult, VisualQuery
from vcs.roadmap import Reach, RoadmapPath, VisualRoadmap
from vcs.sensing import BackgroundSubtractor, pack_masks, segment, segment_obstacle
from vcs.smoothing import smooth_embedding
from vcs.visual_planning import PictureRoadmap
from vcs.world import Scene, Sightings, demo_scene, sample

__all__ = [
    "__version__",
    # the VCS
    "Isomap",
    "LandmarkIsomap",
    "NeighbourhoodGraph",
    "estimate_dof",
    "DofEstimate",
    "smooth_embedding",
    # the i-representation: maps, querying, figure 6
    "discover",
    "IRepresentation",
    "SensorimotorMap",
    "VisualQuery",
    "QueryResult",
    "QueryBatch",
    "DistinguishabilityReport",
    "figure6",
    "Figure6Result",
    # the Visual Roadmap
    "VisualRoadmap",
    "PictureRoadmap",
    "RoadmapPath",
    "Reach",
    # the world and the camera
    "world",
    "Scene",
    "Sightings",
    "demo_scene",
    "sample",
    # sensing
    "sensing",
    "BackgroundSubtractor",
    "segment",
    "segment_obstacle",
    "pack_masks",
    # errors
    "VcsError",
    "InputError",
    "InputTypeError",
    "DisconnectedGraphError",
    "FileFormatError",
    "KernelError",
    "NotFittedError",
    "PlanningError",
]

if TYPE_CHECKING:  # what __getattr__ below provides, for type checkers and IDEs
    from vcs.figure6 import Figure6Result, figure6
    from vcs.irep import IRepresentation, discover
    from vcs.maps import SensorimotorMap

# The sensorimotor maps need torch, whose import alone costs about 1.3 s and 500 MB: those names
# load on first use (PEP 562), so that `import vcs` stays light when only the VCS is wanted.
_TORCH_BACKED = {
    "discover": "vcs.irep",
    "IRepresentation": "vcs.irep",
    "SensorimotorMap": "vcs.maps",
    "figure6": "vcs.figure6",
    "Figure6Result": "vcs.figure6",
}


def __getattr__(name: str) -> object:
    if name in _TORCH_BACKED:
        import importlib

        value = getattr(importlib.import_module(_TORCH_BACKED[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vcs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_TORCH_BACKED))
