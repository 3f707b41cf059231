"""Motion planning on the Visual Roadmap (algorithm 2).

* :mod:`~vcs.plan.senses` -- how the planner sees: the :class:`Senses` a roadmap consults,
  with the robot at hand (:class:`CameraSenses`) or offline from the sightings alone
  (:class:`NearestSightingSenses`);
* :mod:`~vcs.plan.roadmap` -- the roadmap in silhouettes and commands
  (:class:`MaskRoadmap`, also called :class:`VisualRoadmap`): node deletion by the Visual
  Collision Theorem, the subdivision local planner, Dijkstra (steps 2-3, 5-6);
* :mod:`~vcs.plan.pictures` -- the roadmap of an i-representation, with obstacles, start and
  goal given as pictures (:class:`PictureRoadmap`, steps 1 and 4), wrapping a mask roadmap;
* :mod:`~vcs.plan.distributed` -- an obstacle's node tests in blocks on a Dask cluster.

Algorithm 2 builds on algorithm 1 and never the reverse: this stage imports :mod:`vcs.sense`,
:mod:`vcs.space` and (for types only) :mod:`vcs.irep`, and nothing of :mod:`vcs.app` or
:mod:`vcs.world`; nothing before it imports this stage.
"""

from vcs.plan.pictures import PictureRoadmap, PictureSenses, Workspace
from vcs.plan.roadmap import MaskRoadmap, Reach, RoadmapPath, VisualRoadmap
from vcs.plan.senses import CameraSenses, LocatingSenses, NearestSightingSenses, Senses

__all__ = [
    "MaskRoadmap",
    "VisualRoadmap",
    "PictureRoadmap",
    "RoadmapPath",
    "Reach",
    "Senses",
    "LocatingSenses",
    "CameraSenses",
    "NearestSightingSenses",
    "PictureSenses",
    "Workspace",
]
