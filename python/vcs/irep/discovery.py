"""Algorithm 1 of the paper end to end: from sightings to the i-representation.

Each product is made once and handed on: the image features and their neighbours serve the
graph, the DOF estimate and visual querying; the one Isomap eigendecomposition gives both the
residual-variance curve of the DOF estimate and the VCS at the chosen dimension (the VCS at
dimension ``n`` is the first ``n`` axes of classical MDS at any larger dimension).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._joints import JointPeriods, joint_span, still_joints
from vcs._memory import require_memory
from vcs._progress import progress_bar, stage_bar
from vcs._validation import check_images, check_q
from vcs.errors import DofWarning, InputError, SightingsWarning
from vcs.irep.fidelity import command_dimension, joint_fidelity
from vcs.irep.fidelity_report import READING_HIGH, FidelityReport
from vcs.irep.representation import IRepresentation
from vcs.irep.settings import DiscoverSettings
from vcs.irep.steady_sightings import steady_sightings
from vcs.maps.joint_training import JointEpochCallback, fit_jointly
from vcs.maps.picture_model import PictureModel
from vcs.maps.query import VisualQuery
from vcs.maps.sensorimotor import SensorimotorMap
from vcs.maps.turns import joint_periods
from vcs.sense.camera_model import CameraModel, features_noise
from vcs.sense.features import estimate_noise_std, preprocess_images
from vcs.sense.quiet import quiet_floor
from vcs.sense.segmentation import BackgroundSubtractor
from vcs.space.dimension import (
    DofEstimate,
    NoiseModel,
    estimate_dof_from_features,
    neighbours_needed,
    noise_model,
)
from vcs.space.graph import (
    KnnGraph,
    Neighbours,
    centre_varying,
    check_geodesics_fit,
    command_neighbours,
    exact_neighbours,
    graph_from_neighbours,
)
from vcs.space.harmonics import nonharmonic_axes
from vcs.space.isomap import Isomap
from vcs.space.smoothing import smooth_embedding

__all__ = ["discover", "refit"]


#: The least memory discover takes beside the pictures, in units of the pictures' own bytes.
_WORKING_COPIES = 4


def discover(
    images: ArrayLike,
    q: ArrayLike,
    settings: DiscoverSettings | None = None,
    *,
    masks: ArrayLike | None = None,
    background: ArrayLike | None = None,
    joint_names: Sequence[str] | None = None,
    periods: str | Mapping[str, float] | Sequence[float] | None = "auto",
    progress: bool = True,
    device: str | None = None,
    **overrides: Any,
) -> IRepresentation:
    """Run algorithm 1 of the paper on sightings and return the i-representation.

    Parameters
    ----------
    images : array-like of shape (N, H, W, 3), uint8
        The sightings ``I^(i)`` of one camera.
    q : array-like of shape (N, n_joints)
        The commands ``q^(i)`` that produced them. With ``neighbourhoods="commands"`` (the
        default) they choose which sightings the neighbourhood graph joins; its edge lengths,
        and so the VCS's geometry, are image distances. The maps (step 4) learn from them.
        The DOF estimate reads the residual-variance curve of that same graph (so with
        ``"commands"`` the commands choose its neighbours, the images its lengths: a joint
        the camera does not see adds no length and no dimension) beside estimators on the
        image features alone (:mod:`vcs.space.dimension`).
    settings : DiscoverSettings, optional
        How to run each step; default ``DiscoverSettings()``.
    masks : array-like of shape (N, H, W), bool, optional
        Robot silhouettes; default background subtraction (:mod:`vcs.sense`).
    background : array-like of shape (H, W, 3) or (M, H, W, 3), uint8, optional
        Pictures of the empty workspace for the subtraction; default the sightings' median.
    joint_names : sequence of str, optional
        Names of the joints; default ``q0, q1, ...``.
    periods : "auto", mapping of str to float, sequence of float or None, default="auto"
        The joints that turn full circles (no stops), whose commands ``q`` and ``q + period``
        are one pose. ``"auto"``: those whose commands cover a whole turn (2 pi, or 360)
        and whose pictures close up across the seam (:func:`vcs.maps.turns.full_turns`);
        ``None``: none; or ``{joint name: period}``, or one period per joint (0: no wrap).
        The sightings' commands of such a joint are kept within one turn, from their least
        (``irep.q``): commands that count whole turns are found only when given here.
    progress : bool, default=True
        Show a progress bar of the steps.
    device : str, optional
        Torch device for training the maps; default CUDA when available, else CPU.
    **overrides
        Fields of :class:`DiscoverSettings` to change, such as ``dof=2`` or ``smoothing=0``.

    Returns
    -------
    IRepresentation

    Raises
    ------
    InputError
        Images not ``(N, H, W, 3)`` uint8; ``q`` not one finite row per image; bad masks;
        bad or unknown settings; too few sightings.
    DisconnectedGraphError
        The image-space k-NN graph falls apart and ``disconnected="raise"``.
    """
    s = (settings or DiscoverSettings()).replace(**overrides)
    imgs = check_images(images)
    n = len(imgs)
    qa = check_q(q, n)
    names = (
        tuple(joint_names)
        if joint_names is not None
        else tuple(f"q{i}" for i in range(qa.shape[1]))
    )
    if len(names) != qa.shape[1]:
        raise InputError(f"{len(names)} joint_names for {qa.shape[1]} joints")
    still = still_joints(qa)
    if still.size:
        held = ", ".join(f"{names[j]} (always {qa[0, j]:.6g})" for j in still)
        raise InputError(
            f"{still.size} of the {qa.shape[1]} joints never move in the commands: {held}. "
            "The pictures can tell nothing of a joint that never moved, and a joint report "
            "would call it resolved: leave it out of q (Sightings.moving_joints() does; "
            "vcs discover drops such joints, saying so; from a ROS bag, --joints names the "
            "ones to keep)"
        )
    k = s.n_neighbors
    if n < k + 2:
        raise InputError(f"{n} sightings; discover needs at least n_neighbors + 2 = {k + 2}")
    # Before minutes of silhouettes and neighbours: the geodesics between all sightings, and
    # the pictures' working copies (the floor quieted, silhouettes, the camera's and the
    # noise's looks, features in chunks): 4.4 times the pictures at 2000 of 480 x 640, 7
    # times at 50 of 1000 x 1000, so refused only where the least of those cannot fit.
    check_geodesics_fit(n, n)
    require_memory(
        _WORKING_COPIES * imgs.nbytes,
        f"discover's working copies of {n} pictures of {imgs.shape[1]} x {imgs.shape[2]}",
        remedy="give fewer pictures, or the pictures resized smaller: their features are "
        "blurred to about a dozen pixels a side whatever their size",
    )
    with stage_bar(_STEPS, desc="discover", enabled=progress) as stage:
        seconds: dict[str, float] = {}
        lap = _Lap(seconds)

        stage("one camera")
        note, features = None, None
        if s.sightings_camera == "auto" and masks is None:
            # Commands that count whole turns compared within one, where the periods are given.
            given = None if isinstance(periods, str) else joint_periods(periods, qa, names).wrap(qa)
            imgs, qa, features, background, note = _one_camera(imgs, qa, given, background, s)
            n = len(imgs)
            if n < k + 2:
                raise InputError(
                    f"{n} sightings are left once those with something besides the robot in "
                    f"them are dropped ({note}); discover needs at least n_neighbors + 2 = "
                    f"{k + 2}"
                )
        lap("one camera")

        stage("silhouettes")
        seg = s.segmentation
        sub = BackgroundSubtractor(threshold=seg.threshold, min_area=seg.min_area)
        sub.fit(imgs if background is None else background)
        if sub.background_.shape != imgs.shape[1:]:
            raise InputError(f"background is {sub.background_.shape}, the images {imgs.shape[1:]}")
        mask_arr = sub.transform(imgs) if masks is None else _check_masks(masks, imgs.shape[:3])
        lap("silhouettes")

        # Step 1: the features and their neighbourhood graph, once for everything after.
        stage("features")
        stage("noise")
        pixel_noise = _noise_std(imgs, mask_arr, sub.background_)
        # The floor's noise out of the features (vcs.sense.quiet); what is left is the noise
        # of the pixels something is on, which the DOF estimate then discounts.
        never_covered = np.logical_not(np.any(mask_arr, axis=0))
        quieted, kept = (
            quiet_floor(imgs, sub.background_, never_covered) if s.quiet_floor else (imgs, None)
        )
        if features is None or kept is not None:
            features = preprocess_images(quieted, s.blur)
        noise = noise_model(imgs, pixel_noise, s.blur, mask=kept)
        stage("nearest neighbours")
        neighbours = exact_neighbours(
            features, neighbours_needed(n, k, noise) if s.dof is None else k
        )
        stage("neighbourhood graph")
        image_neighbours = neighbours.first(k)
        turns = joint_periods(periods, qa, names, image_neighbours.indices)
        # One turn of each: a joint's commands given unwrapped (an encoder counting turns)
        # are the same poses as their values within the turn.
        qa = turns.wrap(qa)
        graph_neighbours = (
            command_neighbours(features, qa / joint_span(qa), k)
            if s.neighbourhoods == "commands"
            else image_neighbours
        )
        knn = _graph(features, graph_neighbours, s.disconnected)
        lap("neighbourhood graph")

        # Steps 2-3: one eigendecomposition for the residual-variance curve and the VCS.
        stage("VCS (Isomap)")
        extra = _HARMONIC_CANDIDATES if s.axes == "nonharmonic" else 0
        iso = Isomap(
            n_neighbors=k,
            n_components=min(n - 1, max(s.max_dim, s.dof or 1) + extra),
            geodesics=s.geodesics,
            random_state=s.random_state,
        ).fit_graph(knn.graph, progress=progress)
        rv = np.asarray(iso.residual_variance_[: s.max_dim], dtype=np.float64)
        lap("vcs")
        stage("DOF")
        image_dof = None
        if s.dof is None:
            estimate = _estimate(features, rv, noise, neighbours, knn, s, progress)
            image_dof = estimate.dof
            n_dof, evidence = _at_most_the_commands(estimate.dof, estimate.evidence, qa, s)
        else:
            n_dof, evidence = s.dof, f"dof = {s.dof} given"
        lap("dof")
        axes = (
            nonharmonic_axes(iso.embedding_[:, : n_dof + extra], n_dof)
            if s.axes == "nonharmonic"
            else np.arange(n_dof)
        )
        v = np.ascontiguousarray(iso.embedding_[:, axes])
        if s.smoothing:
            stage("VCS (tangent smoothing)")
            commands = qa / joint_span(qa) if s.tangents == "commands" else None
            v = smooth_embedding(
                features,
                v,
                knn.indices,
                strength=s.smoothing,
                commands=commands,
                progress=progress,
            )
        lap("smoothing")
        stage("visual query")
        querier = VisualQuery(n_neighbors=k, blur=s.blur).fit(features, v, image_neighbours)
        lap("query")

        # Step 4: the sensorimotor maps.
        stage("maps")
        map_params: dict[str, Any] = dict(
            hidden=s.hidden,
            max_epochs=s.max_epochs,
            patience=s.patience,
            learning_rate=s.learning_rate,
            schedule=s.schedule,
            random_state=s.random_state,
            device=device,
        )
        epochs = progress_bar(
            total=2 * s.max_epochs, desc="maps", unit="epoch", enabled=progress, position=1
        )
        # Both maps in one loop: their steps are too small to keep the machine busy one by one.
        forward_map, inverse_map = fit_jointly(
            [SensorimotorMap(**map_params), SensorimotorMap(**map_params)],
            [qa, v],
            [v, qa],
            on_epoch=_epoch_progress(epochs, ("f", "f^-1")),
        )
        epochs.update(2 * s.max_epochs - forward_map.n_epochs_ - inverse_map.n_epochs_)
        epochs.close()
        lap("maps")

        irep = IRepresentation(
            dof=n_dof,
            images=imgs,
            masks=mask_arr,
            background=sub.background_,
            q=qa,
            joint_names=names,
            graph=knn.graph,
            forward_map=forward_map,
            inverse_map=inverse_map,
            querier=querier,
            residual_variance=rv,
            dof_evidence=evidence,
            n_fitted=n,
            settings=s,
            periods=turns,
        )
        irep.sightings_note = note
        # What the camera sees of each joint, measured once here so that every user of the
        # representation (the file, the command line, the report) is told the same.
        stage("joint fidelity")
        irep.fidelity = joint_fidelity(irep, image_dof=image_dof)
        lap("fidelity")
        if s.picture_model == "always" or (
            s.picture_model == "auto" and not all(j.resolved for j in irep.fidelity.joints)
        ):
            stage("picture model")
            without = irep.fidelity
            irep.picture_model = _picture_model(qa, turns, features, s, device, progress)
            irep.fidelity = joint_fidelity(irep, image_dof=image_dof)
            if s.picture_model == "auto" and _mean_share(irep.fidelity) >= _mean_share(without):
                # Too few sightings for the model to place pictures better than their
                # neighbours do (a 3-link arm from 1500): the query stays as it was.
                irep.picture_model, irep.fidelity = None, without
            lap("picture model")
        irep.step_seconds = seconds
        return irep


#: The steps of :func:`discover`, as its progress bar names them.
_STEPS = (
    "one camera",
    "silhouettes",
    "features",
    "noise",
    "nearest neighbours",
    "neighbourhood graph",
    "VCS (Isomap)",
    "DOF",
    "VCS (tangent smoothing)",
    "visual query",
    "maps",
    "joint fidelity",
    "picture model",
)

#: Coordinates beyond the DOF among which the non-harmonic ones are chosen: a base joint's
#: second and third harmonics, and one of a second joint, can outrank a small joint.
_HARMONIC_CANDIDATES = 4


def refit(
    irep: IRepresentation,
    *,
    progress: bool = True,
    periods: str | Mapping[str, float] | Sequence[float] | None = "kept",
    **overrides: Any,
) -> IRepresentation:
    """Run :func:`discover` again on all of an i-representation's sightings (fitted and added
    with :meth:`~IRepresentation.add_sightings`), with its settings unless overridden, and its
    joints' periods unless ``periods`` is given (as :func:`discover` takes it); returns the
    new representation (``irep`` is unchanged)."""
    if isinstance(periods, str) and periods == "kept":
        periods = list(irep.periods.periods)
    return discover(
        irep.images,
        irep.q,
        irep.settings,
        masks=irep.masks,
        background=irep.background,
        joint_names=irep.joint_names,
        periods=periods,
        progress=progress,
        **overrides,
    )


def _one_camera(
    imgs: NDArray[np.uint8],
    q: NDArray[np.float64],
    wrapped: NDArray[np.float64] | None,
    background: ArrayLike | None,
    s: DiscoverSettings,
) -> tuple[
    NDArray[np.uint8], NDArray[np.float64], NDArray[np.float32], ArrayLike | None, str | None
]:
    """The sightings brought back to one camera (:func:`vcs.irep.steady_sightings`), their
    commands (compared as ``wrapped`` where given), their features, the background to
    subtract and a note of what changed (None: nothing did). What was dropped or corrected
    is said in a :class:`~vcs.errors.SightingsWarning`."""
    seg = s.segmentation
    steady = steady_sightings(
        imgs,
        q if wrapped is None else wrapped,
        background=background,
        threshold=seg.threshold,
        min_area=seg.min_area,
        blur=s.blur,
        n_neighbors=s.n_neighbors,
    )
    if not steady.changed:
        return imgs, q, steady.features, background, None
    note = steady.summary()
    warnings.warn(note, SightingsWarning, stacklevel=3)
    return steady.images, q[steady.kept], steady.features, steady.background, note


def _noise_std(
    imgs: NDArray[np.uint8], masks: NDArray[np.bool_], background: NDArray[np.uint8]
) -> float:
    """The sightings' pixel noise as their features hold it: the pixel-to-pixel estimate,
    unless the still pixels, blurred, show half as much again, the mark of compressed noise
    (JPEG keeps the noise's low frequencies and quantises away the high ones the
    pixel-to-pixel estimate reads; at noise 5 and quality 70 it reads 0.5 and the DOF
    estimate 6 for a 2-link arm)."""
    pixelwise = estimate_noise_std(imgs)
    camera = CameraModel(background, masks.mean(axis=0), pixelwise)
    return features_noise(pixelwise, camera.smooth_noise(imgs))


class _Lap:
    """Records the seconds since the previous lap under each step's name."""

    def __init__(self, seconds: dict[str, float]) -> None:
        self._seconds = seconds
        self._last = time.perf_counter()

    def __call__(self, step: str) -> None:
        now = time.perf_counter()
        self._seconds[step] = now - self._last
        self._last = now


def _epoch_progress(bar: Any, names: tuple[str, ...]) -> JointEpochCallback:
    """Advance ``bar`` by each map's epochs, showing the held-out error now and then."""

    def on_epoch(i: int, epoch: int, max_epochs: int, val_rmse: float) -> None:
        bar.update()
        if epoch % 10 == 0:
            bar.set_postfix_str(f"{names[i]}: held-out rms {val_rmse:.3g}")

    return on_epoch


def _picture_model(
    q: NDArray[np.float64],
    turns: JointPeriods,
    features: NDArray[np.float32],
    s: DiscoverSettings,
    device: str | None,
    progress: bool,
) -> PictureModel:
    model = PictureModel(max_epochs=s.picture_epochs, random_state=s.random_state, device=device)
    bar = progress_bar(
        total=model.max_epochs, desc="picture model", unit="epoch", enabled=progress, position=1
    )

    def on_epoch(epoch: int, max_epochs: int, val_rmse: float) -> None:
        bar.update()
        bar.set_postfix_str(f"val {val_rmse:.3g}")

    model.fit(q, features, periods=turns, on_epoch=on_epoch)
    bar.close()
    return model


def _at_most_the_commands(
    dof: int, evidence: str, q: NDArray[np.float64], s: DiscoverSettings
) -> tuple[int, str]:
    """The images' DOF, but never more than the directions the commands move in: a rigid
    robot under a fixed camera cannot show more. Point-sampled (aliased) renders step as
    edges cross pixels and read one dimension high (the 3-link arm: 4 at 64, 96 and 128 px),
    as do a moving background or lighting; the evidence says so, and a
    :class:`~vcs.errors.DofWarning` to the caller of :func:`discover`."""
    rng = np.random.default_rng(s.random_state)
    probes = np.sort(rng.choice(len(q), size=min(500, len(q)), replace=False))
    moved = command_dimension(q / joint_span(q), probes.astype(np.int64))
    if dof <= moved:
        return dof, evidence
    bounded = (
        f"the images read {dof}, but the commands move in {moved} independent directions "
        f"and a rigid robot under a fixed camera cannot show more: DOF {moved}. {READING_HIGH}"
    )
    warnings.warn(bounded, DofWarning, stacklevel=3)
    return moved, f"{evidence}; {bounded}"


def _mean_share(report: FidelityReport) -> float:
    """The query error of the joints, each as a share of its range, on average: a joint the
    camera cannot see stays at chance either way, and must not hide the others' gain."""
    return float(np.mean([j.query_error / j.span if j.span > 0 else 0.0 for j in report.joints]))


def _check_masks(masks: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    arr = np.asarray(masks)
    if arr.shape != shape or arr.dtype not in (np.bool_, np.uint8):
        raise InputError(f"masks must be bool of shape {shape}, got {arr.dtype} {arr.shape}")
    return np.ascontiguousarray(arr != 0)


def _graph(features: NDArray[np.float32], neighbours: Neighbours, disconnected: str) -> KnnGraph:
    """The symmetric graph of the neighbours; pieces joined by their closest sightings
    (searched only when the graph falls apart), or refused."""
    return graph_from_neighbours(
        neighbours.indices,
        neighbours.distances,
        disconnected,  # type: ignore[arg-type]
        lambda labels: _core.closest_pairs_between_components(
            centre_varying(features)[0], labels, 384
        ),
    )


def _estimate(
    features: NDArray[np.float32],
    rv: NDArray[np.float64],
    noise: NoiseModel,
    neighbours: Neighbours,
    knn: KnnGraph,
    s: DiscoverSettings,
    progress: bool,
) -> DofEstimate:
    notes = []
    if knn.n_components > 1:
        notes.append(
            f"the graph fell into {knn.n_components} pieces, joined by {len(knn.bridges)} "
            "bridges; the residual variance is that of the joined graph"
        )
    return estimate_dof_from_features(
        features,
        rv,
        noise,
        max_dim=s.max_dim,
        n_neighbors=s.n_neighbors,
        neighbours=neighbours,
        random_state=s.random_state,
        notes=notes,
        progress=progress,
    )
