"""Files: sightings in and out, the sighting store, and the safe reading they share.

* :mod:`~vcs.io.sightings` -- :class:`Sightings`: images and commands, from a folder, a video
  or a file;
* :mod:`~vcs.io.bags` -- a ROS bag's frames paired with its joint states (needs the ``ros``
  extra), with :mod:`~vcs.io.ros_images` decoding the frames; :mod:`~vcs.io.bag_sightings`
  -- :func:`read_bag`, the sightings of a bag and how they were paired; a stranger's bag is
  checked before rosbags reads it (:mod:`~vcs.io.bag_source`: its files, the expansion of
  its compressed chunks and messages, its checksums and message types, in the ``bag_*``
  modules);
* :mod:`~vcs.io.store` -- :class:`SightingStore`: many sightings on disk, in chunks, with
  its metadata (:mod:`~vcs.io.store_meta`) and block checksums
  (:mod:`~vcs.io.store_checksums`);
* :mod:`~vcs.io.untrusted` -- what every reader does first with a file from a stranger
  (regular files only, capped reads, guarded JSON, the memory budget);
* :mod:`~vcs.io.safe_npz` -- reading ``.npz`` archives from strangers without trusting them;
* :mod:`~vcs.io.images` -- reading one picture from a stranger's file;
* :mod:`~vcs.io.atomic` -- writing so that a crash never leaves a half-written file, and
  sweeping the temporaries of killed saves;
* :mod:`~vcs.io.figures` -- figures written as PNG.
"""

from vcs.io.bag_sightings import BagReading, read_bag
from vcs.io.bags import BagReport
from vcs.io.sightings import Sightings, read_q_csv
from vcs.io.store import SightingStore

__all__ = ["BagReading", "BagReport", "SightingStore", "Sightings", "read_bag", "read_q_csv"]
