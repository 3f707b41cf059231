"""vcs: a robot discovers its own configuration space from pictures.

An implementation of "The Baby at One Month: Visuo-motor discovery in the infant robot":
from an unordered set of images of a robot in random poses, with no knowledge of its kinematics
or geometry, discover its degrees of freedom and a low-dimensional Visual Configuration Space
(VCS), learn maps between motor commands and that space, and plan motions on a Visual Roadmap.

The folders follow the paper's pipeline, in the order data flows; a stage imports only the
stages before it:

=================  ==============================================================================
``vcs.sense``      background subtraction and the image features (algorithm 2 step 1, the input
                   of algorithm 1 step 1)
``vcs.space``      the k-NN graph, Isomap, the DOF estimate, the VCS's smoothing (algorithm 1,
                   steps 1-3), and their large-scale variants (landmarks, approximate k-NN, Dask)
``vcs.maps``       the sensorimotor maps f and f^-1, visual querying, visual distinguishability
                   and figure 6 (algorithm 1, steps 4-5)
``vcs.irep``       the i-representation and :func:`discover`: algorithm 1 end to end, its
                   settings and its file
``vcs.plan``       the Visual Roadmap and the local planner (algorithm 2)
``vcs.io``         sightings in and out, the sighting store, safe file reading and writing
``vcs.app``        the command line, the demo of the case studies, the report
``vcs.world``      the simulated robots and cameras: a source of sightings beside the pipeline,
                   used only by ``vcs.app``
=================  ==============================================================================
"""

from typing import TYPE_CHECKING

from vcs import sense, world
from vcs._core import __version__
from vcs._lazy import lazy_names
from vcs.errors import (
    DisconnectedGraphError,
    DofWarning,
    FileFormatError,
    InputError,
    InputTypeError,
    KernelError,
    MissingDependencyError,
    NotFittedError,
    ObstaclePictureWarning,
    PlanningError,
    PlanReason,
    SightingsWarning,
    TooLargeError,
    VcsError,
)
from vcs.io import Sightings
from vcs.irep.settings import DiscoverSettings
from vcs.maps import (
    DistinguishabilityReport,
    JointPeriods,
    QueryBatch,
    QueryResult,
    VisualQuery,
)
from vcs.plan import PictureRoadmap, Reach, RoadmapPath, VisualRoadmap
from vcs.sense import BackgroundSubtractor, pack_masks, segment, segment_obstacle
from vcs.space import (
    DofEstimate,
    Isomap,
    LandmarkIsomap,
    NeighbourhoodGraph,
    estimate_dof,
    smooth_embedding,
)
from vcs.world import Scene, demo_scene, sample

#: The sensing stage under its earlier name (``vcs.sensing``), kept for existing code.
sensing = sense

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
    "refit",
    "joint_fidelity",
    "FidelityReport",
    "DiscoverSettings",
    "IRepresentation",
    "SensorimotorMap",
    "VisualQuery",
    "QueryResult",
    "QueryBatch",
    "DistinguishabilityReport",
    "JointPeriods",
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
    "sense",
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
    "TooLargeError",
    "MissingDependencyError",
    "NotFittedError",
    "PlanningError",
    "PlanReason",
    "ObstaclePictureWarning",
    "DofWarning",
    "SightingsWarning",
]

if TYPE_CHECKING:  # what __getattr__ below provides, for type checkers and IDEs
    from vcs.irep.discovery import discover, refit
    from vcs.irep.fidelity import FidelityReport, joint_fidelity
    from vcs.irep.representation import IRepresentation
    from vcs.maps.figure6 import Figure6Result, figure6
    from vcs.maps.sensorimotor import SensorimotorMap

# The sensorimotor maps need torch, whose import alone costs about 1.3 s and 500 MB: those names
# load on first use (PEP 562), so that `import vcs` stays light when only the VCS is wanted.
_TORCH_BACKED = {
    "discover": "vcs.irep.discovery",
    "refit": "vcs.irep.discovery",
    "joint_fidelity": "vcs.irep.fidelity",
    "FidelityReport": "vcs.irep.fidelity",
    "IRepresentation": "vcs.irep.representation",
    "SensorimotorMap": "vcs.maps.sensorimotor",
    "figure6": "vcs.maps.figure6",
    "Figure6Result": "vcs.maps.figure6",
}


__getattr__, __dir__ = lazy_names("vcs", _TORCH_BACKED, globals())
