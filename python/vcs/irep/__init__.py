"""The i-representation (section IV) and algorithm 1 end to end.

* :mod:`~vcs.irep.representation` -- :class:`IRepresentation`: DOF, VCS, maps, visual
  querying, the neighbourhood graph;
* :mod:`~vcs.irep.discovery` -- :func:`discover`: algorithm 1 from sightings to the
  i-representation, and :func:`refit`;
* :mod:`~vcs.irep.settings` -- :class:`DiscoverSettings`, the settings of algorithm 1;
* :mod:`~vcs.irep.steady_sightings` -- sightings of a drifting camera brought back to one
  before discovery, the frames with something besides the robot in them dropped;
* :mod:`~vcs.irep.fidelity` -- :func:`joint_fidelity`: how precisely pictures locate each
  joint, and whether poses look alike;
* :mod:`~vcs.irep.file_format` -- the i-representation's file, and
  :mod:`~vcs.irep.file_header` -- what its header may say.

The settings import without torch; the rest (the maps) loads it on first use.
"""

from typing import TYPE_CHECKING

from vcs._lazy import lazy_names
from vcs.irep.settings import DiscoverSettings, Segmentation

if TYPE_CHECKING:
    from vcs.irep.discovery import discover, refit
    from vcs.irep.fidelity import FidelityReport, joint_fidelity
    from vcs.irep.representation import IRepresentation

__all__ = [
    "DiscoverSettings",
    "FidelityReport",
    "IRepresentation",
    "Segmentation",
    "discover",
    "joint_fidelity",
    "refit",
]

_TORCH_BACKED = {
    "discover": "vcs.irep.discovery",
    "refit": "vcs.irep.discovery",
    "joint_fidelity": "vcs.irep.fidelity",
    "FidelityReport": "vcs.irep.fidelity",
    "IRepresentation": "vcs.irep.representation",
}


__getattr__, __dir__ = lazy_names("vcs.irep", _TORCH_BACKED, globals())
