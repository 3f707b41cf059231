"""The Visual Roadmap of an i-representation, with obstacles, start and goal given as pictures
(paper, algorithm 2 end to end).

:class:`PictureRoadmap` is a :class:`~vcs.roadmap.VisualRoadmap` whose nodes are the
i-representation's sightings and whose eyes are the user's cameras:

* an obstacle is segmented from pictures of the workspace against the sightings' background
  (:func:`vcs.sensing.segment_obstacle`; several pictures when the robot cannot leave the
  scene);
* while planning, the robot is what differs from the workspace with its obstacles, a picture
  composed from the empty background and the obstacles' pixels;
* a start or goal picture has the obstacles painted out before it is located in the VCS, since
  the sightings never saw them.

Cameras beyond the first (the i-representation's) add views of the same sightings; a node or
an edge is free when it is free in at least one of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._validation import check_choice
from vcs.errors import InputError, PlanningError
from vcs.roadmap import Observe, Reach, RoadmapPath, VisualRoadmap
from vcs.sensing import (
    BackgroundSubtractor,
    median_background,
    paint_out,
    scene_background,
    segment_obstacle,
)

if TYPE_CHECKING:
    from vcs.irep import IRepresentation

__all__ = ["PictureRoadmap"]

# Sightings compared at once when a picture is located among them: bounds the float64
# block to a few tens of MB whatever the number of sightings.
_LOCATE_CHUNK = 512


class PictureRoadmap(VisualRoadmap):
    """A Visual Roadmap on an i-representation's sightings (:meth:`IRepresentation.roadmap`).

    Parameters
    ----------
    irep : IRepresentation
        Its sightings are the nodes, its graph the edges, its querying locates pictures.
    observe : callable or None
        ``q -> images``: moves the robot and returns what each camera sees now, with the
        obstacles, ``(n_cameras, H, W, 3)`` or ``(H, W, 3)`` for one camera. ``None`` plans
        offline, with no robot to move: the local planner then takes the silhouettes of the
        sighting nearest in ``q`` (joint ranges scaled alike), grown by a pixel, for the
        robot's at each checked pose. That is an approximation the paper's planner does not
        make; execute such a plan with care, or re-check it with the robot.
    views : sequence of array-like, optional
        For each camera beyond the i-representation's: the same sightings seen from it,
        ``(N, H, W, 3)`` uint8 in the sightings' order.
    backgrounds : sequence of array-like, optional
        Pictures of the empty workspace from each extra camera; default the median of its view.
    resolution, margin, n_connect
        See :class:`~vcs.roadmap.VisualRoadmap`.
    interpolate : {"q", "v"}
        Edges straight in the commands, or straight in the VCS and mapped back by ``f^-1``
        (for bodies whose commands are constrained, such as a closed chain).
    """

    def __init__(
        self,
        irep: IRepresentation,
        *,
        observe: Observe | None,
        views: Sequence[ArrayLike] = (),
        backgrounds: Sequence[ArrayLike] | None = None,
        resolution: float = 0.02,
        margin: int = 1,
        interpolate: Literal["q", "v"] = "q",
    ) -> None:
        check_choice("interpolate", interpolate, ("q", "v"))
        self.irep = irep
        self._segmentation: dict[str, Any] = irep.segmentation()
        view_images = [irep.images, *(self._view(v, irep, c + 1) for c, v in enumerate(views))]
        if backgrounds is None:
            empties = [irep.background, *(median_background(v) for v in view_images[1:])]
        else:
            if len(backgrounds) != len(views):
                raise InputError(f"{len(backgrounds)} backgrounds for {len(views)} extra views")
            empties = [irep.background, *(np.asarray(b, dtype=np.uint8) for b in backgrounds)]
        self._empty = [self._subtractor(b) for b in empties]
        extra = zip(self._empty[1:], view_images[1:], strict=True)
        masks = [irep.masks, *(sub.transform(images) for sub, images in extra)]
        maps = None
        if interpolate == "v":
            maps = (irep.forward_map.predict, irep.inverse_map.predict)
        self._view_images = view_images
        self._view_masks = masks
        super().__init__(
            irep.q,
            np.stack(masks, axis=1),
            irep.graph,
            observe=observe if observe is not None else self._no_camera,
            segment=self._segment_robot,
            resolution=resolution,
            margin=margin,
            v=irep.v if maps is not None else None,
            maps=maps,
            locate=self._locate,
        )
        self._pictures: dict[int, list[NDArray[np.uint8]]] = {}
        self._obstacle_masks: dict[int, NDArray[np.bool_]] = {}
        self._scene: list[BackgroundSubtractor] = list(self._empty)
        self.offline = observe is None
        if self.offline:
            span = np.ptp(irep.q, axis=0)
            self._q_scale = 1.0 / np.where(span > 0, span, 1.0)
            grow = np.ones((3, 3), np.uint8)
            stacked = np.stack(masks, axis=1)
            self._grown = np.stack(
                [[cv2.dilate(m.view(np.uint8), grow) > 0 for m in node] for node in stacked]
            )

    @staticmethod
    def _no_camera(q: NDArray[np.float64]) -> NDArray[np.uint8]:
        raise PlanningError("this roadmap plans offline: it has no camera to observe with")

    def _look(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        if not self.offline:
            return super()._look(q)
        nearest = np.argmin(np.sum(((self.q - q) * self._q_scale) ** 2, axis=1))
        return self._grown[nearest]

    @staticmethod
    def _view(images: ArrayLike, irep: IRepresentation, camera: int) -> NDArray[np.uint8]:
        arr = np.asarray(images)
        if arr.dtype != np.uint8 or arr.ndim != 4 or len(arr) != irep.n_sightings:
            raise InputError(
                f"view of camera {camera} must be ({irep.n_sightings}, H, W, 3) uint8 (one "
                f"image per sighting), got {arr.dtype} {arr.shape}"
            )
        if arr.shape[1:] != irep.image_shape:
            raise InputError(
                f"every camera must share the sightings' image size {irep.image_shape}; "
                f"camera {camera} has {arr.shape[1:]}"
            )
        return arr

    def _subtractor(self, background: ArrayLike) -> BackgroundSubtractor:
        return BackgroundSubtractor(**self._segmentation).fit(background)

    # -- obstacles from pictures -----------------------------------------------------------

    def _per_camera(self, images: ArrayLike | Sequence[ArrayLike]) -> list[NDArray[np.uint8]]:
        """One camera: an image or a stack of them; several: a sequence, one per camera."""
        per_camera = (
            (images,) if self.n_cameras == 1 and not isinstance(images, list | tuple) else images
        )
        if not isinstance(per_camera, list | tuple) or len(per_camera) != self.n_cameras:
            raise InputError(
                f"give one obstacle picture (or stack of pictures) per camera: this roadmap "
                f"has {self.n_cameras} cameras"
            )
        out = []
        for c, img in enumerate(per_camera):
            arr = np.asarray(img)
            if arr.dtype != np.uint8 or arr.shape[-3:] != self.irep.image_shape:
                raise InputError(
                    f"obstacle picture of camera {c} must be uint8 of shape "
                    f"{self.irep.image_shape} (or a stack of them), got {arr.dtype} {arr.shape}"
                )
            out.append(arr)
        return out

    def add_obstacle_picture(self, images: ArrayLike | Sequence[ArrayLike]) -> int:
        """Add the obstacles seen in pictures of the workspace (algorithm 2, steps 1-2).

        Parameters
        ----------
        images : array-like or sequence of array-like
            Per camera, one picture ``(H, W, 3)`` without the robot, or several
            ``(M, H, W, 3)`` with the robot moved between them. With one camera the array
            itself may be given.

        Returns
        -------
        int
            The obstacle's id, for :meth:`remove_obstacle` and :meth:`move_obstacle_picture`.
        """
        pictures = self._per_camera(images)
        masks = np.stack([self._segment_obstacle(p, c) for c, p in enumerate(pictures)])
        oid = self.add_obstacle(masks)
        self._pictures[oid] = pictures
        self._obstacle_masks[oid] = masks
        self._recompose()
        return oid

    def _segment_obstacle(self, pictures: NDArray[np.uint8], camera: int) -> NDArray[np.bool_]:
        """What stays foreground in every picture, less what the robot explains in all.

        A pixel that the robot covers in every picture is foreground in all of them too; with
        the robot's base fixed, the pixels beside it can be such. Each picture's robot is
        found as its nearest sighting (the obstacle painted out of both), and a pixel that
        sighting's silhouette, grown by a pixel, covers in every picture is the robot's.
        """
        empty = self._empty[camera]
        stays = segment_obstacle(pictures, empty)
        if pictures.ndim == 3:
            return stays  # one picture, taken without the robot
        nearest = _nearest_outside(pictures, self._view_images[camera], stays)
        kernel = np.ones((3, 3), np.uint8)
        masks = self._view_masks[camera]
        robot = np.stack([cv2.dilate(masks[i].view(np.uint8), kernel) > 0 for i in nearest])
        return stays & ~robot.all(axis=0)

    def remove_obstacle(self, oid: int) -> None:
        super().remove_obstacle(oid)
        self._pictures.pop(oid, None)
        self._obstacle_masks.pop(oid, None)
        self._recompose()

    def move_obstacle_picture(self, oid: int, images: ArrayLike | Sequence[ArrayLike]) -> int:
        """The obstacle ``oid`` moved: replace it by what these pictures show."""
        self.remove_obstacle(oid)
        return self.add_obstacle_picture(images)

    def _recompose(self) -> None:
        """The workspace with the current obstacles and without the robot, per camera."""
        scenes = []
        for c, empty in enumerate(self._empty):
            picture = empty.background_
            for oid, pictures in self._pictures.items():
                picture = scene_background(picture, pictures[c], self._obstacle_masks[oid][c])
            scenes.append(self._subtractor(picture))
        self._scene = scenes

    def _segment_robot(self, images: NDArray[np.uint8]) -> NDArray[np.bool_]:
        # A start picture may come from the first camera alone: segment the views given.
        return np.stack([s.transform(i) for s, i in zip(self._scene, images, strict=False)])

    # -- plans with their VCS coordinates ------------------------------------------------------

    def plan(self, start: ArrayLike, goal: ArrayLike, **kwargs: Any) -> RoadmapPath:
        """:meth:`VisualRoadmap.plan`, with the via-points also in the VCS (``path.v``)."""
        return self._with_v(super().plan(start, goal, **kwargs))

    def reach(self, start: ArrayLike, target_masks: ArrayLike, **kwargs: Any) -> Reach:
        """:meth:`VisualRoadmap.reach`, with the via-points also in the VCS."""
        found = super().reach(start, target_masks, **kwargs)
        return dataclasses.replace(found, path=self._with_v(found.path))

    def _with_v(self, path: RoadmapPath) -> RoadmapPath:
        return dataclasses.replace(path, v=self.irep.forward_map.predict(path.q))

    # -- start and goal from pictures -----------------------------------------------------------

    def _locate(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A picture of the robot (the first camera's, or one per camera) to ``(q, v)``."""
        shape = self.irep.image_shape
        if image.shape == shape:
            views = image[None]
        elif image.shape == (self.n_cameras, *shape):
            views = image
        else:
            raise InputError(
                f"a start or goal picture must be {shape} (the first camera) or "
                f"({self.n_cameras}, *{shape}) (every camera), got {image.shape}"
            )
        robot = self._segment_robot(views)
        if not robot.any():
            raise PlanningError(
                "the robot is not visible in the picture: hidden by an obstacle, or out of view"
            )
        if self._obstacles and not self._masks_free_in(robot, range(len(views))):
            raise PlanningError(
                "the pictured pose overlaps an obstacle in every view it was pictured in"
            )
        obstacle = np.zeros(shape[:2], dtype=bool)
        for masks in self._obstacle_masks.values():
            obstacle |= masks[0]
        # Paint out the obstacle but not the robot where it passes over it: the sightings
        # never saw the obstacle, and a robot pixel is what locates the pose.
        clean = paint_out(views[0], obstacle & ~robot[0], self._empty[0].background_)
        found = self.irep.query(clean)
        if not found.known:
            raise PlanningError(
                f"the pictured pose is outside the sighted space: its query residual is "
                f"{found.residual:.2f}, above the threshold {self.irep.querier.threshold_:.2f}"
            )
        # The neighbours' commands under the query weights, not f^-1(v): as accurate where
        # the VCS is good, and still right where the embedding folds a joint away.
        return found.q_local, found.v


def _nearest_outside(
    pictures: NDArray[np.uint8], sightings: NDArray[np.uint8], covered: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """For each picture, the sighting nearest to it on the pixels outside ``covered``, ties
    to the smaller index.

    This is the nearest sighting once the obstacle (``covered``) is painted out of both, as
    painting makes them equal there, without painting a copy of every sighting. Squared
    distances of 8-bit pixels are integers below 2^53, exact in float64, so the chunked
    products give the same neighbour as any exact search.
    """
    channels = pictures.shape[-1] if pictures.ndim == 4 else 1
    columns = np.flatnonzero(np.repeat(~covered.reshape(-1), channels))
    p = pictures.reshape(len(pictures), -1)[:, columns].astype(np.float64)
    p_sq = np.einsum("ij,ij->i", p, p)
    flat = sightings.reshape(len(sightings), -1)
    best = np.full(len(p), np.inf)
    nearest = np.zeros(len(p), dtype=np.int64)
    for s in range(0, len(flat), _LOCATE_CHUNK):
        block = flat[s : s + _LOCATE_CHUNK][:, columns].astype(np.float64)
        sq = p_sq[:, None] + np.einsum("ij,ij->i", block, block)[None] - 2.0 * (p @ block.T)
        j = np.argmin(sq, axis=1)  # the first of equals: the smaller index
        d = sq[np.arange(len(p)), j]
        better = d < best  # strictly: an earlier chunk keeps its ties
        best[better], nearest[better] = d[better], s + j[better]
    return nearest
