"""The settings of algorithm 1: one frozen record shared by :func:`vcs.discover`,
:meth:`vcs.IRepresentation.refit`, the i-representation file, the command line and the
benches, so that a default is written down once."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from vcs._validation import check_choice, check_number, check_seed
from vcs.errors import InputError
from vcs.space.graph import Geodesics

__all__ = ["Axes", "Disconnected", "DiscoverSettings", "NeighbourhoodSource", "Segmentation"]

Disconnected = Literal["raise", "connect"]
NeighbourhoodSource = Literal["commands", "images"]
Axes = Literal["nonharmonic", "leading"]
Tangents = Literal["commands", "images"]
PictureModelUse = Literal["auto", "always", "never"]
MapSchedule = Literal["cosine", "plateau"]
SightingCorrection = Literal["auto", "never"]


#: The strongest tangent smoothing taken: far past the default 30 every coordinate is
#: flattened to its smoothest, and at 1e308 the smoothing's linear system overflows.
MAX_SMOOTHING = 1e6


def _check_count(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Segmentation:
    """Background subtraction of the sightings (:class:`vcs.sense.BackgroundSubtractor`).

    Attributes
    ----------
    threshold : float
        Grey levels of difference above which a pixel is the robot's.
    min_area : int
        Regions of fewer pixels are speckle.
    """

    threshold: float = 40.0
    min_area: int = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "threshold", check_number("threshold", self.threshold, minimum=0))
        object.__setattr__(self, "min_area", _check_count("min_area", self.min_area, 1))


@dataclass(frozen=True)
class DiscoverSettings:
    """How :func:`vcs.discover` runs algorithm 1; every field is checked on construction.

    Attributes
    ----------
    n_neighbors : int, default=10
        ``k`` of the neighbourhood graph and of visual querying (step 1).
    max_dim : int, default=6
        Largest dimension the DOF estimate considers (step 2).
    dof : int or None, default=None
        Skip the estimate and use this dimension.
    random_state : int, default=0
        Seed of the eigensolver, the DOF calibration and the maps' training.
    blur : float, default=0.09
        Gaussian sigma of the image features, as a fraction of the image side
        (:func:`vcs.sense.preprocess_images`): blurred, downsampled images keep pixel distance
        growing with pose distance, where the raw distance between two renders of a thin link
        saturates once they stop overlapping. The same features serve the graph, the DOF
        estimate and visual querying.
    neighbourhoods : {"commands", "images"}, default="commands"
        Which sightings the graph joins (:func:`vcs.space.graph.command_neighbours`).
        ``"commands"``: each sighting's ``n_neighbors`` nearest in the commands (each joint
        scaled by its range), with the image distance between them as the edge length: the
        geodesics follow the robot's motions as the camera sees them, and a joint that changes
        few pixels is not folded away. ``"images"``: the nearest in image distance, the
        paper's graph; on a 3-link arm it loses the last joint (docs/design-notes.md). The
        DOF estimate and visual querying use image neighbours either way.
    axes : {"nonharmonic", "leading"}, default="nonharmonic"
        Which of Isomap's coordinates make the VCS. ``"leading"``: the first ``dof``, the
        paper's. ``"nonharmonic"``: the ``dof`` of the first ``dof + 4`` that are not
        harmonics of the coordinates before them (:func:`vcs.space.harmonics.nonharmonic_axes`):
        where a joint sweeps the picture beside one that changes few pixels, the first joint's
        harmonics outrank the second joint, which the leading coordinates then leave out.
    geodesics : {"triangles", "edges"}, default="triangles"
        How the VCS's geodesics travel on the graph
        (:meth:`vcs.NeighbourhoodGraph.shortest_paths`). ``"triangles"`` crosses the graph's
        triangles instead of zigzagging along its edges (see docs/benchmarks.md for the
        measured gain); ``"edges"`` is the paper's (and scikit-learn's) Isomap.
    disconnected : {"raise", "connect"}, default="raise"
        What to do when the graph falls apart. ``"connect"`` joins the pieces by their
        closest sightings: right when they are pieces of one motion (a slow or one-joint
        robot filmed densely gives runs of near-identical pictures that hold their
        neighbours among themselves), wrong for sighting sets that are truly apart.
    smoothing : float, default=30.0
        Strength of the tangent smoothing of the VCS (:func:`vcs.smooth_embedding`); 0 keeps
        Isomap's coordinates as they are (the paper's VCS).
    tangents : {"commands", "images"}, default="commands"
        Where the smoothing's tangent planes come from. ``"commands"``: the image change each
        neighbourhood's commands explain, so that a joint that changes few pixels spans the
        plane beside one that sweeps the picture (inverse map on the 3-link arm's last joint:
        0.5% of its range at the default strength, 5.0% with ``"images"`` at 100; on the
        SCARA's quill 1.6% against 10.2%).
        ``"images"``: the local PCA of the pictures alone.
    picture_model : {"auto", "always", "never"}, default="auto"
        Whether to learn the robot's picture of itself (:class:`vcs.maps.PictureModel`), which
        locates pictures between the sightings by analysis by synthesis. ``"auto"``: when the
        visual query alone leaves a joint unresolved (:func:`vcs.irep.fidelity.joint_fidelity`;
        the 3-link arm's last joint: 5% of its range without, about 1% with), at the cost of
        training a net of a few hundred outputs; ``"always"`` and ``"never"`` decide anyway.
    picture_epochs : int, default=300
        The picture model's training budget (:class:`vcs.maps.PictureModel`). Its pictures
        keep sharpening with more: on a 4-link arm vcs was not tuned on (64 px, last link
        4 px long) 600 epochs locate the third joint within 1.47% of its range (RMS) against
        1.99% at 300, and the fourth's median error falls from 3.0% to 1.9% (its RMS from
        14.4% to 9.1%: it stays unresolved), in about twice the time (28 -> 53 s of
        discover on the 2-core machine; ``benches/fidelity.py``'s robot).
    hidden : tuple of int, default=(64, 64)
        Hidden layers of both maps (step 4).
    max_epochs, patience : int, default=300, 60
        Training budget of both maps, and their early-stopping patience under the
        ``"plateau"`` schedule.
    schedule : {"cosine", "plateau"}, default="cosine"
        How the maps' step size falls (:class:`vcs.SensorimotorMap`). The cosine over 300
        epochs gives the 2-link arm's inverse map a held-out 0.0041 / 0.0074 rad at N = 4000,
        where the plateau schedule gave 0.0044 / 0.0080 in 600 (docs/benchmarks.md).
    learning_rate : float, default=3e-2
        Adam step size of both maps: ten times :class:`vcs.SensorimotorMap`'s default, which
        suits high-dimensional inputs; between q and a few VCS coordinates the larger step
        uses precision the smaller one leaves (docs/paper-reproduction.md).
    segmentation : Segmentation
        Background subtraction of the sightings.
    sightings_camera : {"auto", "never"}, default="auto"
        Whether the sightings are first brought back to one camera
        (:func:`vcs.irep.steady_sightings`): light that drifts from one to the next corrected,
        a nudged camera registered where the floor shows texture, and frames with something
        besides the robot in them (a person's arm) dropped and counted. ``"auto"`` leaves
        sightings of one light and one camera as they are, bit for bit; ``"never"`` takes
        them as given (and is what files written before it were fitted with).
    quiet_floor : bool, default=True
        Whether the floor's sensor noise is kept out of the features
        (:func:`vcs.sense.quiet.quiet_floor`): pixels the empty workspace explains within a
        picture's own noise set to the background before blurring, in the sightings and in
        every picture queried later. Files written before it were fitted without (False).
    """

    n_neighbors: int = 10
    max_dim: int = 6
    dof: int | None = None
    random_state: int = 0
    blur: float = 0.09
    neighbourhoods: NeighbourhoodSource = "commands"
    axes: Axes = "nonharmonic"
    geodesics: Geodesics = "triangles"
    disconnected: Disconnected = "raise"
    smoothing: float = 30.0
    tangents: Tangents = "commands"
    picture_model: PictureModelUse = "auto"
    picture_epochs: int = 300
    hidden: tuple[int, ...] = (64, 64)
    max_epochs: int = 300
    patience: int = 60
    schedule: MapSchedule = "cosine"
    learning_rate: float = 3e-2
    segmentation: Segmentation = dataclasses.field(default_factory=Segmentation)
    sightings_camera: SightingCorrection = "auto"
    quiet_floor: bool = True

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        put("n_neighbors", _check_count("n_neighbors", self.n_neighbors, 1))
        put("max_dim", _check_count("max_dim", self.max_dim, 1))
        if self.dof is not None:
            put("dof", _check_count("dof", self.dof, 1))
        put("random_state", check_seed("random_state", self.random_state))
        put("blur", check_number("blur", self.blur, minimum=0.0))
        check_choice("neighbourhoods", self.neighbourhoods, ("commands", "images"))
        check_choice("axes", self.axes, ("nonharmonic", "leading"))
        check_choice("tangents", self.tangents, ("commands", "images"))
        check_choice("picture_model", self.picture_model, ("auto", "always", "never"))
        check_choice("schedule", self.schedule, ("cosine", "plateau"))
        check_choice("geodesics", self.geodesics, ("triangles", "edges"))
        check_choice("disconnected", self.disconnected, ("raise", "connect"))
        check_choice("sightings_camera", self.sightings_camera, ("auto", "never"))
        if not isinstance(self.quiet_floor, (bool, np.bool_)):
            raise InputError(f"quiet_floor must be True or False, got {self.quiet_floor!r}")
        put("quiet_floor", bool(self.quiet_floor))
        put(
            "smoothing",
            check_number("smoothing", self.smoothing, minimum=0.0, maximum=MAX_SMOOTHING),
        )
        try:
            hidden = tuple(self.hidden)
        except TypeError:
            raise InputError(
                f"hidden must be a sequence of layer widths, got {self.hidden!r}"
            ) from None
        put("hidden", tuple(_check_count("hidden layer width", h, 1) for h in hidden))
        put("max_epochs", _check_count("max_epochs", self.max_epochs, 1))
        put("picture_epochs", _check_count("picture_epochs", self.picture_epochs, 1))
        put("patience", _check_count("patience", self.patience, 1))
        put(
            "learning_rate",
            check_number("learning_rate", self.learning_rate, minimum=0.0, inclusive=False),
        )
        if isinstance(self.segmentation, Mapping):
            put("segmentation", Segmentation(**self.segmentation))
        elif not isinstance(self.segmentation, Segmentation):
            raise InputError(f"segmentation must be a Segmentation, got {self.segmentation!r}")

    def replace(self, **changes: Any) -> DiscoverSettings:
        """A copy with some fields changed (and checked); unknown names are refused."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise InputError(f"unknown discover settings {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types, as the i-representation file stores them."""
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, stored: Mapping[str, Any]) -> DiscoverSettings:
        """Settings read from a file, checked like any others.

        Fields a file lacks take the value they had before they existed, not today's
        default: files written before the tangent smoothing were built without it, and
        with the maps' old step size, the image-distance graph, the leading
        coordinates and the pictures' own tangent planes. Keys this version does not know
        (``progress`` of older files) are ignored.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        values = {k: v for k, v in stored.items() if k in known}
        values.setdefault("smoothing", 0.0)
        values.setdefault("learning_rate", 3e-3)
        values.setdefault("neighbourhoods", "images")
        values.setdefault("axes", "leading")
        values.setdefault("tangents", "images")
        values.setdefault("picture_model", "never")
        values.setdefault("schedule", "plateau")
        values.setdefault("max_epochs", 600)
        values.setdefault("picture_epochs", 200)
        values.setdefault("sightings_camera", "never")
        values.setdefault("quiet_floor", False)
        if isinstance(values.get("segmentation"), Mapping):
            seg = values["segmentation"]
            values["segmentation"] = Segmentation(
                **{k: seg[k] for k in ("threshold", "min_area") if k in seg}
            )
        return cls(**values)
