"""The Visual Roadmap of an i-representation, with obstacles, start and goal given as pictures
(paper, algorithm 2 end to end).

:class:`PictureRoadmap` wraps a :class:`~vcs.plan.roadmap.MaskRoadmap` whose nodes are the
i-representation's sightings and whose senses are the user's cameras:

* an obstacle is segmented from pictures of the workspace against the sightings' background
  (:func:`vcs.sense.segmentation.segment_obstacle`; several pictures when the robot cannot
  leave the scene);
* while planning, the robot is what differs from the workspace with its obstacles, a picture
  composed from the empty background and the obstacles' pixels;
* a start or goal picture has the obstacles painted out before it is located in the VCS, since
  the sightings never saw them.

Three parts, each with one job:

* :class:`Workspace` -- what the cameras see without the robot: per camera, the sightings seen
  from it, their silhouettes, the empty workspace, and the obstacles pictured in it (the one
  record of each obstacle's pictures and silhouettes);
* :class:`PictureSenses` -- the roadmap's senses: a look at the robot at a command (the robot
  at hand, :class:`~vcs.plan.senses.CameraSenses`, or offline,
  :class:`~vcs.plan.senses.NearestSightingSenses`), and the reading of pictures of the robot;
* :class:`PictureRoadmap` -- the mask roadmap on the sightings, fed obstacles from pictures.

Cameras beyond the first (the i-representation's) add views of the same sightings; a node or
an edge is free when it is free in at least one of them.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal, TypeAlias

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import joint_span
from vcs._validation import check_choice, check_images, check_number
from vcs.errors import InputError, ObstaclePictureWarning, PlanningError, PlanReason
from vcs.maps.picture_model import MISFIT
from vcs.maps.query import LOCATE_TOLERANCE
from vcs.plan.roadmap import _NODE_PICTURES, MaskRoadmap, Reach, RoadmapPath
from vcs.plan.senses import CameraSenses, NearestSightingSenses, Observe, Senses
from vcs.sense.camera_model import REMEDY, CameraModel, Correction
from vcs.sense.jpeg import drop_colour_bleed
from vcs.sense.masks import dilate_masks
from vcs.sense.segmentation import (
    BackgroundSubtractor,
    drop_speckle,
    median_background,
    paint_out,
    scene_background,
)

if TYPE_CHECKING:
    from vcs.irep.representation import IRepresentation

__all__ = [
    "LOCATE_TOLERANCE",
    "LocatedPose",
    "PictureRoadmap",
    "PictureSenses",
    "Workspace",
    "PicturedObstacle",
]

#: Pictures of obstacles: with one camera an ``(H, W, 3)`` picture without the robot, or
#: ``(M, H, W, 3)`` with the robot moved between them; with several, a list or tuple of
#: these, one per camera.
ObstaclePictures: TypeAlias = ArrayLike | Sequence[ArrayLike]

# Sightings compared at once when a picture is located among them: bounds the float64
# block to a few tens of MB whatever the number of sightings.
_LOCATE_CHUNK = 512


@dataclass(frozen=True)
class PicturedObstacle:
    """An obstacle as the cameras saw it.

    Attributes
    ----------
    pictures : tuple of ndarray
        Per camera, the picture ``(H, W, 3)`` or pictures ``(M, H, W, 3)`` it was segmented
        from, brought back to the sightings' camera (:meth:`Workspace.correct`).
    masks : ndarray of shape (n_cameras, H, W), bool
        Its silhouette in each camera.
    """

    pictures: tuple[NDArray[np.uint8], ...]
    masks: NDArray[np.bool_]


class Workspace:
    """What the cameras see without the robot: the sightings from every camera, the empty
    workspace, and the obstacles pictured in it.

    Parameters
    ----------
    irep : IRepresentation
        Its sightings, silhouettes and background are the first camera's.
    views : sequence of array-like, optional
        For each camera beyond the i-representation's: the same sightings seen from it,
        ``(N, H, W, 3)`` uint8 in the sightings' order.
    backgrounds : sequence of array-like, optional
        Pictures of the empty workspace from each extra camera; default the median of its
        view.

    Attributes
    ----------
    images : list of ndarray
        Per camera, the sightings seen from it, ``(N, H, W, 3)`` uint8.
    masks : ndarray of shape (N, n_cameras, H, W), bool
        The robot's silhouette in every sighting and camera (the first camera's are the
        i-representation's; the others' are segmented with its settings).
    """

    def __init__(
        self,
        irep: IRepresentation,
        views: Sequence[ArrayLike] = (),
        backgrounds: Sequence[ArrayLike] | None = None,
    ) -> None:
        self.irep = irep
        self.images = [irep.images, *(self._view(v, c + 1) for c, v in enumerate(views))]
        if backgrounds is None:
            empties = [irep.background, *(median_background(v) for v in self.images[1:])]
        else:
            if len(backgrounds) != len(views):
                raise InputError(f"{len(backgrounds)} backgrounds for {len(views)} extra views")
            empties = [irep.background, *(np.asarray(b, dtype=np.uint8) for b in backgrounds)]
        self._empty = [irep.subtractor(b) for b in empties]
        extra = zip(self._empty[1:], self.images[1:], strict=True)
        per_camera = [np.asarray(irep.masks, dtype=bool), *(sub.transform(i) for sub, i in extra)]
        # One camera: a view of the i-representation's masks, not a copy.
        self.masks = per_camera[0][:, None] if len(per_camera) == 1 else np.stack(per_camera, 1)
        self._obstacles: dict[int, PicturedObstacle] = {}
        self._scene: list[BackgroundSubtractor] = list(self._empty)
        self._robot_share: dict[int, NDArray[np.float64]] = {}
        self._cameras: dict[int, CameraModel] = {}

    def _view(self, images: ArrayLike, camera: int) -> NDArray[np.uint8]:
        irep = self.irep
        arr = check_images(images, f"view of camera {camera}", shape=irep.image_shape)
        if len(arr) != irep.n_sightings:
            raise InputError(
                f"view of camera {camera} must hold one image per sighting "
                f"({irep.n_sightings}), got {len(arr)}"
            )
        return arr

    @property
    def n_cameras(self) -> int:
        """The cameras: the i-representation's and the extra views'."""
        return len(self.images)

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)`` of every camera's pictures."""
        return self.irep.image_shape

    @property
    def mask_shape(self) -> tuple[int, int]:
        """``(H, W)`` of every silhouette."""
        return self.image_shape[0], self.image_shape[1]

    def background(self, camera: int = 0) -> NDArray[np.uint8]:
        """The empty workspace as ``camera`` sees it, ``(H, W, 3)`` uint8."""
        return np.asarray(self._empty[camera].background_, dtype=np.uint8)

    # -- obstacles ------------------------------------------------------------------------

    @property
    def obstacles(self) -> Mapping[int, PicturedObstacle]:
        """The obstacles pictured, by the roadmap's id (read-only)."""
        return MappingProxyType(self._obstacles)

    def per_camera(self, images: ObstaclePictures) -> tuple[NDArray[np.uint8], ...]:
        """Obstacle pictures, one entry per camera. One camera: an image or a stack of them;
        several: a list or tuple of these, one per camera."""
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
            # One picture (taken without the robot) stays one; a stack, a stack.
            check_images(
                img, f"obstacle picture of camera {c}", shape=self.image_shape, single=True
            )
            out.append(np.asarray(img))
        return tuple(out)

    def segment_obstacle(self, pictures: Sequence[NDArray[np.uint8]]) -> NDArray[np.bool_]:
        """The obstacle's silhouette in each camera, ``(n_cameras, H, W)`` bool, from
        :meth:`per_camera`'s pictures.

        With several pictures per camera the robot may stand in them: the obstacle is what
        stays foreground in every picture, less what the robot explains in all. A pixel that
        the robot covers in every picture is foreground in all of them too; with the robot's
        base fixed, the pixels beside it can be such. Each picture's robot is found as its
        nearest sighting (the obstacle painted out of both), and a pixel that sighting's
        silhouette, grown by a pixel, covers in every picture is the robot's.
        """
        return np.stack([self._segment_obstacle(p, c) for c, p in enumerate(pictures)])

    # -- the cameras as the sightings saw them -------------------------------------------

    def camera(self, camera: int = 0) -> CameraModel:
        """The sightings' ``camera`` (:class:`~vcs.sense.camera_model.CameraModel`): every
        picture taken now is brought back to it before it is segmented or located."""
        if camera not in self._cameras:
            self._cameras[camera] = (
                self.irep.camera
                if camera == 0
                else CameraModel.from_sightings(
                    self.images[camera],
                    self.masks[:, camera],
                    self.background(camera),
                    threshold=self.irep.settings.segmentation.threshold,
                )
            )
        return self._cameras[camera]

    def correct(self, images: NDArray[np.uint8], *, expect_new: bool = False) -> NDArray[np.uint8]:
        """Pictures taken now, one per camera (the first ``len(images)``), brought back to
        the sightings' cameras: registered to their backgrounds and their light undone.

        Raises
        ------
        PlanningError
            (reason ``CAMERA_CHANGED``) A camera changed beyond repair: moved farther than
            it corrects, the light changed in part of the scene, or, unless ``expect_new``
            (pictures of a new obstacle), something new is in view. The message names it.
        """
        return np.stack([f.image for f in self.corrections(images, expect_new=expect_new)])

    def corrections(
        self, images: NDArray[np.uint8], *, expect_new: bool = False
    ) -> list[Correction]:
        """:meth:`correct`, with what each camera's model found (its light, its nudge, its
        noise, its compression: :class:`~vcs.sense.camera_model.Correction`)."""
        return [self._correction(image, c, expect_new=expect_new) for c, image in enumerate(images)]

    def correct_view(
        self, image: NDArray[np.uint8], camera: int, *, expect_new: bool = False
    ) -> NDArray[np.uint8]:
        """One camera's picture brought back to the sightings' camera; see :meth:`correct`."""
        return self._correction(image, camera, expect_new=expect_new).image

    def _correction(
        self, image: NDArray[np.uint8], camera: int, *, expect_new: bool = False
    ) -> Correction:
        known = self.obstacle_mask(camera)
        ignore = dilate_masks(known[None], 2)[0] if known.any() else None
        model = self.camera(camera)
        fix = model.correct(image, ignore=ignore)
        if fix.problem is not None and not (expect_new and fix.moved <= model.max_shift):
            where = f"camera {camera}: " if self.n_cameras > 1 else ""
            raise PlanningError(where + fix.problem, PlanReason.CAMERA_CHANGED)
        return fix

    def correct_obstacle_pictures(
        self, pictures: Sequence[NDArray[np.uint8]]
    ) -> tuple[NDArray[np.uint8], ...]:
        """:meth:`per_camera`'s obstacle pictures brought back to the sightings' cameras
        (:meth:`correct`; the obstacle is new in view, as it should be): what the obstacle is
        segmented from, and what the workspace with it is composed of."""
        out = []
        for c, picture in enumerate(pictures):
            stack = picture if picture.ndim == 4 else picture[None]
            fixed = np.stack([self.correct_view(p, c, expect_new=True) for p in stack])
            out.append(fixed if picture.ndim == 4 else fixed[0])
        return tuple(out)

    def _segment_obstacle(self, pictures: NDArray[np.uint8], camera: int) -> NDArray[np.bool_]:
        # segment_obstacle's rule (foreground in every picture), on silhouettes without the
        # colour a JPEG bleeds about the obstacle.
        stack = pictures if pictures.ndim == 4 else pictures[None]
        subtractor = self._empty[camera]
        stays = np.asarray(self._foreground(subtractor, stack, camera).all(axis=0))
        if pictures.ndim == 3:
            return stays  # one picture, taken without the robot
        nearest = _nearest_outside(pictures, self.images[camera], stays)
        robot = dilate_masks(self.masks[nearest, camera], 1)
        # Less the speckle what the robot leaves behind: where a JPEG's rim about its fixed
        # base stays in every picture, one pixel alone beside it was read as an obstacle
        # (a made-up arm at 96 x 96: every start near the base refused).
        return drop_speckle((stays & ~robot.all(axis=0))[None], subtractor.min_area)[0]

    def robot_share(self, camera: int = 0) -> NDArray[np.float64]:
        """The share of the sightings whose robot silhouette covers each pixel of
        ``camera``, ``(H, W)``: near 1 on a base bolted in view."""
        if self._robot_share.get(camera) is None:
            self._robot_share[camera] = self.masks[:, camera].mean(axis=0)
        return self._robot_share[camera]

    def robot_in_obstacle(self, masks: NDArray[np.bool_], margin: int = 0) -> list[str]:
        """What is wrong with an obstacle's silhouettes ``(n_cameras, H, W)``, per camera
        whose obstacle, grown by ``margin`` pixels (as the roadmap tests it), covers pixels
        the robot covers in at least half the sightings (a few such pixels are noise: at
        least 4, and 2% of the obstacle). A picture of the obstacle taken without the robot
        shows a ring round its fixed base, which such a margin joins to the base."""
        problems = []
        grown = masks if margin <= 0 else dilate_masks(masks, margin)
        for c in range(self.n_cameras):
            hits = int(np.count_nonzero(grown[c] & (self.robot_share(c) >= _ROBOT_SHARE)))
            if hits >= max(4, 0.02 * np.count_nonzero(masks[c])):
                within = f" or within {margin} px of them" if margin > 0 else ""
                problems.append(
                    f"camera {c}: the obstacle covers {hits} pixels{within} that the robot "
                    f"covers in at least {_ROBOT_SHARE:.0%} of the sightings (its fixed base, "
                    "most likely)"
                )
        return problems

    def add(self, oid: int, obstacle: PicturedObstacle) -> None:
        """Record an obstacle under the roadmap's id; the robot is then segmented against the
        workspace with it."""
        self._obstacles[oid] = obstacle
        self._recompose()

    def discard(self, oid: int) -> None:
        """Forget an obstacle (nothing happens for an id never pictured)."""
        if self._obstacles.pop(oid, None) is not None:
            self._recompose()

    def _recompose(self) -> None:
        """The workspace with the current obstacles and without the robot, per camera."""
        scenes = []
        for c, empty in enumerate(self._empty):
            picture = empty.background_
            for o in self._obstacles.values():
                picture = scene_background(picture, o.pictures[c], o.masks[c])
            scenes.append(self.irep.subtractor(picture))
        self._scene = scenes

    def scene_picture(self, camera: int = 0) -> NDArray[np.uint8]:
        """The workspace with every pictured obstacle and without the robot, as ``camera``
        sees it, ``(H, W, 3)`` uint8: what the robot is segmented against now."""
        return np.asarray(self._scene[camera].background_, dtype=np.uint8)

    def obstacle_mask(self, camera: int = 0) -> NDArray[np.bool_]:
        """Every pictured obstacle's silhouette in ``camera``, together, ``(H, W)`` bool."""
        out = np.zeros(self.mask_shape, dtype=bool)
        for o in self._obstacles.values():
            out |= o.masks[camera]
        return out

    # -- the robot ----------------------------------------------------------------------------

    def segment_robot(
        self, images: NDArray[np.uint8], *, corrected: bool = False
    ) -> NDArray[np.bool_]:
        """The robot's silhouettes in pictures of it taken now, one per camera (the first
        ``len(images)`` cameras): what differs from the workspace with its obstacles, once
        the pictures are brought back to the sightings' cameras (:meth:`correct`; skipped
        when ``corrected``)."""
        views = images if corrected else self.correct(images)
        return np.stack(
            [
                self._foreground(scene, view[None], c)[0]
                for c, (scene, view) in enumerate(zip(self._scene, views, strict=False))
            ]
        )

    def _foreground(
        self, subtractor: BackgroundSubtractor, pictures: NDArray[np.uint8], camera: int
    ) -> NDArray[np.bool_]:
        """``camera``'s pictures ``(M, H, W, 3)`` taken now against ``subtractor``, ``(M, H,
        W)``: where one bleeds colour as the sightings did not (a JPEG's), less the bleed, so
        that neither the robot's silhouette nor an obstacle's grows by the rim."""
        masks = subtractor.transform(pictures)
        bleeds = np.array([self.camera(camera).bleeds_colour(p) for p in pictures])
        if bleeds.any():
            masks[bleeds] = drop_colour_bleed(
                masks[bleeds], pictures[bleeds], subtractor.background_, subtractor.threshold
            )
        return masks


#: :meth:`PictureSenses.look_closer`: Levenberg-Marquardt iterations a round at most, rounds
#: of search and polish, and the finite-difference step as a share of a joint's range (half
#: the default 2% tolerance: a step the renders show, on the 3-link arm's last joint).
_LOOK_ITERATIONS = 12
_LOOK_ROUNDS = 3
_LOOK_STEP = 0.01
#: A joint is placed within the tolerance only when moving it that far either way worsens
#: the match by this many times the mismatch left at the pose found.
_LOOK_CLEAR = 3.0


def _smooth(views: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Pictures as :meth:`PictureSenses.look_closer` compares them: float, blurred by a
    pixel, so that a sub-pixel move of an edge changes them smoothly."""
    return np.stack([cv2.GaussianBlur(v.astype(np.float32), (0, 0), 1.0) for v in views])


#: Pixels about an obstacle's silhouette painted out with it before a picture is queried.
_RIM = 2

#: A pixel the robot covers in at least this share of the sightings is the robot's (its base):
#: an obstacle there blocks every pose.
_ROBOT_SHARE = 0.5


@dataclass(frozen=True)
class LocatedPose:
    """Where a picture of the robot puts it, and how sure that is.

    Attributes
    ----------
    q : ndarray of shape (n_joints,)
        The commands of the sightings the picture is reconstructed from, under the query's
        weights; with a picture model (:attr:`IRepresentation.picture_model`) the command
        whose expected picture is nearest, searched from there.
    v : ndarray of shape (dof,)
        Its VCS coordinates.
    spread : ndarray of shape (n_joints,)
        The jackknife standard error of ``q``, per joint: how much the estimate moves when
        one of those sightings is left out and the picture reconstructed from the rest.
        Small where the picture pins the joint down, large for a joint the camera barely
        sees (on the 3-link arm the pictures it trusts at 2% are located within 1.2% RMS on
        every joint, those it refuses at 6%). With a picture model, the held-out error it
        locates each joint with (:attr:`IRepresentation.fidelity`), or, larger, how far
        another command lies whose expected picture fits this one as well
        (:meth:`PictureModel.ambiguity <vcs.maps.picture_model.PictureModel.ambiguity>`).
    residual : float
        The query's normalised reconstruction residual.
    known : bool
        The picture is like the sightings (residual within the query's threshold), and no
        ``problem`` stands against it.
    problem : str or None
        Why the picture cannot be trusted whatever its residual (a JPEG that would hide a
        nudge of the camera: :meth:`IRepresentation.judged_residuals`), or None.
    """

    q: NDArray[np.float64]
    v: NDArray[np.float64]
    spread: NDArray[np.float64]
    residual: float
    known: bool
    problem: str | None = None


class PictureSenses:
    """The senses of a :class:`PictureRoadmap`: a look at the robot at a command, and the
    reading of pictures of it (:class:`~vcs.plan.senses.LocatingSenses`).

    Parameters
    ----------
    workspace : Workspace
        The cameras' workspace: pictures of the robot are segmented against it, with its
        obstacles, and those obstacles painted out before the picture is located.
    look : Senses
        How the robot is seen at a command: :class:`~vcs.plan.senses.CameraSenses` with the
        robot at hand (segmenting with :meth:`Workspace.segment_robot`), or
        :class:`~vcs.plan.senses.NearestSightingSenses` offline.
    locate_tolerance : float, default=0.02
        A pictured pose is trusted when the sightings it is located by agree on every joint
        within this share of the joint's range (:attr:`LocatedPose.spread`).
    """

    def __init__(
        self, workspace: Workspace, look: Senses, *, locate_tolerance: float = LOCATE_TOLERANCE
    ) -> None:
        self.locate_tolerance = check_number(
            "locate_tolerance", locate_tolerance, minimum=0.0, inclusive=False
        )
        if (look.n_cameras, tuple(look.mask_shape)) != (workspace.n_cameras, workspace.mask_shape):
            raise InputError(
                f"the look sees {look.n_cameras} camera(s) of {tuple(look.mask_shape)} masks, "
                f"the workspace has {workspace.n_cameras} of {workspace.mask_shape}"
            )
        self.workspace = workspace
        self.look = look

    @property
    def n_cameras(self) -> int:
        """The workspace's cameras."""
        return self.workspace.n_cameras

    @property
    def at_hand(self) -> bool:
        """Whether the look moves the robot and pictures it (the planner may then add
        nodes, :class:`~vcs.plan.roadmap.MaskRoadmap`)."""
        return bool(getattr(self.look, "at_hand", False))

    @property
    def mask_shape(self) -> tuple[int, int]:
        """``(H, W)`` of every silhouette."""
        return self.workspace.mask_shape

    def silhouettes(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The look's silhouettes of the robot at ``q``, ``(n_cameras, H, W)``."""
        return self.look.silhouettes(q)

    def stand_in(self, q: NDArray[np.float64]) -> str | None:
        """What stood in for the robot at ``q`` when the look is offline
        (:meth:`NearestSightingSenses.stand_in <vcs.plan.senses.NearestSightingSenses.stand_in>`);
        None with the robot at hand."""
        stand_in = getattr(self.look, "stand_in", None)
        return None if stand_in is None else stand_in(q)

    def _views(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        shape = self.workspace.image_shape
        if image.shape == shape:
            return image[None]
        if image.shape == (self.n_cameras, *shape):
            return image
        raise InputError(
            f"a start or goal picture must be {shape} (the first camera) or "
            f"({self.n_cameras}, *{shape}) (every camera), got {image.shape}"
        )

    def pictured(self, image: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """The robot's silhouettes in a picture of it: the first camera's ``(H, W, 3)``, or
        every camera's ``(n_cameras, H, W, 3)``; returns ``(n_views, H, W)`` bool."""
        return self.workspace.segment_robot(self._views(np.asarray(image)))

    def locate_pose(self, image: ArrayLike) -> LocatedPose:
        """Where a picture of the robot (the first camera's, or one per camera) puts it, by
        the i-representation's visual query, the obstacles painted out of it first (the
        sightings never saw them), with how sure that is."""
        return self._pose_of(*self._features(image))

    def _pose_of(
        self, features: NDArray[np.float32], noisy: NDArray[np.float64], seen: Correction
    ) -> LocatedPose:
        """:meth:`locate_pose` of a picture already turned into features, with the share
        of its pixels that keep their noise and how the camera took it (its noise, its
        compression: :meth:`_features`)."""
        irep = self.workspace.irep
        found = irep.locate_features(features)[0]
        judged, problems = irep.judged_residuals(
            features,
            found.neighbours[None],
            np.array([found.residual]),
            [seen.noise_std],
            [seen.compression],
            noisy,
        )
        problem = problems[0]
        familiar = bool(judged[0] <= irep.querier.threshold_) and problem is None
        if irep.picture_model is not None:
            return LocatedPose(found.q, found.v, found.spread, found.residual, familiar, problem)
        # Without a picture model, the neighbours' commands under the query weights rather
        # than f^-1(v): as accurate where the VCS is good, and still right where the
        # embedding folds a joint away; their own spread, not the inverse map's error.
        spread = irep.jackknife_spread(features, found.neighbours[None])[0]
        return LocatedPose(found.q_local, found.v, spread, found.residual, familiar, problem)

    def locate(
        self, image: NDArray[np.uint8], given: Mapping[int, float] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A picture of the robot to ``(q, v)``, when it can be trusted.

        The joints in ``given`` (index to command) are taken as given; the picture places
        the others (:meth:`locate_pose`). A joint it leaves uncertain beyond
        ``locate_tolerance`` of its range is, with the robot at hand, found by looking
        (:meth:`look_closer`); offline it is refused.

        Raises
        ------
        PlanningError
            The picture is unlike any sighting (its query residual is above the threshold),
            or a joint not given stays uncertain beyond ``locate_tolerance`` of its range:
            the message names the joints.
        """
        features, noisy, seen = self._features(image)
        pose = self._pose_of(features, noisy, seen)
        irep = self.workspace.irep
        if pose.problem is not None:
            raise PlanningError(pose.problem, PlanReason.CAMERA_CHANGED)
        if not pose.known:
            # Where the still pixels show no texture, a nudged camera shows only here.
            blind = (
                ""
                if self.workspace.camera(0).registrable
                else "; the floor where the robot never goes shows no texture, so vcs cannot "
                f"see or correct a nudge of the camera: if it moved, {REMEDY}"
            )
            raise PlanningError(
                f"the pictured pose is outside the sighted space: its query residual is "
                f"{pose.residual:.2f}, above the threshold {irep.querier.threshold_:.2f}" + blind,
                PlanReason.NOT_LOCATED,
            )
        q, spread = pose.q.copy(), pose.spread.copy()
        for j, value in (given or {}).items():
            q[j], spread[j] = value, 0.0
        if given and irep.picture_model is not None:
            # The picture model placed the other joints to make up for the given ones'
            # error (a SCARA's wrist for its quill): search them again with those held.
            q = self._relocate(features, q, given)
        span = joint_span(irep.q)
        vague = np.flatnonzero(spread > self.locate_tolerance * span)
        if vague.size and self.at_hand:
            q, spread = self.look_closer(image, q, spread)
            vague = np.flatnonzero(spread > self.locate_tolerance * span)
        if vague.size:
            share = spread / span
            joints = ", ".join(
                f"{irep.joint_names[j]} (to {100 * share[j]:.1f}% of its range)" for j in vague
            )
            names = ", ".join(irep.joint_names[j] for j in vague)
            raise PlanningError(
                f"the pictured pose cannot be located precisely enough: the sightings that "
                f"look like it leave {joints} uncertain, and the planner trusts "
                f"{100 * self.locate_tolerance:g}%. Give {names} as commands beside the "
                "picture (start_q= or goal_q={name: value} in Python, --start-q-joint or "
                "--goal-q-joint NAME=VALUE on the command line), or the whole pose as commands",
                PlanReason.NOT_LOCATED,
            )
        if given or not np.array_equal(q, pose.q):
            return q, irep.forward_map.predict(q[None])[0]
        return pose.q, pose.v

    def _relocate(
        self, features: NDArray[np.float32], q: NDArray[np.float64], given: Mapping[int, float]
    ) -> NDArray[np.float64]:
        """The picture model's search for the commands of a picture (its ``features``) from
        ``q``, the ``given`` joints held."""
        irep = self.workspace.irep
        model = irep.picture_model
        assert model is not None
        found = model.locate(features, q[None], fixed=given)
        misfit = float(model.misfit(features, found)[0])
        if misfit > MISFIT:
            names = ", ".join(irep.joint_names[j] for j in given)
            raise PlanningError(
                f"with {names} as given, no pose the picture model knows draws this picture: "
                f"the nearest lies {misfit:.3g} times as far from it as the sightings' own "
                f"pictures do from theirs. Check the given values, or give the whole pose as "
                "commands",
                PlanReason.NOT_LOCATED,
            )
        return found[0]

    def _features(
        self, image: ArrayLike
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], Correction]:
        """The first camera's picture as the sightings' features, ``(1, n_features)``, once
        brought back to the sightings' camera, the share of its pixels that keep their noise
        (:meth:`IRepresentation.picture_features`), and how that camera took it (its
        correction: its noise, its compression)."""
        fixes = self.workspace.corrections(self._views(np.asarray(image)))
        views = np.stack([f.image for f in fixes])
        robot = self.workspace.segment_robot(views, corrected=True)
        # Paint out the obstacle but not the robot where it passes over it: the sightings
        # never saw the obstacle, and a robot pixel is what locates the pose. Grown by the
        # rim a real camera leaves about its edges, fainter than the segmentation sees: a
        # nudge's resampling (shift 1.4 px: residual 13 against the threshold 6) and JPEG's
        # ringing; painting floor over floor changes nothing.
        obstacle = dilate_masks(self.workspace.obstacle_mask(0)[None], _RIM)[0]
        clean = paint_out(views[0], obstacle & ~robot[0], self.workspace.background(0))
        # The correction's noise is read on the still pixels less the obstacle's, where the
        # features look as well as pixel to pixel (which a JPEG hides noise from).
        irep = self.workspace.irep
        features, noisy = irep.picture_features(clean[None], fixes[0].compression is not None)
        return features, noisy, fixes[0]

    def look_closer(
        self, image: ArrayLike, q: ArrayLike, spread: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Place a pictured pose by moving the robot and looking, as the local planner does:
        the commands whose picture is nearest to ``image`` (mean squared difference, both
        blurred by a pixel), searched from ``q`` by Levenberg-Marquardt on the camera's own
        pictures (the Jacobian by a look per joint moved by half ``locate_tolerance`` of its
        range), then polished by looking ``locate_tolerance`` either side of each joint and
        moving where that matches better. Joints with ``spread`` 0 (given as commands) stay.

        Needs the robot at hand (:attr:`at_hand`): every evaluation is one move and one
        picture, about ``n_joints + 2`` an iteration, at most :data:`_LOOK_ITERATIONS`
        iterations a round and :data:`_LOOK_ROUNDS` rounds.

        Returns
        -------
        q, spread : ndarray of shape (n_joints,)
            The commands found, and per joint how far it may move before its picture
            differs from ``image`` by more than the pictures already do there or than two
            looks at one command do (the camera's noise): from the quadratic model of the
            mismatch, ``sqrt(tolerance * inv(J^T J / P)_jj)``. A joint whose move by
            ``locate_tolerance`` of its range either way worsens the match by no more than
            :data:`_LOOK_CLEAR` times the mismatch left is beyond the tolerance whatever the
            model says (the renders of a joint the camera barely sees change in steps,
            which a local model misreads: the SCARA's quill from the ceiling was trusted
            4% off before), and one that does not change the picture at all is unbounded.
        """
        if not self.at_hand:
            raise InputError("look_closer moves the robot: these senses have no robot at hand")
        observe = self.look.observe  # type: ignore[attr-defined]  # CameraSenses, at hand
        # Both the picture and the looks brought back to the sightings' cameras: a look's
        # light may differ from the picture's.
        target = _smooth(self.workspace.correct(self._views(np.asarray(image))))
        irep = self.workspace.irep
        lo, hi = irep.q.min(axis=0), irep.q.max(axis=0)
        tolerance = self.locate_tolerance * joint_span(irep.q)
        out = np.asarray(spread, dtype=np.float64).copy()
        free = np.flatnonzero(out > 0)
        x = np.clip(np.asarray(q, dtype=np.float64), lo, hi)
        if free.size == 0:
            return x, out

        def look(qq: NDArray[np.float64]) -> NDArray[np.float32]:
            seen = np.asarray(observe(qq))
            views = (seen if seen.ndim == 4 else seen[None])[: len(target)]
            return _smooth(self.workspace.correct(views))

        def mismatch(seen: NDArray[np.float32]) -> float:
            return float(np.mean((seen - target) ** 2))

        here = look(x)
        # What two looks at one command differ by: the camera's noise (0 in a simulator).
        noise = float(np.mean((look(x) - here) ** 2))
        normal = np.eye(free.size)
        for _round in range(_LOOK_ROUNDS):
            x, here, normal = self._levenberg_marquardt(look, target, x, here, free, lo, hi)
            cost = mismatch(here)
            # Either side of each joint by the tolerance: a better match there means the
            # search stopped short (a joint whose renders change in steps).
            probes = {}
            for j in free:
                for sign in (-1.0, 1.0):
                    moved = x.copy()
                    moved[j] = np.clip(x[j] + sign * tolerance[j], lo[j], hi[j])
                    seen = look(moved)
                    probes[j, sign] = (mismatch(seen), moved, seen)
            best = min(probes.values(), key=lambda p: p[0])
            if best[0] >= cost or _round == _LOOK_ROUNDS - 1:
                break  # the probes are about x: what the spreads below are judged by
            x, here = best[1], best[2]
        agree = max(3 * noise, cost, 1e-12)
        curvature = normal / target.size
        # A joint whose move changes no pixel has no curvature: it stays unbounded, and the
        # others are bounded among themselves.
        shows = np.diag(curvature) > 1e-9 * max(float(np.diag(curvature).max()), 1e-300)
        out[free] = np.inf
        if shows.any():
            cov = np.linalg.pinv(curvature[np.ix_(shows, shows)])
            out[free[shows]] = np.sqrt(np.maximum(agree * np.diag(cov), 0.0))
        for j in free:
            worse = min(probes[j, -1.0][0], probes[j, 1.0][0]) - cost
            if worse <= max(_LOOK_CLEAR * cost, 3 * noise, 1e-9):
                out[j] = max(out[j], 1.5 * tolerance[j])
        return x, out

    @staticmethod
    def _levenberg_marquardt(
        look: Callable[[NDArray[np.float64]], NDArray[np.float32]],
        target: NDArray[np.float32],
        x: NDArray[np.float64],
        here: NDArray[np.float32],
        free: NDArray[np.intp],
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float32], NDArray[np.float64]]:
        """Levenberg-Marquardt on the pictures from ``x`` (whose picture is ``here``) over
        the ``free`` joints: the commands reached, their picture and the last ``J J^T``."""
        r = (here - target).ravel()
        cost, damping = float(np.mean(r * r)), 1e-3
        span = hi - lo
        step_size = _LOOK_STEP * np.where(span[free] > 0, span[free], 1.0)
        normal = np.eye(free.size)
        for _ in range(_LOOK_ITERATIONS):
            jac = np.empty((free.size, r.size))
            for k, j in enumerate(free):
                moved = x.copy()
                moved[j] += step_size[k] if x[j] + step_size[k] <= hi[j] else -step_size[k]
                jac[k] = (look(moved) - here).ravel() / (moved[j] - x[j])
            normal = jac @ jac.T
            gradient = jac @ r
            while damping < 1e6:
                delta = np.linalg.solve(
                    normal + damping * np.diag(np.diag(normal)) + 1e-12 * np.eye(free.size),
                    -gradient,
                )
                trial = x.copy()
                trial[free] = np.clip(x[free] + delta, lo[free], hi[free])
                seen = look(trial)
                r_trial = (seen - target).ravel()
                trial_cost = float(np.mean(r_trial * r_trial))
                if trial_cost < cost:
                    x, here, r, cost = trial, seen, r_trial, trial_cost
                    damping /= 3
                    break
                damping *= 10
            else:
                break  # no step lowers the mismatch: a minimum, at the pictures' precision
            if np.all(np.abs(delta) <= 0.5 * step_size):
                break
        return x, here, normal

    def __repr__(self) -> str:
        return f"PictureSenses(n_cameras={self.n_cameras}, look={self.look!r})"


class PictureRoadmap:
    """The Visual Roadmap on an i-representation's sightings, with obstacles, start and goal
    given as pictures (paper, algorithm 2).

    Build it with the robot at hand, ``PictureRoadmap(irep, pictures, observe=look)``, or
    without one, ``PictureRoadmap.offline(irep, pictures)`` (see :meth:`offline`). Either way
    it is a :class:`~vcs.plan.roadmap.MaskRoadmap` (:attr:`mask_roadmap`) on the sightings
    whose senses are a :class:`PictureSenses`; only how the senses look at a command differs.

    Parameters
    ----------
    irep : IRepresentation
        Its sightings are the nodes, its graph the edges, its querying locates pictures.
    obstacle_images : array-like or sequence of array-like, optional
        Obstacles to add at once (:meth:`add_obstacle_picture`): with one camera ``(H, W, 3)``
        without the robot or ``(M, H, W, 3)`` with the robot moved between them; with extra
        ``views``, a list or tuple of these, one per camera.
    observe : callable
        ``q -> images``: moves the robot to ``q`` and returns what each camera sees now, with
        the obstacles, ``(n_cameras, H, W, 3)`` or ``(H, W, 3)`` for one camera (the local
        planner's eyes). The robot is segmented against the workspace with its obstacles.
    views : sequence of array-like, optional
        For each camera beyond the i-representation's: the same sightings seen from it,
        ``(N, H, W, 3)`` uint8 in the sightings' order.
    backgrounds : sequence of array-like, optional
        Pictures of the empty workspace from each extra camera; default the median of its
        view.
    resolution, margin
        See :class:`~vcs.plan.roadmap.MaskRoadmap`.
    interpolate : {"q", "v"}
        Edges straight in the commands, or straight in the VCS and mapped back by ``f^-1``
        (for bodies whose commands are constrained, such as a closed chain).
    locate_tolerance : float, default=0.02
        A start or goal picture is refused when the sightings it is located by disagree on
        a joint by more than this share of its range (:meth:`locate`): a plan must start
        where the robot is.
    node_budget : int, default=256
        Pictures a plan may take to add nodes in a passage the sightings miss
        (:class:`~vcs.plan.roadmap.MaskRoadmap`); 0 never adds. Offline roadmaps add none.

    Attributes
    ----------
    irep : IRepresentation
    workspace : Workspace
        The cameras' sightings, empty workspace and pictured obstacles.
    senses : PictureSenses
    mask_roadmap : MaskRoadmap
        The roadmap in silhouettes and commands that this one feeds.

    Raises
    ------
    InputError
        An unknown ``interpolate``, views or backgrounds of the wrong shape or number, or
        obstacle pictures of the wrong shape.
    """

    def __init__(
        self,
        irep: IRepresentation,
        obstacle_images: ObstaclePictures | None = None,
        *,
        observe: Observe,
        views: Sequence[ArrayLike] = (),
        backgrounds: Sequence[ArrayLike] | None = None,
        resolution: float = 0.02,
        margin: int = 1,
        interpolate: Literal["q", "v"] = "q",
        locate_tolerance: float = LOCATE_TOLERANCE,
        node_budget: int = _NODE_PICTURES,
    ) -> None:
        check_choice("interpolate", interpolate, ("q", "v"))
        if int(node_budget) < 0:
            raise InputError(f"node_budget must be at least 0, got {node_budget}")
        workspace = Workspace(irep, views, backgrounds)
        look = CameraSenses(
            observe,
            workspace.segment_robot,
            n_cameras=workspace.n_cameras,
            mask_shape=workspace.mask_shape,
        )
        self._build(
            workspace, look, obstacle_images, resolution, margin, interpolate, locate_tolerance
        )
        self.mask_roadmap.node_budget = int(node_budget)

    @classmethod
    def offline(
        cls,
        irep: IRepresentation,
        obstacle_images: ObstaclePictures | None = None,
        *,
        views: Sequence[ArrayLike] = (),
        backgrounds: Sequence[ArrayLike] | None = None,
        resolution: float = 0.02,
        margin: int = 1,
        interpolate: Literal["q", "v"] = "q",
        locate_tolerance: float = LOCATE_TOLERANCE,
    ) -> PictureRoadmap:
        """The roadmap with no robot at hand: plans from the sightings alone.

        The local planner then takes the silhouettes of the sighting nearest in ``q`` (joint
        ranges scaled alike), grown by a pixel, for the robot's at each checked pose
        (:class:`~vcs.plan.senses.NearestSightingSenses`). That is an approximation the
        paper's planner does not make; execute such a plan with care, or re-check it with
        the robot. Start and goal may still be pictures. The parameters are those of
        :class:`PictureRoadmap`, less ``observe``.
        """
        check_choice("interpolate", interpolate, ("q", "v"))
        workspace = Workspace(irep, views, backgrounds)
        roadmap = cls.__new__(cls)
        look = NearestSightingSenses(irep.q, workspace.masks, grow=1)
        roadmap._build(
            workspace, look, obstacle_images, resolution, margin, interpolate, locate_tolerance
        )
        return roadmap

    def _build(
        self,
        workspace: Workspace,
        look: Senses,
        obstacle_images: ObstaclePictures | None,
        resolution: float,
        margin: int,
        interpolate: Literal["q", "v"],
        locate_tolerance: float,
    ) -> None:
        irep = workspace.irep
        self.irep = irep
        self.workspace = workspace
        self.senses = PictureSenses(workspace, look, locate_tolerance=locate_tolerance)
        maps = None
        if interpolate == "v":
            maps = (irep.forward_map.predict, irep.inverse_map.predict)
        self.mask_roadmap = MaskRoadmap(
            irep.q,
            workspace.masks,
            irep.graph,
            senses=self.senses,
            resolution=resolution,
            margin=margin,
            v=irep.v if maps is not None else None,
            maps=maps,
        )
        if obstacle_images is not None:
            self.add_obstacle_picture(obstacle_images)

    def __repr__(self) -> str:
        return (
            f"PictureRoadmap(n_nodes={self.n_nodes}, n_cameras={self.n_cameras}, "
            f"obstacles={len(self.mask_roadmap.obstacle_ids)}, look={self.senses.look!r})"
        )

    # -- what the mask roadmap knows ------------------------------------------------------------

    @property
    def q(self) -> NDArray[np.float64]:
        """The nodes' commands (the sightings', then the added nodes')."""
        return self.mask_roadmap.q

    @property
    def n_nodes(self) -> int:
        """Roadmap nodes: the sightings, then the nodes the planner added from new pictures
        (:attr:`MaskRoadmap.added <vcs.plan.roadmap.MaskRoadmap.added>`)."""
        return self.mask_roadmap.n_nodes

    @property
    def n_cameras(self) -> int:
        """The cameras: the i-representation's and the extra views'."""
        return self.mask_roadmap.n_cameras

    @property
    def mask_shape(self) -> tuple[int, int]:
        """``(H, W)`` of every silhouette."""
        return self.mask_roadmap.mask_shape

    @property
    def node_free(self) -> NDArray[np.bool_]:
        """Nodes whose silhouette misses every obstacle in at least one view."""
        return self.mask_roadmap.node_free

    def pose_free(self, q: ArrayLike) -> bool:
        """:meth:`MaskRoadmap.pose_free <vcs.plan.roadmap.MaskRoadmap.pose_free>`: look at
        the robot at ``q`` and test its silhouettes against the obstacles."""
        return self.mask_roadmap.pose_free(q)

    def segment_free(self, qa: ArrayLike, qb: ArrayLike) -> bool:
        """:meth:`MaskRoadmap.segment_free <vcs.plan.roadmap.MaskRoadmap.segment_free>`: the
        local planner on the motion ``qa -> qb`` (commands, or pictures of the robot)."""
        return self.mask_roadmap.segment_free(qa, qb)

    def check_edges(self) -> int:
        """Eager mode: check every edge between free nodes now; returns the pictures taken."""
        return self.mask_roadmap.check_edges()

    def touching(
        self, target_masks: ArrayLike, part_masks: ArrayLike | None = None
    ) -> NDArray[np.int64]:
        """Free nodes whose silhouette (or ``part_masks``) touches a target in every view
        (:meth:`MaskRoadmap.touching <vcs.plan.roadmap.MaskRoadmap.touching>`)."""
        return self.mask_roadmap.touching(target_masks, part_masks)

    # -- obstacles from pictures -----------------------------------------------------------

    def locate(self, image: ArrayLike) -> LocatedPose:
        """Where a picture of the robot puts it, with the obstacles in view: the visual query
        of the i-representation on the picture with the obstacles painted out, and the
        spread of the commands of the sightings it is located by (:class:`LocatedPose`)."""
        return self.senses.locate_pose(image)

    def add_obstacle_picture(self, images: ObstaclePictures) -> int:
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
        pictures = self.workspace.correct_obstacle_pictures(self.workspace.per_camera(images))
        masks = self.workspace.segment_obstacle(pictures)
        problems = self.workspace.robot_in_obstacle(masks, self.mask_roadmap.margin)
        if problems:
            warnings.warn(
                "obstacle picture: "
                + "; ".join(problems)
                + ". Every pose would overlap it. Take the obstacle pictures with the robot "
                "in them and moved between pictures (what the robot explains is then left "
                "out), with a background picture that shows what the sightings always show, "
                "or give the obstacle as masks (add_obstacle)",
                ObstaclePictureWarning,
                stacklevel=2,
            )
        oid = self.mask_roadmap.add_obstacle(masks)
        self.workspace.add(oid, PicturedObstacle(pictures, masks))
        return oid

    def move_obstacle_picture(self, oid: int, images: ObstaclePictures) -> int:
        """The obstacle ``oid`` moved: replace it by what these pictures show; returns the
        new id."""
        self.remove_obstacle(oid)
        return self.add_obstacle_picture(images)

    def add_obstacle(self, masks: ArrayLike) -> int:
        """Add an obstacle by its silhouettes alone (``(n_cameras, H, W)`` bool), with no
        pictures: the robot is still segmented against the workspace without it. Returns its
        id."""
        return self.mask_roadmap.add_obstacle(masks)

    def move_obstacle(self, oid: int, masks: ArrayLike) -> int:
        """Replace an obstacle by silhouettes alone (see :meth:`add_obstacle`); returns the
        new id."""
        self.remove_obstacle(oid)
        return self.add_obstacle(masks)

    def remove_obstacle(self, oid: int) -> None:
        """Remove an obstacle, pictured or not; edges found blocked are checked again when
        next needed."""
        self.mask_roadmap.remove_obstacle(oid)
        self.workspace.discard(oid)

    # -- plans with their VCS coordinates ------------------------------------------------------

    def plan(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        *,
        mode: Literal["lazy", "eager"] = "lazy",
        n_connect: int = 10,
        shortcut: bool = True,
        start_q: Mapping[str, float] | None = None,
        goal_q: Mapping[str, float] | None = None,
    ) -> RoadmapPath:
        """:meth:`MaskRoadmap.plan <vcs.plan.roadmap.MaskRoadmap.plan>` from ``start`` to
        ``goal``, commands or pictures of the robot, with the via-points also in the VCS
        (``path.v = f(path.q)``).

        ``start_q`` / ``goal_q`` give some joints of a pictured start or goal as commands, by
        name (``goal=picture, goal_q={"wrist": 0.3}``): the picture places the others. A
        joint the picture leaves uncertain and none gives is, with the robot at hand, found
        by looking (:meth:`PictureSenses.look_closer`); offline the plan is refused, naming
        it."""
        path = self.mask_roadmap.plan(
            start,
            goal,
            mode=mode,
            n_connect=n_connect,
            shortcut=shortcut,
            start_q=self._joint_indices(start_q, "start_q"),
            goal_q=self._joint_indices(goal_q, "goal_q"),
        )
        return self._with_v(path)

    def _joint_indices(
        self, given: Mapping[str, float] | None, name: str
    ) -> dict[int, float] | None:
        if not given:
            return None
        names = list(self.irep.joint_names)
        unknown = [j for j in given if j not in names]
        if unknown:
            raise InputError(
                f"{name} names {', '.join(map(repr, unknown))}, not joints of this "
                f"i-representation ({', '.join(names)})"
            )
        return {names.index(j): float(v) for j, v in given.items()}

    def reach(
        self,
        start: ArrayLike,
        target_masks: ArrayLike,
        *,
        part_masks: ArrayLike | None = None,
        mode: Literal["lazy", "eager"] = "lazy",
        n_connect: int = 10,
        shortcut: bool = True,
    ) -> Reach:
        """:meth:`MaskRoadmap.reach <vcs.plan.roadmap.MaskRoadmap.reach>`, with the
        via-points also in the VCS."""
        found = self.mask_roadmap.reach(
            start,
            target_masks,
            part_masks=part_masks,
            mode=mode,
            n_connect=n_connect,
            shortcut=shortcut,
        )
        return dataclasses.replace(found, path=self._with_v(found.path))

    def _with_v(self, path: RoadmapPath) -> RoadmapPath:
        return dataclasses.replace(path, v=self.irep.forward_map.predict(path.q))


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
