"""Sightings from a ROS bag: :func:`read_bag` gives them with the report of how the frames
were paired with the joint states (the reading itself is :mod:`vcs.io.bags`)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import NamedTuple

from vcs.io.bags import BagReport, read_bag_frames
from vcs.io.sightings import Sightings

__all__ = ["BagReading", "read_bag"]


class BagReading(NamedTuple):
    """The sightings read from a bag and the report of how they were paired."""

    sightings: Sightings
    report: BagReport


def read_bag(
    path: str | os.PathLike[str],
    image_topic: str,
    joint_topic: str,
    *,
    joints: Sequence[str] | None = None,
    max_lag: float | None = None,
    camera_name: str | None = None,
    progress: bool = False,
) -> BagReading:
    """Sightings from a ROS bag: each frame of ``image_topic`` with the joint state of
    ``joint_topic`` nearest to it in header time, and the :class:`~vcs.io.bags.BagReport`
    of frames paired, dropped and skipped.

    The parameters, and the errors raised, are those of :func:`vcs.io.bags.read_bag_frames`.
    :meth:`Sightings.from_bag` gives the same sightings without the report.
    """
    read = read_bag_frames(
        path,
        image_topic,
        joint_topic,
        joints=joints,
        max_lag=max_lag,
        camera_name=camera_name,
        progress=progress,
    )
    return BagReading(Sightings.from_bag_frames(read), read.report)
