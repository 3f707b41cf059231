"""pybullet's software renderer as the scene's cameras.

Each :class:`~vcs.world.camera.PinholeCamera` becomes a view and a projection matrix for
``getCameraImage`` with ``ER_TINY_RENDERER``, which needs no display or GPU and gives the same
pixels on every machine. The tiny renderer does not antialias, so pictures are drawn
``supersample`` times finer and averaged down (``cv2.INTER_AREA``), as the built-in renderer
does (:mod:`vcs.world.raster`): an edge's pixel then takes the share of the robot it holds, and
pictures change smoothly with the pose, as a real camera's do.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from vcs.errors import InputError
from vcs.world.camera import Camera, PinholeCamera
from vcs.world.urdf.session import Session

__all__ = ["Renderer"]

# Clipping planes (metres from the camera): far enough for a workcell, near enough for a
# camera a few centimetres from a link.
_NEAR, _FAR = 0.02, 50.0


class Renderer:
    """Pictures and segmentation masks of a session's world through fixed pinhole cameras.

    Parameters
    ----------
    session : Session
    cameras : sequence of PinholeCamera
        ``position`` is pybullet's eye, ``look_at`` its target, ``up`` its up vector; ``fov``
        is horizontal, as everywhere in :mod:`vcs.world`.
    supersample : int
        Drawing refinement factor.
    """

    def __init__(self, session: Session, cameras: Sequence[Camera], supersample: int) -> None:
        self._session = session
        self.supersample = int(supersample)
        self._matrices = []
        for cam in cameras:
            if not isinstance(cam, PinholeCamera):
                raise InputError(
                    f"camera {cam.name!r}: a URDF scene takes PinholeCamera, got "
                    f"{type(cam).__name__}"
                )
            h, w = cam.resolution
            # pybullet's field of view is vertical; the horizontal one fixes it through the
            # aspect ratio (square pixels).
            vfov = 2.0 * np.degrees(np.arctan(np.tan(np.radians(cam.fov) / 2.0) * h / w))
            view = session.call("computeViewMatrix", cam.position, cam.look_at, cam.up)
            proj = session.call("computeProjectionMatrixFOV", vfov, w / h, _NEAR, _FAR)
            self._matrices.append((cam.resolution, view, proj))

    def _shot(
        self, index: int, segmentation: bool
    ) -> tuple[NDArray[np.uint8], NDArray[np.int32] | None]:
        """The fine picture, and pybullet's segmentation mask if asked for (unasked, pybullet
        leaves its buffer unwritten: skipping it saves a little of each picture)."""
        (h, w), view, proj = self._matrices[index]
        s = self.supersample
        pb = self._session.pb
        flags = (
            pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
            if segmentation
            else pb.ER_NO_SEGMENTATION_MASK
        )
        _, _, rgba, _, seg = self._session.call(
            "getCameraImage",
            w * s,
            h * s,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=pb.ER_TINY_RENDERER,
            flags=flags,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h * s, w * s, 4)[:, :, :3]
        if not segmentation:
            return rgb, None
        return rgb, np.asarray(seg, dtype=np.int32).reshape(h * s, w * s)

    def colour(self) -> list[NDArray[np.uint8]]:
        """One ``(H, W, 3)`` RGB picture per camera of the world as it stands."""
        out = []
        for index, ((h, w), _, _) in enumerate(self._matrices):
            fine, _ = self._shot(index, segmentation=False)
            if self.supersample == 1:
                out.append(np.ascontiguousarray(fine))
            else:
                out.append(np.asarray(cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA)))
        return out

    def coverage(self, bodies: Sequence[int]) -> list[NDArray[np.float64]]:
        """Per camera, the share ``(H, W)`` of each pixel's sub-pixels that show one of
        ``bodies`` (pybullet's segmentation mask at the fine resolution)."""
        out = []
        ids = np.asarray(list(bodies), dtype=np.int32)
        for index, ((h, w), _, _) in enumerate(self._matrices):
            _, seg = self._shot(index, segmentation=True)
            assert seg is not None
            # Object and link packed as uid + ((link + 1) << 24); -1 where nothing is seen.
            body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
            hit = np.isin(body, ids).astype(np.float64)
            s = self.supersample
            out.append(hit.reshape(h, s, w, s).mean(axis=(1, 3)))
        return out
