"""vcs: a robot discovers its own configuration space from pictures.

An implementation of "The Baby at One Month: Visuo-motor discovery in the infant robot":
from an unordered set of images of a robot in random poses, with no knowledge of its kinematics
or geometry, discover its degrees of freedom and a low-dimensional Visual Configuration Space
(VCS), learn maps between motor commands and that space, and plan motions on a Visual Roadmap.

The modules follow the paper: :mod:`vcs.world` (the simulated robots and cameras),
:mod:`vcs.sensing` (background subtraction, silhouettes), :mod:`vcs.manifold` (the VCS:
k-NN graph and Isomap, algorithm 1 steps 1-3), :mod:`vcs.dimension` (degrees of freedom).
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
from vcs.manifold import Isomap, NeighbourhoodGraph
from vcs.sensing import BackgroundSubtractor, pack_masks, segment, segment_obstacle
from vcs.world import Scene, Sightings, demo_scene, sample

__all__ = [
    "__version__",
    # the VCS
    "Isomap",
    "NeighbourhoodGraph",
    "estimate_dof",
    "DofEstimate",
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
