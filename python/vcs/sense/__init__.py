"""Sensing: what the camera gives the rest of the pipeline.

* :mod:`~vcs.sense.segmentation` -- background subtraction: the robot's and the obstacle's
  silhouettes (algorithm 2, step 1);
* :mod:`~vcs.sense.masks` -- silhouettes packed into bitmasks for the overlap tests;
* :mod:`~vcs.sense.features` -- the image features the neighbourhood graph, the DOF estimate
  and visual querying compare (algorithm 1, step 1), and the camera's noise;
* :mod:`~vcs.sense.camera_model` -- a later picture brought back to the sightings' camera;
* :mod:`~vcs.sense.jpeg` -- a JPEG's quality read back, and the colour it bleeds;
* :mod:`~vcs.sense.quiet` -- the floor's noise kept out of the features.
"""

from vcs.sense.features import estimate_noise_std, preprocess_images
from vcs.sense.masks import pack_masks, unpack_masks
from vcs.sense.segmentation import (
    BackgroundSubtractor,
    median_background,
    paint_out,
    scene_background,
    segment,
    segment_obstacle,
)

__all__ = [
    "BackgroundSubtractor",
    "estimate_noise_std",
    "median_background",
    "pack_masks",
    "paint_out",
    "preprocess_images",
    "scene_background",
    "segment",
    "segment_obstacle",
    "unpack_masks",
]
