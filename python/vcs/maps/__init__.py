"""Between commands and the VCS (algorithm 1, steps 4-5).

* :mod:`~vcs.maps.sensorimotor` -- the MLP maps ``f: q -> v`` and ``f^-1: v -> q`` (step 4);
* :mod:`~vcs.maps.query` -- visual querying: a new picture located by the k-NN
  reconstruction weights of its nearest sightings (step 5);
* :mod:`~vcs.maps.picture_model` -- the robot's picture of itself, ``q -> features``, which
  places a picture between the sightings;
* :mod:`~vcs.maps.distinguishability` -- poses the camera cannot tell apart (figure 3);
* :mod:`~vcs.maps.turns` -- the joints that turn full circles, found from the sightings;
* :mod:`~vcs.maps.figure6` -- the paper's figure 6: learning q from images or from ``v``.

The sensorimotor maps and figure 6 need torch; they load on first use.
"""

from typing import TYPE_CHECKING

from vcs._lazy import lazy_names
from vcs.maps.distinguishability import DistinguishabilityReport, distinguishability
from vcs.maps.query import QueryBatch, QueryResult, VisualQuery
from vcs.maps.turns import JointPeriods, full_turns

if TYPE_CHECKING:
    from vcs.maps.figure6 import Figure6Result, figure6
    from vcs.maps.picture_model import PictureModel
    from vcs.maps.sensorimotor import SensorimotorMap

__all__ = [
    "DistinguishabilityReport",
    "Figure6Result",
    "JointPeriods",
    "PictureModel",
    "QueryBatch",
    "QueryResult",
    "SensorimotorMap",
    "VisualQuery",
    "distinguishability",
    "figure6",
    "full_turns",
]

_TORCH_BACKED = {
    "SensorimotorMap": "vcs.maps.sensorimotor",
    "PictureModel": "vcs.maps.picture_model",
    "figure6": "vcs.maps.figure6",
    "Figure6Result": "vcs.maps.figure6",
}


__getattr__, __dir__ = lazy_names("vcs.maps", _TORCH_BACKED, globals())
