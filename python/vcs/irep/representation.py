"""The robot's i-representation (paper, section IV).

What :func:`vcs.discover` (algorithm 1) builds and what the Visual Roadmap (algorithm 2)
plans on:

* the degrees of freedom ``n``;
* the Visual Configuration Space, sampled by nodes ``v^(i)`` with their images and masks;
* the sensorimotor maps ``f: q -> v`` and ``f^-1: v -> q``;
* the visual-querying procedure for new images;
* the neighbourhood graph ``G`` on which the Visual Roadmap is built.

It is saved to and loaded from one file (:mod:`vcs.irep.file_format`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import JointPeriods, joint_span
from vcs._validation import check_images, check_q
from vcs.errors import FileFormatError, InputError
from vcs.irep.compressed_query import CompressedQuery
from vcs.irep.fidelity_report import FidelityReport
from vcs.irep.file_format import MAP_NAMES, PICTURE_MODEL, read_members, write_members
from vcs.irep.file_header import stored_periods
from vcs.irep.settings import DiscoverSettings
from vcs.maps.distinguishability import DistinguishabilityReport, distinguishability, plot_pairs
from vcs.maps.picture_model import PictureModel
from vcs.maps.query import (
    LOCATE_TOLERANCE,
    QueryBatch,
    QueryResult,
    VisualQuery,
    reconstruction_weights,
)
from vcs.maps.sensorimotor import SensorimotorMap
from vcs.sense.camera_model import UNSEEN_NOISE, CameraModel, Compression
from vcs.sense.features import feature_noise_energy
from vcs.sense.masks import pack_masks, unpack_masks
from vcs.sense.quiet import quiet_floor
from vcs.sense.segmentation import BackgroundSubtractor
from vcs.space.graph import NeighbourhoodGraph

__all__ = ["IRepresentation"]


#: Pictures whose jackknife spread is computed at once: bounds the (rows, k, n_features)
#: float64 block to tens of MB.
_SPREAD_CHUNK = 256


class IRepresentation:
    """The robot's i-representation (paper, section IV), as built by :func:`discover`.

    Attributes
    ----------
    dof : int
        Degrees of freedom ``n``: the dimension of the VCS.
    images : ndarray of shape (N, H, W, 3), uint8
        The sightings (the nodes' images), the fitted ones first, then any added.
    masks : ndarray of shape (N, H, W), bool
        Robot silhouettes of the sightings (for the visual collision test of algorithm 2).
    background : ndarray of shape (H, W, 3), uint8
        The empty-workspace image the masks were segmented against.
    q : ndarray of shape (N, n_joints)
        The sightings' motor commands.
    joint_names : tuple of str
        One name per joint.
    graph : NeighbourhoodGraph
        The symmetric neighbourhood graph of the sightings (image-distance edge lengths).
    forward_map : SensorimotorMap
        ``f: q -> v``.
    inverse_map : SensorimotorMap
        ``f^-1: v -> q``.
    querier : VisualQuery
        The visual-querying procedure; it holds the sightings' features and ``v``.
    residual_variance : ndarray of shape (max_dim,)
        The Isomap residual-variance curve of the DOF estimate (NaN when ``dof`` was given).
    dof_evidence : str
        Why this DOF (the estimator's account).
    n_fitted : int
        Sightings the manifold was fitted on; the rest were added without refitting.
    settings : DiscoverSettings
        The settings :func:`vcs.discover` ran with (:func:`vcs.refit` reuses them).
    fidelity : FidelityReport or None
        Per joint, how precisely pictures locate it, the DOF against the commands and the
        distinguishability check (:func:`vcs.joint_fidelity`), measured by :func:`discover`
        on the fitted sightings; None for files of format version 1.
    picture_model : PictureModel or None
        The robot's picture of itself, which places queried pictures between the sightings
        (:mod:`vcs.maps.picture_model`); None when :func:`discover` did not need one.
    periods : JointPeriods
        The joints that turn full circles (:mod:`vcs.maps.turns`): located commands are
        averaged and compared on their circle, and come back within the sighted turn. The
        VCS is cut at each such joint's seam (its graph joins commands, not across the
        seam), so ``f`` and ``f^-1`` read and give the commands as numbers.
    sightings_note : str or None
        What :func:`discover` corrected in the sightings or dropped from them before
        discovery (:func:`vcs.irep.steady_sightings`: the light, the camera's nudges, frames
        with something besides the robot in them, with counts); None when it took them as
        they were.
    step_seconds : dict of str to float
        Wall-clock seconds of each step of the :func:`discover` run that made this
        representation, in order (``"silhouettes"``, ``"neighbourhood graph"``, ``"vcs"``,
        ``"dof"``, ``"smoothing"``, ``"query"``, ``"maps"``, ``"fidelity"``, and
        ``"picture model"`` where one was tried); empty for a
        loaded one (timings are not stored in files).
    """

    def __init__(
        self,
        *,
        dof: int,
        images: NDArray[np.uint8],
        masks: NDArray[np.bool_],
        background: NDArray[np.uint8],
        q: NDArray[np.float64],
        joint_names: Sequence[str],
        graph: NeighbourhoodGraph,
        forward_map: SensorimotorMap,
        inverse_map: SensorimotorMap,
        querier: VisualQuery,
        residual_variance: NDArray[np.float64],
        dof_evidence: str,
        n_fitted: int,
        settings: DiscoverSettings,
        fidelity: FidelityReport | None = None,
        picture_model: PictureModel | None = None,
        periods: JointPeriods | None = None,
    ) -> None:
        self.dof = int(dof)
        self.images = images
        self.masks = masks
        self.background = background
        self.q = q
        self.joint_names = tuple(joint_names)
        self.graph = graph
        self.forward_map = forward_map
        self.inverse_map = inverse_map
        self.querier = querier
        self.residual_variance = residual_variance
        self.dof_evidence = dof_evidence
        self.n_fitted = int(n_fitted)
        self.settings = settings
        self.fidelity = fidelity
        self.picture_model = picture_model
        self.periods = JointPeriods.none(q.shape[1]) if periods is None else periods
        self.sightings_note: str | None = None
        self.step_seconds: dict[str, float] = {}

    # -- what it holds --------------------------------------------------------------------

    @property
    def v(self) -> NDArray[np.float64]:
        """VCS coordinates of the nodes, shape (N, dof)."""
        return self.querier.v_

    @property
    def n_sightings(self) -> int:
        """Number of nodes."""
        return len(self.q)

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)`` of the sightings."""
        return tuple(int(s) for s in self.images.shape[1:])  # type: ignore[return-value]

    @property
    def joint_range(self) -> NDArray[np.float64]:
        """Range spanned by each joint over the sightings."""
        return self.q.max(axis=0) - self.q.min(axis=0)

    def __repr__(self) -> str:
        rmse = ", ".join(
            f"{n}={e:.3g}"
            for n, e in zip(self.joint_names, self.inverse_map.validation_rmse_, strict=True)
        )
        return (
            f"IRepresentation(dof={self.dof}, n_sightings={self.n_sightings} "
            f"({self.n_fitted} fitted), joints={list(self.joint_names)}, "
            f"inverse-map held-out RMSE: {rmse})"
        )

    # -- the maps -------------------------------------------------------------------------

    def forward(self, q: ArrayLike) -> NDArray[np.float64]:
        """``f(q)``: VCS coordinates of commands, ``(n_joints,) -> (dof,)`` or batched."""
        arr = np.asarray(q, dtype=np.float64)
        single = arr.ndim == 1
        if single and arr.shape[0] != len(self.joint_names):
            raise InputError(
                f"q must have {len(self.joint_names)} values "
                f"({', '.join(self.joint_names)}), got {arr.shape[0]}"
            )
        out = self.forward_map.predict(arr[None] if single else arr)
        return out[0] if single else out

    def inverse(self, v: ArrayLike) -> NDArray[np.float64]:
        """``f^-1(v)``: commands of VCS coordinates, ``(dof,) -> (n_joints,)`` or batched."""
        arr = np.asarray(v, dtype=np.float64)
        single = arr.ndim == 1
        if single and arr.shape[0] != self.dof:
            raise InputError(f"v must have dof = {self.dof} values, got {arr.shape[0]}")
        out = self.inverse_map.predict(arr[None] if single else arr)
        return out[0] if single else out

    # -- visual querying (algorithm 1, step 5) --------------------------------------------

    def _query_images(self, images: ArrayLike, name: str) -> NDArray[np.uint8]:
        return check_images(images, name, shape=self.image_shape, single=True)

    def query_many(
        self,
        images: ArrayLike,
        *,
        tolerance: float = LOCATE_TOLERANCE,
        correct: bool = True,
    ) -> QueryBatch:
        """Visual querying of a stack of images ``(n, H, W, 3)``; see :meth:`query`."""
        imgs = self._query_images(images, "images")
        if imgs.ndim == 3:
            imgs = imgs[None]
        if not correct:
            return self.locate_features(self.querier.preprocess(imgs), tolerance=tolerance)
        fixes = [self.camera.correct(im) for im in imgs]
        feats, noisy = self.picture_features(
            np.stack([f.image for f in fixes]), [f.compression is not None for f in fixes]
        )
        return self.locate_features(
            feats,
            tolerance=tolerance,
            noise_std=np.array([f.noise_std for f in fixes]),
            noisy_share=noisy,
            camera=tuple(f.problem for f in fixes),
            compression=[f.compression for f in fixes],
        )

    def picture_features(
        self, images: NDArray[np.uint8], compressed: ArrayLike = False
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """The features of pictures ``(n, H, W, 3)`` in the sightings' light and camera
        (:meth:`CameraModel.correct`): their floor quieted as the sightings' was
        (:func:`~vcs.sense.quiet.quiet_floor`, where :attr:`DiscoverSettings.quiet_floor`),
        then :meth:`VisualQuery.preprocess`; and per picture the share of its pixels that
        keep their noise (1 where none was quieted), which :meth:`discounted_residuals`
        scales the noise's energy by. The pictures found ``compressed`` (one flag for all or
        per picture: a JPEG the sightings were not) are left as taken: they are judged
        against the sightings compressed alike (:class:`CompressedQuery`), which were not
        quieted either."""
        share = np.ones(len(images))
        quiet = ~np.broadcast_to(np.asarray(compressed, dtype=bool), (len(images),))
        if not self.settings.quiet_floor or not quiet.any():
            return np.asarray(self.querier.preprocess(images)), share
        out = images.copy()
        quieted, kept = quiet_floor(images[quiet], self.background, self.camera.floor)
        out[quiet] = quieted
        if kept is not None:
            share[quiet] = kept.mean(axis=(1, 2))
        return np.asarray(self.querier.preprocess(out)), share

    @property
    def camera(self) -> CameraModel:
        """The sightings' camera (:class:`~vcs.sense.camera_model.CameraModel`): its empty
        workspace, the pixels no pose changes, its noise. Every picture queried is first
        brought back to it (light, a nudged camera); built on first use."""
        if getattr(self, "_camera", None) is None:
            seg = self.settings.segmentation
            self._camera = CameraModel.from_sightings(
                self.images[: self.n_fitted],
                self.masks[: self.n_fitted],
                self.background,
                threshold=seg.threshold,
            )
        return self._camera

    @property
    def compressed_query(self) -> CompressedQuery:
        """How JPEG pictures' query residuals are judged: against the sightings compressed
        alike (:class:`~vcs.irep.compressed_query.CompressedQuery`); built on first use."""
        if getattr(self, "_compressed_query", None) is None:
            self._compressed_query = CompressedQuery(self)
        return self._compressed_query

    def discounted_residuals(
        self, residual: ArrayLike, noise_std: ArrayLike, noisy_share: ArrayLike = 1.0
    ) -> NDArray[np.float64]:
        """Normalised query residuals with the part that the pictures' own sensor noise
        (``noise_std`` grey levels, beyond the sightings'; with :data:`UNSEEN_NOISE` more where
        the camera model can see a nudge, :attr:`CameraModel.registrable`)
        adds taken out: what the acceptance threshold, calibrated on the sightings' noise, is
        compared with. Pixel noise of standard deviation ``s`` adds ``s^2`` times
        :func:`~vcs.sense.features.feature_noise_energy` to a residual's square, of which
        a picture whose floor was quieted (:meth:`picture_features`) keeps ``noisy_share``
        (per row; the blur weighs the frame's pixels nearly alike)."""
        r = np.asarray(residual, dtype=np.float64) * self.querier.residual_scale_
        # UNSEEN_NOISE more: what a real camera adds that the still pixels cannot show
        # (demosaicing, a JPEG vcs does not find: judged_residuals), independent of the
        # sensor's noise, so their variances add. Only where the camera model sees a nudge:
        # on a plain floor a camera moved by a pixel shows only in the residual, which must
        # then stay as strict as it was.
        floor = UNSEEN_NOISE if self.camera.registrable else 0.0
        seen = np.hypot(np.asarray(noise_std, dtype=np.float64), floor)
        extra = np.maximum(seen**2 - self.camera.noise_std**2, 0.0)
        # The 99th percentile of what the noise adds: the threshold is a high quantile too.
        energy = feature_noise_energy(self.image_shape, float(self.querier.blur), quantile=0.99)
        kept = energy * np.asarray(noisy_share, dtype=np.float64)
        return np.sqrt(np.maximum(r * r - extra * kept, 0.0)) / self.querier.residual_scale_

    def locate_features(
        self,
        features: ArrayLike,
        *,
        exclude: ArrayLike | None = None,
        tolerance: float = LOCATE_TOLERANCE,
        noise_std: ArrayLike | None = None,
        noisy_share: ArrayLike = 1.0,
        camera: tuple[str | None, ...] | None = None,
        compression: Sequence[Compression | None] | None = None,
    ) -> QueryBatch:
        """Visual querying of pictures already turned into features
        (``self.querier.preprocess``); see :meth:`query`. ``exclude`` (one sighting index
        per row) leaves a sighting out of its own row's neighbours; ``noise_std`` (per row)
        is the pictures' own sensor noise, discounted before the residual is judged
        (:meth:`discounted_residuals`), of which ``noisy_share`` is left after the floor is
        quieted (:meth:`picture_features`); ``camera`` (per row) what the camera model found
        changed beyond repair, which makes a row unknown; ``compression`` (per row) how a
        JPEG picture was taken, or None: its residual is judged against its neighbours
        taken alike (:class:`~vcs.irep.compressed_query.CompressedQuery`)."""
        feats = np.asarray(features)
        v, residual, idx, w = self.querier.locate_features(feats, exclude=exclude)
        q, v, q_local = self.place(feats, v, idx, w)
        spread = self.locate_spread(feats, q, idx)
        judged, problems = self.judged_residuals(
            feats, idx, residual, noise_std, compression, noisy_share
        )
        if camera is not None:
            problems = [c if c is not None else p for c, p in zip(camera, problems, strict=True)]
        return self._batch(
            v, q, residual, idx, w, q_local, spread, tolerance, judged, tuple(problems)
        )

    def judged_residuals(
        self,
        features: NDArray[np.floating],
        neighbours: NDArray[np.int64],
        residual: NDArray[np.float64],
        noise_std: ArrayLike | None = None,
        compression: Sequence[Compression | None] | None = None,
        noisy_share: ArrayLike = 1.0,
    ) -> tuple[NDArray[np.float64], list[str | None]]:
        """The query residuals of pictures (their ``features``, ``neighbours`` and raw
        ``residual``) as the acceptance threshold judges them: their sensor noise taken out
        (:meth:`discounted_residuals`), a JPEG picture's against its neighbours compressed
        alike (:class:`~vcs.irep.compressed_query.CompressedQuery`); and per row a line
        naming why it is refused whatever its residual, or None."""
        judged = (
            residual
            if noise_std is None
            else self.discounted_residuals(residual, noise_std, noisy_share)
        )
        if compression is None or all(c is None for c in compression):
            return np.asarray(judged, dtype=np.float64), [None] * len(judged)
        noise = None if noise_std is None else np.asarray(noise_std, dtype=np.float64)
        return self.compressed_query.judged(
            features, neighbours, list(compression), noise, np.asarray(judged)
        )

    def _batch(
        self,
        v: NDArray[np.float64],
        q: NDArray[np.float64],
        residual: NDArray[np.float64],
        neighbours: NDArray[np.int64],
        weights: NDArray[np.float64],
        q_local: NDArray[np.float64],
        spread: NDArray[np.float64],
        tolerance: float,
        judged: NDArray[np.float64] | None = None,
        camera: tuple[str | None, ...] | None = None,
    ) -> QueryBatch:
        resolved = spread <= tolerance * joint_span(self.q)
        problems = (None,) * len(v) if camera is None else tuple(camera)
        intact = np.array([p is None for p in problems], dtype=bool)
        judged = residual if judged is None else judged
        return QueryBatch(
            v=v,
            q=q,
            residual=residual,
            known=(judged <= self.querier.threshold_) & resolved.all(axis=1) & intact,
            neighbours=neighbours,
            weights=weights,
            q_local=q_local,
            spread=spread,
            resolved=resolved,
            camera=problems,
        )

    def locate_spread(
        self, features: ArrayLike, q: ArrayLike, neighbours: ArrayLike
    ) -> NDArray[np.float64]:
        """How uncertain located commands are, per joint (:attr:`QueryResult.spread`).

        Parameters
        ----------
        features : array-like of shape (n, n_features)
            The pictures' features (``self.querier.preprocess``).
        q : array-like of shape (n, n_joints)
            Where they were located.
        neighbours : array-like of int, shape (n, k)
            The sightings they were reconstructed from.

        Returns
        -------
        ndarray of shape (n, n_joints), in the joints' units
            With a picture model and its held-out errors (:attr:`fidelity`), the larger of
            those errors and how far another command lies whose expected picture fits as
            well (:meth:`PictureModel.ambiguity`); else the larger of the inverse map's
            held-out error (``q = f^-1(v)``) and :meth:`jackknife_spread`. Small where the
            picture pins the joint down, large for a joint the camera barely sees.
        """
        feats = np.asarray(features)
        idx = np.asarray(neighbours, dtype=np.int64)
        if self.picture_model is not None and self.fidelity is not None:
            held_out = np.array([j.query_error for j in self.fidelity.joints])
            other = self.picture_model.ambiguity(feats, np.asarray(q), self.q[idx])
            return np.fmax(held_out[None], other)
        # fmax: a map trained without a validation split has no held-out error (NaN).
        inverse = np.asarray(self.inverse_map.validation_rmse_, dtype=np.float64)
        return np.fmax(inverse[None], self.jackknife_spread(feats, idx))

    def jackknife_spread(self, features: ArrayLike, neighbours: ArrayLike) -> NDArray[np.float64]:
        """The jackknife standard error of the neighbours' commands under the reconstruction
        weights (``q_local``), per picture and joint: each of its ``k`` neighbours left out
        in turn, the picture reconstructed from the rest, ``sqrt((k - 1) / k * sum (q_i -
        mean)^2)`` (on the circle for a full-turn joint).

        Parameters
        ----------
        features : array-like of shape (n, n_features)
        neighbours : array-like of int, shape (n, k)

        Returns
        -------
        ndarray of shape (n, n_joints), in the joints' units
        """
        neighbours = np.asarray(neighbours, dtype=np.int64)
        n, k = neighbours.shape
        x = np.asarray(features).astype(np.float64)
        estimates = np.empty((n, k, self.q.shape[1]))
        for drop in range(k):
            rest = np.delete(neighbours, drop, axis=1)
            # A chunk of rows at a time: the (rows, k - 1, n_features) block stays small.
            for s in range(0, n, _SPREAD_CHUNK):
                block = rest[s : s + _SPREAD_CHUNK]
                near = self.querier.features_[block].astype(np.float64)
                w = reconstruction_weights(x[s : s + _SPREAD_CHUNK], near, self.querier.reg)
                estimates[s : s + _SPREAD_CHUNK, drop] = self.periods.mean(w, self.q[block])
        centre = self.periods.mean(np.full((n, k), 1.0 / k), estimates)
        offsets = self.periods.difference(estimates, centre[:, None])
        return np.sqrt((k - 1) / k * np.sum(offsets * offsets, axis=1))

    def place(
        self,
        features: NDArray[Any],
        v: NDArray[np.float64],
        neighbours: NDArray[np.int64],
        weights: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The commands ``q`` and VCS coordinates ``v`` of pictures the querier has
        reconstructed (their ``features``, ``v``, ``neighbours`` and ``weights``), and the
        neighbours' commands under the weights, ``q_local``; see :meth:`query`."""
        q_local = self.periods.mean(weights, self.q[neighbours])
        if self.picture_model is not None:
            # Between the sightings: the command whose expected picture is nearest, found
            # from the neighbours' commands, and its place in the VCS.
            q = self.picture_model.locate(features, q_local, alternatives=self.q[neighbours])
            return q, self.forward_map.predict(q), q_local
        q, v = self.inverse_map.predict(v), v.copy()
        # Neighbours on both sides of a full turn's seam, where the VCS is cut: their v
        # average to the middle of the turn, their commands on the circle do not.
        seam = self.periods.straddles(self.q[neighbours])
        if seam.any():
            q[seam] = q_local[seam]
            v[seam] = self.forward_map.predict(q_local[seam])
        return q, v, q_local

    def query(self, image: ArrayLike) -> QueryResult:
        """Where is the robot in this picture? (paper, algorithm 1, step 5)

        The image is reconstructed from its ``k`` nearest sightings in image space with
        affine LLE weights ``w``; ``v = sum_j w_j v^(j)`` and ``q = f^-1(v)``. With a
        :attr:`picture_model`, ``q`` is instead the command whose expected picture is
        nearest the image, searched from the neighbours' commands ``sum_j w_j q^(j)``, and
        ``v = f(q)``.

        Parameters
        ----------
        image : array-like of shape (H, W, 3), uint8
            A picture from the sightings' camera.

        Returns
        -------
        QueryResult
            ``v``, ``q``, the normalised residual and ``known`` (False when the image is
            unlike any sighting: its ``q`` is not to be trusted).

        Raises
        ------
        InputError
            An image of another shape or dtype than the sightings.
        """
        img = np.asarray(image)
        if img.ndim != 3:
            raise InputError(
                f"image must have shape {self.image_shape}, got {img.shape}; "
                "use query_many for a stack"
            )
        return self.query_many(img)[0]

    # -- growing the sighting set (section V-A) -------------------------------------------

    def add_sightings(
        self, images: ArrayLike, q: ArrayLike, *, allow_unknown: bool = False
    ) -> QueryBatch:
        """Add sightings to the VCS and the graph without refitting the manifold.

        Each new sighting is placed at ``v = sum_j w_j v^(j)`` by the weights of its
        neighbours among the sightings before it, and joins the neighbourhood graph with
        edges to its ``k`` nearest (and from those sightings that now count it among their
        ``k`` nearest). The maps are not retrained and the manifold is not refitted; call
        :meth:`refit` for that.

        Parameters
        ----------
        images : array-like of shape (n, H, W, 3), uint8
        q : array-like of shape (n, n_joints)
            Their commands (the robot knows what it did).
        allow_unknown : bool, default=False
            Add sightings even when they are unlike any existing one (residual above the
            threshold); their ``v`` is then an extrapolation.

        Returns
        -------
        QueryBatch
            How each new sighting was placed (``q`` is ``f^-1`` of its ``v``, for comparison
            with the given command).

        Raises
        ------
        InputError
            Bad shapes, non-finite ``q``, or unknown sightings without ``allow_unknown``
            (then nothing is added).
        """
        imgs = self._query_images(images, "images")
        # Within one turn of each joint that turns full circles, as discover keeps them.
        qa = self.periods.wrap(check_q(q, len(imgs), len(self.joint_names)))
        feats, _ = self.picture_features(imgs)
        # Check before changing anything: a refusal must leave the representation as it was.
        _, residual, _, _ = self.querier.locate_features(feats)
        unknown = np.flatnonzero(residual > self.querier.threshold_)
        if unknown.size and not allow_unknown:
            raise InputError(
                f"{unknown.size} of {len(imgs)} new sightings are unlike any sighting "
                f"(residual above {self.querier.threshold_:.3g}; indices {unknown[:10].tolist()}"
                "); pass allow_unknown=True to add them anyway, or refit"
            )
        n_old = self.n_sightings
        v_new, res_new, nbrs, weights, edges = self.querier.add_features(feats)
        g = self.graph
        rows = np.repeat(np.arange(n_old, dtype=np.int64), np.diff(g.indptr))
        e = np.asarray(edges, dtype=np.float64).reshape(-1, 3)
        self.graph = NeighbourhoodGraph.from_edges(
            n_old + len(imgs),
            np.concatenate([rows, e[:, 0].astype(np.int64)]),
            np.concatenate([g.indices, e[:, 1].astype(np.int64)]),
            np.concatenate([g.weights, e[:, 2]]),
        )
        # The median of the one stored background image is that image: the same subtraction
        # as the fitted sightings had.
        sub = self.subtractor()
        self.images = np.concatenate([self.images, imgs])
        self.masks = np.concatenate([self.masks, sub.transform(imgs)])
        self.q = np.concatenate([self.q, qa])
        q_new = self.inverse_map.predict(v_new)
        spread = self.locate_spread(feats, q_new, nbrs)
        q_local = self.periods.mean(weights, self.q[nbrs])
        return self._batch(v_new, q_new, res_new, nbrs, weights, q_local, spread, LOCATE_TOLERANCE)

    def subtractor(self, background: ArrayLike | None = None) -> BackgroundSubtractor:
        """A background subtractor with the settings the silhouettes were made with, fitted
        to ``background`` (default the sightings' own empty workspace): new pictures are
        segmented alike."""
        seg = self.settings.segmentation
        sub = BackgroundSubtractor(threshold=seg.threshold, min_area=seg.min_area)
        return sub.fit(self.background if background is None else background)

    # -- the visual-distinguishability check (figure 3) -----------------------------------

    def check_distinguishability(
        self, *, threshold: float = 0.2, plot: str | Path | None = None, max_pairs: int = 6
    ) -> DistinguishabilityReport:
        """Find sightings that are image-space neighbours but far apart in q.

        Parameters
        ----------
        threshold : float, default=0.2
            RMS command difference, as a fraction of the joint ranges, above which a
            neighbour pair is reported.
        plot : str or Path, optional
            Write the worst pairs' images side by side to this PNG.
        max_pairs : int, default=6
            Pairs drawn in the PNG.

        Returns
        -------
        DistinguishabilityReport
            Its :meth:`~DistinguishabilityReport.summary` says whether to trust plans.
        """
        report = distinguishability(
            self.querier.knn_indices_,
            self.querier.knn_distances_,
            self.q,
            threshold=threshold,
            periods=self.periods,
        )
        if plot is not None:
            plot_pairs(report, self.images, plot, q=self.q, max_pairs=max_pairs)
        return report

    # -- files ----------------------------------------------------------------------------

    def _members(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        vq = self.querier
        arrays: dict[str, NDArray[Any]] = {
            "images": self.images,
            "masks": pack_masks(self.masks),
            "background": self.background,
            "q": self.q,
            "v": vq.v_,
            "features": vq.features_,
            "knn_indices": vq.knn_indices_,
            "knn_distances": vq.knn_distances_,
            "loo_residuals": vq.loo_residuals_,
            "graph_indptr": self.graph.indptr,
            "graph_indices": self.graph.indices,
            "graph_weights": self.graph.weights,
            "residual_variance": np.asarray(self.residual_variance, dtype=np.float64),
        }
        maps = {}
        for name, m in zip(MAP_NAMES, (self.forward_map, self.inverse_map), strict=True):
            config, arrs = m.to_arrays()
            maps[name] = config
            arrays.update({f"{name}.{k}": a for k, a in arrs.items()})
        picture = None
        if self.picture_model is not None:
            picture, arrs = self.picture_model.to_arrays()
            arrays.update({f"{PICTURE_MODEL}.{k}": a for k, a in arrs.items()})
        header = {
            "picture_model": picture,
            "dof": self.dof,
            "n_fitted": self.n_fitted,
            "joint_names": list(self.joint_names),
            "joint_periods": [float(p) for p in self.periods.periods],
            "dof_evidence": self.dof_evidence,
            "sightings_note": self.sightings_note,
            "settings": self.settings.to_dict(),
            "fidelity": None if self.fidelity is None else self.fidelity.to_record(),
            "querier": {
                "n_neighbors": int(vq.n_neighbors),
                "reg": float(vq.reg),
                "blur": float(vq.blur),
                "threshold": None if vq.threshold is None else float(vq.threshold),
                "residual_scale": float(vq.residual_scale_),
                "threshold_in_use": float(vq.threshold_),
            },
            "maps": maps,
        }
        return header, arrays

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the i-representation to one file, atomically (:mod:`vcs.irep.file_format`).

        Returns
        -------
        pathlib.Path
        """
        return write_members(path, *self._members())

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, device: str | None = "cpu") -> IRepresentation:
        """Read a file written by :meth:`save`; safe on files from strangers.

        Parameters
        ----------
        path : path-like
        device : str, optional
            Torch device for the maps; default CPU (None picks CUDA when available).

        Raises
        ------
        FileNotFoundError
            ``path`` does not exist.
        FileFormatError
            Not a vcs i-representation, another format version, a truncated or corrupt
            file, a member of a dtype other than plain numbers (a pickled object), shapes
            that disagree with the header or with each other, or invalid settings.
        """
        header, arrays = read_members(path)
        try:
            return cls._from_members(header, arrays, device)
        except (InputError, KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"{path}: inconsistent i-representation ({exc})") from exc

    @classmethod
    def _from_members(
        cls, header: dict[str, Any], arrays: dict[str, NDArray[Any]], device: str | None
    ) -> IRepresentation:
        qp = header["querier"]
        querier = VisualQuery.from_state(
            {
                "n_neighbors": int(qp["n_neighbors"]),
                "reg": float(qp["reg"]),
                "blur": float(qp["blur"]),
                "threshold": qp["threshold"],
            },
            arrays["features"],
            arrays["v"],
            arrays["knn_indices"],
            arrays["knn_distances"],
            arrays["loo_residuals"],
            float(qp["residual_scale"]),
            float(qp["threshold_in_use"]),
            int(header["n_fitted"]),
        )
        maps = [
            SensorimotorMap.from_arrays(
                header["maps"][name],
                {k.split(".", 1)[1]: a for k, a in arrays.items() if k.startswith(name + ".")},
                device=device,
            )
            for name in MAP_NAMES
        ]
        h, w = arrays["images"].shape[1:3]
        graph = NeighbourhoodGraph(
            arrays["graph_indptr"], arrays["graph_indices"], arrays["graph_weights"]
        )
        irep = cls(
            dof=int(header["dof"]),
            images=arrays["images"],
            masks=unpack_masks(arrays["masks"], (h, w)),
            background=arrays["background"],
            q=arrays["q"],
            joint_names=[str(j) for j in header["joint_names"]],
            graph=graph,
            forward_map=maps[0],
            inverse_map=maps[1],
            querier=querier,
            residual_variance=arrays["residual_variance"],
            dof_evidence=str(header["dof_evidence"]),
            n_fitted=int(header["n_fitted"]),
            settings=DiscoverSettings.from_dict(header["settings"]),
        )
        irep.periods = JointPeriods.of(stored_periods(header), irep.q)
        irep.sightings_note = header.get("sightings_note")
        picture = header.get("picture_model")
        if picture is not None:
            prefix = PICTURE_MODEL + "."
            irep.picture_model = PictureModel.from_arrays(
                picture,
                {k[len(prefix) :]: a for k, a in arrays.items() if k.startswith(prefix)},
                device=device,
            )
        record = header.get("fidelity")
        if record is not None:
            irep.fidelity = FidelityReport.from_record(record, irep.check_distinguishability())
        return irep
