"""vcs: a robot discovers its own configuration space from pictures.

An implementation of "The Baby at One Month: Visuo-motor discovery in the infant robot":
from an unordered set of images of a robot in random poses, with no knowledge of its kinematics
or geometry, discover its degrees of freedom and a low-dimensional Visual Configuration Space
(VCS), learn maps between motor commands and that space, and plan motions on a Visual Roadmap.
"""

from vcs._core import __version__
from vcs.errors import (
    DisconnectedGraphError,
    FileFormatError,
    InputError,
    KernelError,
    NotFittedError,
    PlanningError,
    VcsError,
)
from vcs.manifold import Isomap

__all__ = [
    "__version__",
    "Isomap",
    "VcsError",
    "InputError",
    "DisconnectedGraphError",
    "FileFormatError",
    "KernelError",
    "NotFittedError",
    "PlanningError",
]
