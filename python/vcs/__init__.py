"""vcs: a robot discovers its own configuration space from pictures.

An implementation of "The Baby at One Month: Visuo-motor discovery in the infant robot":
from an unordered set of images of a robot in random poses, with no knowledge of its kinematics
or geometry, discover its degrees of freedom and a low-dimensional Visual Configuration Space
(VCS), learn maps between motor commands and that space, and plan motions on a Visual Roadmap.

The modules follow the paper: :mod:`vcs.world` (the simulated robots and cameras),
:mod:`vcs.sensing` (background subtraction, silhouettes), :mod:`vcs.manifold` (the VCS:
k-NN graph and Isomap, algorithm 1 steps 1-3), :mod:`vcs.dimension` (degrees of freedom),
:mod:`vcs.maps` (the sensorimotor maps f and f^-1, step 4), :mod:`vcs.query` (visual querying,
step 5), :mod:`vcs.irep` (the i-representation: algorithm 1 end to end, saved and loaded),
:mod:`vcs.figure6` (the paper's figure 6) and :mod:`vcs.roadmap` (the Visual Roadmap,
algorithm 2).
"""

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
from vcs.figure6 import Figure6Result, figure6
from vcs.irep import IRepresentation, discover
from vcs.manifold import Isomap, NeighbourhoodGraph
from vcs.maps import SensorimotorMap
from vcs.query import DistinguishabilityReport, QueryBatch, QueryResult, VisualQuery
from vcs.roadmap import RoadmapPath, VisualRoadmap
from vcs.sensing import BackgroundSubtractor, pack_masks, segment, segment_obstacle
from vcs.world import Scene, Sightings, demo_scene, sample

__all__ = [
    "__version__",
    # the VCS
    "Isomap",
    "NeighbourhoodGraph",
    "estimate_dof",
    "DofEstimate",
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
    "RoadmapPath",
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
