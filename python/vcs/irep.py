"""The i-representation of the paper (section IV) and algorithm 1 end to end.

:func:`discover` turns sightings (images and the commands ``q`` that produced them) into an
:class:`IRepresentation`:

* the degrees of freedom ``n`` (step 2, :func:`vcs.estimate_dof`, or given);
* the Visual Configuration Space, sampled by nodes ``v^(i)`` with their images and masks
  (step 3, :class:`vcs.Isomap` at dimension ``n``);
* the sensorimotor maps ``f: q -> v`` and ``f^-1: v -> q`` (step 4, :mod:`vcs.maps`);
* the visual-querying procedure for new images (step 5, :mod:`vcs.query`);
* the neighbourhood graph ``G`` on which the visual roadmap is built.

File format (version 1): one zip archive of ``.npy`` members (an ``.npz``, readable by
``numpy.load(..., allow_pickle=False)``), deflate-compressed. Its first member, ``header``,
is UTF-8 JSON in a uint8 array: the marker ``"vcs-irep"``, the format version, the scalar
settings, and the dtype and shape of every other member. :meth:`IRepresentation.load` reads
the header first, checks the marker, the version, that the declared shapes agree with each
other, and that each member's own ``.npy`` header and stored size agree with the
declaration, before it reads (and allocates) any array. Only plain numeric dtypes are
accepted, never objects, so nothing in the file is unpickled or executed. Files are written
to a temporary file in the same folder, flushed to disk and renamed over the destination.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from vcs._files import atomic_write
from vcs._validation import check_choice, check_number
from vcs.dimension import estimate_dof
from vcs.errors import FileFormatError, InputError
from vcs.manifold import Geodesics, Isomap, NeighbourhoodGraph
from vcs.maps import SensorimotorMap
from vcs.query import (
    DistinguishabilityReport,
    QueryBatch,
    QueryResult,
    VisualQuery,
    distinguishability,
    plot_pairs,
)
from vcs.sensing import BackgroundSubtractor, pack_masks, unpack_masks
from vcs.smoothing import smooth_embedding

if TYPE_CHECKING:
    from vcs.roadmap import Observe
    from vcs.visual_planning import PictureRoadmap

__all__ = ["IRepresentation", "discover", "FORMAT_NAME", "FORMAT_VERSION"]

FORMAT_NAME = "vcs-irep"
FORMAT_VERSION = 1
_ZIP_SIGNATURE = b"PK\x03\x04"
_MAX_HEADER_BYTES = 1 << 20
_DEFLATE_MAX_RATIO = 1032
# dtypes a member may have; anything else (objects above all) is refused unread.
_DTYPES = {"|u1", "<i8", "<u8", "<f4", "<f8"}
_MAP_NAMES = ("forward", "inverse")


# --------------------------------------------------------------------------------------------
# Input checks.


def _check_images(images: ArrayLike, name: str = "images") -> NDArray[np.uint8]:
    arr = np.asarray(images)
    if arr.dtype != np.uint8:
        raise InputError(f"{name} must be uint8 RGB images, got dtype {arr.dtype}")
    if arr.ndim == 5:
        raise InputError(
            f"{name}: sightings of several cameras {arr.shape} are not supported; "
            "pass one camera's images (Sightings.view)"
        )
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.shape[0] == 0:
        raise InputError(f"{name} must have shape (N, H, W, 3), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _check_q(q: ArrayLike, n: int, n_joints: int | None = None) -> NDArray[np.float64]:
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"q cannot be read as a real array ({exc})") from exc
    if arr.ndim == 1 and n_joints is not None and arr.shape[0] == n_joints and n == 1:
        arr = arr[None]
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n:
        raise InputError(f"q must have one row per image, shape ({n}, n_joints); got {arr.shape}")
    if n_joints is not None and arr.shape[1] != n_joints:
        raise InputError(f"q has {arr.shape[1]} joints per row; the sightings have {n_joints}")
    if not np.isfinite(arr).all():
        row = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise InputError(f"q must be finite; row {row} is {arr[row].tolist()}")
    return np.ascontiguousarray(arr)


# --------------------------------------------------------------------------------------------
# The i-representation.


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
        The symmetric k-NN graph of the sightings in image space.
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
    settings : dict
        The settings :func:`discover` ran with (used by :meth:`refit`).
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
        settings: dict[str, Any],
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
        self.settings = dict(settings)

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
        arr = np.asarray(images)
        if arr.dtype != np.uint8:
            raise InputError(f"{name} must be a uint8 RGB image, got dtype {arr.dtype}")
        if arr.shape[-3:] != self.image_shape or arr.ndim not in (3, 4):
            raise InputError(
                f"{name} must have shape {self.image_shape} (or a stack of them), "
                f"like the sightings; got {arr.shape}"
            )
        return arr if arr.ndim == 4 else arr[None]

    def query_many(self, images: ArrayLike) -> QueryBatch:
        """Visual querying of a stack of images ``(n, H, W, 3)``; see :meth:`query`."""
        imgs = self._query_images(images, "images")
        v, residual, idx, w = self.querier.locate(imgs)
        q = self.inverse_map.predict(v)
        return QueryBatch(
            v=v,
            q=q,
            residual=residual,
            known=residual <= self.querier.threshold_,
            neighbours=idx,
            weights=w,
            q_local=np.einsum("nk,nkj->nj", w, self.q[idx]),
        )

    def query(self, image: ArrayLike) -> QueryResult:
        """Where is the robot in this picture? (paper, algorithm 1, step 5)

        The image is reconstructed from its ``k`` nearest sightings in image space with
        affine LLE weights ``w``; ``v = sum_j w_j v^(j)`` and ``q = f^-1(v)``.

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
        qa = _check_q(q, len(imgs), len(self.joint_names))
        feats = self.querier.preprocess(imgs)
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
        sub = BackgroundSubtractor(**self.segmentation()).fit(self.background)
        self.images = np.concatenate([self.images, imgs])
        self.masks = np.concatenate([self.masks, sub.transform(imgs)])
        self.q = np.concatenate([self.q, qa])
        return QueryBatch(
            v=v_new,
            q=self.inverse_map.predict(v_new),
            residual=res_new,
            known=res_new <= self.querier.threshold_,
            neighbours=nbrs,
            weights=weights,
            q_local=np.einsum("nk,nkj->nj", weights, self.q[nbrs]),
        )

    def segmentation(self) -> dict[str, Any]:
        """The background-subtraction settings the silhouettes were made with (threshold,
        min_area), for segmenting new pictures alike. Keys of older files that the
        subtractor no longer takes are dropped."""
        stored = self.settings.get("segmentation", {})
        return {k: stored[k] for k in ("threshold", "min_area") if k in stored}

    def refit(self, **overrides: Any) -> IRepresentation:
        """Run :func:`discover` again on all sightings (fitted and added), with the same
        settings unless overridden; returns the new representation (self is unchanged)."""
        kwargs = {k: v for k, v in self.settings.items() if k != "segmentation"}
        # Files written before these settings existed were built without the smoothing and
        # with the maps' old step size.
        kwargs.setdefault("smoothing", 0.0)
        kwargs.setdefault("learning_rate", 3e-3)
        kwargs.update(overrides)
        return discover(
            self.images,
            self.q,
            masks=self.masks,
            background=self.background,
            joint_names=self.joint_names,
            **kwargs,
        )

    # -- the visual-distinguishability check (figure 3) -----------------------------------

    def roadmap(
        self,
        obstacle_images: ArrayLike | Sequence[ArrayLike] | None = None,
        *,
        observe: Observe | None,
        views: Sequence[ArrayLike] = (),
        backgrounds: Sequence[ArrayLike] | None = None,
        resolution: float = 0.02,
        margin: int = 1,
        interpolate: Literal["q", "v"] = "q",
    ) -> PictureRoadmap:
        """The Visual Roadmap on these sightings (paper, algorithm 2).

        Parameters
        ----------
        obstacle_images : array-like or sequence of array-like, optional
            Pictures of the workspace with the obstacles: ``(H, W, 3)`` without the robot,
            or ``(M, H, W, 3)`` with the robot moved between them; with extra ``views``, a
            sequence of these, one per camera. More obstacles can be added later with
            :meth:`~vcs.visual_planning.PictureRoadmap.add_obstacle_picture`.
        observe : callable or None
            ``q -> images``: the robot moved to ``q`` as each camera sees it now (the local
            planner's eyes), ``(n_cameras, H, W, 3)`` or ``(H, W, 3)``. ``None`` plans
            offline from the sightings alone (see :class:`~vcs.visual_planning.PictureRoadmap`).
        views, backgrounds
            The sightings seen from further cameras, and those cameras' empty workspace.
        resolution, margin, interpolate
            See :class:`~vcs.visual_planning.PictureRoadmap`.

        Returns
        -------
        PictureRoadmap
            ``roadmap.plan(start, goal)`` takes commands or pictures of the robot.
        """
        from vcs.visual_planning import PictureRoadmap

        roadmap = PictureRoadmap(
            self,
            observe=observe,
            views=views,
            backgrounds=backgrounds,
            resolution=resolution,
            margin=margin,
            interpolate=interpolate,
        )
        if obstacle_images is not None:
            roadmap.add_obstacle_picture(obstacle_images)
        return roadmap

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
            self.querier.knn_indices_, self.querier.knn_distances_, self.q, threshold=threshold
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
        for name, m in zip(_MAP_NAMES, (self.forward_map, self.inverse_map), strict=True):
            config, arrs = m.to_arrays()
            maps[name] = config
            arrays.update({f"{name}.{k}": a for k, a in arrs.items()})
        header = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "dof": self.dof,
            "n_fitted": self.n_fitted,
            "joint_names": list(self.joint_names),
            "dof_evidence": self.dof_evidence,
            "settings": _jsonable(self.settings),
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
        arrays = {k: np.ascontiguousarray(a) for k, a in arrays.items()}
        header["arrays"] = {
            k: {"dtype": a.dtype.str, "shape": list(a.shape)} for k, a in arrays.items()
        }
        return header, arrays

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the i-representation to one file, atomically (see the module notes).

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        header, arrays = self._members()
        blob = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)

        def write(fh: BinaryIO) -> None:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                for name, arr in [("header", blob), *arrays.items()]:
                    buf = io.BytesIO()
                    np.lib.format.write_array(buf, arr, allow_pickle=False)
                    zf.writestr(f"{name}.npy", buf.getvalue())

        return atomic_write(path, write)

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
            file, a member of a dtype other than plain numbers (a pickled object), or shapes
            that disagree with the header or with each other.
        """
        path = Path(path)
        with open(path, "rb") as fh:
            if fh.read(4) != _ZIP_SIGNATURE:
                raise FileFormatError(f"{path}: not a vcs i-representation (no .npz signature)")
            fh.seek(0)
            try:
                with zipfile.ZipFile(fh) as zf:
                    header, arrays = _read_members(zf, path)
            except FileFormatError:
                raise
            except (zipfile.BadZipFile, EOFError, OSError, KeyError, ValueError, zlib.error) as exc:
                raise FileFormatError(f"{path}: truncated or corrupt file ({exc})") from exc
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
            for name in _MAP_NAMES
        ]
        h, w = arrays["images"].shape[1:3]
        graph = NeighbourhoodGraph(
            arrays["graph_indptr"], arrays["graph_indices"], arrays["graph_weights"]
        )
        return cls(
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
            settings=dict(header["settings"]),
        )


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    return str(obj)


# --------------------------------------------------------------------------------------------
# Reading a file without trusting it.


def _expected_shapes(header: dict[str, Any]) -> dict[str, tuple[int, ...]]:
    """The shape every member must have, derived from a few declared sizes.

    The declared shapes of ``images``, ``features`` and the graph fix N, H, W, D and the
    edge count; everything else follows from those and the header's scalars, so a header
    whose shapes disagree with each other is caught here, before any array is read.
    """
    decl = {k: tuple(int(s) for s in v["shape"]) for k, v in header["arrays"].items()}
    n, h, w, c = decl["images"]
    d = decl["features"][1]
    k = int(header["querier"]["n_neighbors"])
    n_joints = len(header["joint_names"])
    dof = int(header["dof"])
    n_fitted = int(header["n_fitted"])
    if c != 3 or not 0 < n_fitted <= n or dof < 1 or n_joints < 1 or k < 1:
        raise FileFormatError(
            f"header sizes are invalid (images {decl['images']}, "
            f"n_fitted {n_fitted}, dof {dof}, joints {n_joints}, k {k})"
        )
    n_edges = decl["graph_indices"][0]
    shapes: dict[str, tuple[int, ...]] = {
        "images": (n, h, w, 3),
        "masks": (n, -(-(h * w) // 64)),
        "background": (h, w, 3),
        "q": (n, n_joints),
        "v": (n, dof),
        "features": (n, d),
        "knn_indices": (n, k),
        "knn_distances": (n, k),
        "loo_residuals": (n_fitted,),
        "graph_indptr": (n + 1,),
        "graph_indices": (n_edges,),
        "graph_weights": (n_edges,),
        "residual_variance": decl["residual_variance"],
    }
    sizes = {"forward": (n_joints, dof), "inverse": (dof, n_joints)}
    for name in _MAP_NAMES:
        config = header["maps"][name]
        if (int(config["n_features_in"]), int(config["n_outputs"])) != sizes[name]:
            raise FileFormatError(
                f"header: the {name} map is {config['n_features_in']} -> {config['n_outputs']}, "
                f"expected {sizes[name][0]} -> {sizes[name][1]}"
            )
        for k2, s in SensorimotorMap.array_shapes(config).items():
            shapes[f"{name}.{k2}"] = s
    return shapes


_DTYPE_OF = {
    "images": "|u1",
    "background": "|u1",
    "masks": "<u8",
    "q": "<f8",
    "v": "<f8",
    "features": "<f4",
    "knn_indices": "<i8",
    "knn_distances": "<f8",
    "loo_residuals": "<f8",
    "graph_indptr": "<i8",
    "graph_indices": "<i8",
    "graph_weights": "<f8",
    "residual_variance": "<f8",
}


def _member_dtype(name: str) -> str:
    """The dtype a member must have: fixed for the sightings' arrays; for a map's arrays
    float64 standardisation and float32 layer weights (as trained)."""
    if name in _DTYPE_OF:
        return _DTYPE_OF[name]
    part = name.split(".", 1)[-1]
    return "<f8" if part in ("x_mean", "x_scale", "y_mean", "y_scale") else "<f4"


def _read_npy_header(fh: Any) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(fh)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(fh)
    raise ValueError(f"unsupported .npy version {version}")


def _read_member(
    zf: zipfile.ZipFile, info: zipfile.ZipInfo, dtype: str, shape: tuple[int, ...], what: str
) -> NDArray[Any]:
    """One member, after checking that its .npy header and its stored size match the
    declaration; only then is the array allocated and the data read."""
    # Deflate expands at most ~1032:1: a member claiming more is lying about its size, and
    # is refused before its data is decompressed (a zip bomb).
    if info.file_size > _DEFLATE_MAX_RATIO * info.compress_size + 4096:
        raise FileFormatError(
            f"{what}: member {info.filename} claims {info.file_size} bytes "
            f"from {info.compress_size} compressed"
        )
    with zf.open(info) as fh:
        got_shape, fortran, got_dtype = _read_npy_header(fh)
        if got_dtype.hasobject or got_dtype.str not in _DTYPES:
            raise FileFormatError(
                f"{what}: member {info.filename} has dtype {got_dtype} "
                "(objects and pickles are refused)"
            )
        if got_dtype.str != dtype or tuple(got_shape) != shape or fortran:
            raise FileFormatError(
                f"{what}: member {info.filename} is {got_dtype.str} {tuple(got_shape)}"
                f"{' (Fortran order)' if fortran else ''}; the header declares {dtype} {shape}"
            )
        n_bytes = int(np.prod(shape, dtype=np.int64)) * got_dtype.itemsize
        if info.file_size - fh.tell() != n_bytes:
            raise FileFormatError(
                f"{what}: member {info.filename} holds "
                f"{info.file_size - fh.tell()} data bytes, its shape needs "
                f"{n_bytes}"
            )
        data = fh.read(n_bytes)
        if len(data) != n_bytes:
            raise FileFormatError(f"{what}: member {info.filename} is truncated")
        return np.frombuffer(data, dtype=got_dtype).reshape(shape).copy()


def _read_members(
    zf: zipfile.ZipFile, path: Path
) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    what = str(path)
    infos = {i.filename: i for i in zf.infolist()}
    if "header.npy" not in infos:
        raise FileFormatError(f"{what}: not a vcs i-representation (no header member)")
    hinfo = infos["header.npy"]
    if hinfo.file_size > _MAX_HEADER_BYTES:
        raise FileFormatError(f"{what}: header of {hinfo.file_size} bytes is implausibly large")
    with zf.open(hinfo) as fh:
        hshape, _, hdtype = _read_npy_header(fh)
        if hdtype.str != "|u1" or len(hshape) != 1:
            raise FileFormatError(f"{what}: header member is {hdtype} {hshape}, not uint8 bytes")
        raw = fh.read(int(hshape[0]))
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{what}: header is not JSON ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise FileFormatError(f"{what}: not a vcs i-representation (no {FORMAT_NAME!r} marker)")
    version = header.get("version")
    if version != FORMAT_VERSION:
        raise FileFormatError(
            f"{what}: i-representation file version {version!r}; this vcs "
            f"reads version {FORMAT_VERSION}"
        )
    try:
        declared = {
            k: (str(v["dtype"]), tuple(int(s) for s in v["shape"]))
            for k, v in header["arrays"].items()
        }
        expected = _expected_shapes(header)
    except FileFormatError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        raise FileFormatError(f"{what}: header is incomplete or malformed ({exc!r})") from exc
    if set(declared) != set(expected):
        extra, missing = set(declared) - set(expected), set(expected) - set(declared)
        raise FileFormatError(
            f"{what}: header lists unexpected {sorted(extra)} / lacks {sorted(missing)}"
        )
    members = set(infos) - {"header.npy"}
    if members != {f"{k}.npy" for k in expected}:
        raise FileFormatError(f"{what}: archive members {sorted(members)} do not match the header")
    for name, (dtype, shape) in declared.items():
        want_dtype = _member_dtype(name)
        if shape != expected[name] or dtype != want_dtype or min(shape, default=1) < 0:
            raise FileFormatError(
                f"{what}: header declares {name} as {dtype} {shape}; "
                f"the other sizes need {want_dtype} {expected[name]}"
            )
    arrays = {
        name: _read_member(zf, infos[f"{name}.npy"], dtype, shape, what)
        for name, (dtype, shape) in declared.items()
    }
    _check_values(arrays, header, what)
    return header, arrays


def _check_values(arrays: dict[str, NDArray[Any]], header: dict[str, Any], what: str) -> None:
    """Values a well-formed file can hold: finite floats, in-range indices, a valid CSR."""
    n = arrays["q"].shape[0]
    for name, a in arrays.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all() and name != "residual_variance":
            raise FileFormatError(f"{what}: {name} holds NaN or infinity")
    for name in ("knn_indices", "graph_indices"):
        a = arrays[name]
        if a.size and (a.min() < 0 or a.max() >= n):
            raise FileFormatError(f"{what}: {name} refers to sightings outside 0..{n - 1}")
    indptr = arrays["graph_indptr"]
    if indptr[0] != 0 or indptr[-1] != len(arrays["graph_indices"]) or np.any(np.diff(indptr) < 0):
        raise FileFormatError(f"{what}: graph_indptr is not a valid CSR row pointer")


# --------------------------------------------------------------------------------------------
# Algorithm 1.


def discover(
    images: ArrayLike,
    q: ArrayLike,
    *,
    n_neighbors: int = 10,
    max_dim: int = 6,
    dof: int | None = None,
    masks: ArrayLike | None = None,
    background: ArrayLike | None = None,
    random_state: int = 0,
    progress: bool = True,
    blur: float = 0.09,
    geodesics: Geodesics = "triangles",
    disconnected: Literal["raise", "connect"] = "raise",
    smoothing: float = 100.0,
    hidden: Sequence[int] = (64, 64),
    max_epochs: int = 600,
    patience: int = 60,
    learning_rate: float = 3e-2,
    device: str | None = None,
    joint_names: Sequence[str] | None = None,
) -> IRepresentation:
    """Run algorithm 1 of the paper on sightings and return the i-representation.

    Parameters
    ----------
    images : array-like of shape (N, H, W, 3), uint8
        The sightings ``I^(i)`` of one camera.
    q : array-like of shape (N, n_joints)
        The commands ``q^(i)`` that produced them. They are used only for the maps (step
        4); the VCS is discovered from the images alone.
    n_neighbors : int, default=10
        ``k`` of the neighbourhood graph and of visual querying (step 1).
    max_dim : int, default=6
        Largest dimension the DOF estimate considers (step 2).
    dof : int, optional
        Skip the estimate and use this dimension.
    masks : array-like of shape (N, H, W), bool, optional
        Robot silhouettes; default background subtraction (:mod:`vcs.sensing`).
    background : array-like of shape (H, W, 3) or (M, H, W, 3), uint8, optional
        Pictures of the empty workspace for the subtraction; default the sightings' median.
    random_state : int, default=0
        Seed of the eigensolver, the DOF calibration and the maps' training.
    progress : bool, default=True
        Show a progress bar of the steps.
    blur : float, default=0.09
        Image preprocessing before the k-NN graph (:func:`vcs.dimension.preprocess_images`):
        blurred, downsampled images keep pixel distance growing with pose distance, where the
        raw distance between two renders of a thin link saturates once they stop overlapping.
        The same preprocessing serves the DOF estimate and visual querying.
    geodesics : {"triangles", "edges"}, default="triangles"
        How the VCS's geodesics travel on the neighbourhood graph (step 3;
        :meth:`vcs.NeighbourhoodGraph.shortest_paths`). ``"triangles"`` crosses the graph's
        triangles instead of zigzagging along its edges: on the 2-link arm ``v`` determines
        ``q`` 15-19% more precisely, for about a second more per 2000 sightings.
        ``"edges"`` is the paper's (and scikit-learn's) Isomap.
    disconnected : {"raise", "connect"}, default="raise"
        What to do when the neighbourhood graph falls apart (:class:`vcs.Isomap`).
        ``"connect"`` joins the pieces by their closest sightings. That is right when they
        are pieces of one motion: a slow or one-joint robot filmed densely gives runs of
        near-identical pictures, more than ``n_neighbors`` long, that hold their
        neighbours among themselves. It is wrong for sighting sets that are truly apart.
    smoothing : float, default=100.0
        Strength of the tangent smoothing of the VCS (step 3;
        :func:`vcs.smoothing.smooth_embedding`): Isomap's coordinates carry the jitter of the
        graph geodesics, which the smoothing replaces by what each neighbourhood's images
        say, keeping Isomap's layout. ``v`` then determines ``q`` about 10x more precisely on
        the disk robot, 2-3x on the 2-link arm and the carrier. 0 keeps Isomap's coordinates
        as they are (the paper's VCS).
    hidden : sequence of int, default=(64, 64)
        Hidden layers of both maps.
    max_epochs, patience : int
        Training budget and early-stopping patience of both maps.
    learning_rate : float, default=3e-2
        Adam step size of both maps. Ten times :class:`SensorimotorMap`'s default, which
        suits high-dimensional inputs: between q and a few VCS coordinates it leaves
        precision unused (on the 2-link arm, f^-1's held-out error per joint is 0.017 and
        0.045 rad at 3e-3, 0.014 and 0.026 at 3e-2; no built-in robot does worse).
    device : str, optional
        Torch device for training; default CUDA when available, else CPU.
    joint_names : sequence of str, optional
        Names of the joints; default ``q0, q1, ...``.

    Returns
    -------
    IRepresentation

    Raises
    ------
    InputError
        Images not ``(N, H, W, 3)`` uint8; ``q`` not one finite row per image; bad masks;
        too few sightings.
    DisconnectedGraphError
        The image-space k-NN graph falls apart and ``disconnected="raise"``.
    """
    imgs = _check_images(images)
    n = len(imgs)
    qa = _check_q(q, n)
    names = (
        tuple(joint_names)
        if joint_names is not None
        else tuple(f"q{i}" for i in range(qa.shape[1]))
    )
    if len(names) != qa.shape[1]:
        raise InputError(f"{len(names)} joint_names for {qa.shape[1]} joints")
    check_choice("geodesics", geodesics, ("triangles", "edges"))
    # checked here, not only where they are used, so that a bad one fails before the Isomap
    check_number("smoothing", smoothing, minimum=0.0)
    check_number("learning_rate", learning_rate, minimum=0.0, inclusive=False)
    check_choice("disconnected", disconnected, ("raise", "connect"))
    if dof is not None and (
        isinstance(dof, bool) or not isinstance(dof, int | np.integer) or dof < 1
    ):
        raise InputError(f"dof must be a positive integer, got {dof!r}")
    if n < n_neighbors + 2:
        raise InputError(
            f"{n} sightings; discover needs at least n_neighbors + 2 = {n_neighbors + 2}"
        )
    steps = tqdm(total=5, desc="discover", disable=not progress, leave=False)

    steps.set_postfix_str("silhouettes")
    segmentation: dict[str, Any] = {"threshold": 40.0, "min_area": 4}
    sub = BackgroundSubtractor(**segmentation).fit(imgs if background is None else background)
    if sub.background_.shape != imgs.shape[1:]:
        raise InputError(f"background is {sub.background_.shape}, the images {imgs.shape[1:]}")
    if masks is None:
        mask_arr = sub.transform(imgs)
    else:
        mask_arr = np.asarray(masks)
        if mask_arr.shape != imgs.shape[:3] or mask_arr.dtype not in (np.bool_, np.uint8):
            raise InputError(
                f"masks must be bool of shape {imgs.shape[:3]}, got "
                f"{mask_arr.dtype} {mask_arr.shape}"
            )
        mask_arr = np.ascontiguousarray(mask_arr != 0)
    steps.update()

    # Steps 1-2: features, the neighbourhood graph and the DOF.
    steps.set_postfix_str("degrees of freedom")
    querier = VisualQuery(n_neighbors=n_neighbors, blur=blur)
    features = querier.preprocess(imgs)
    if dof is None:
        estimate = estimate_dof(
            imgs, max_dim=max_dim, n_neighbors=n_neighbors, blur=blur, random_state=random_state
        )
        n_dof, rv, evidence = estimate.dof, estimate.residual_variance, estimate.evidence
    else:
        n_dof, rv, evidence = int(dof), np.full(max_dim, np.nan), f"dof = {dof} given"
    steps.update()

    # Step 3: the VCS.
    steps.set_postfix_str("VCS (Isomap)")
    iso = Isomap(
        n_neighbors=n_neighbors,
        n_components=n_dof,
        geodesics=geodesics,
        disconnected=disconnected,
        random_state=random_state,
    )
    v = iso.fit(features).embedding_
    if smoothing:
        steps.set_postfix_str("VCS (tangent smoothing)")
        v = smooth_embedding(features, v, iso.knn_indices_, strength=smoothing)
    querier.fit(features, v, iso.knn_indices_)
    steps.update()

    # Step 4: the sensorimotor maps.
    steps.set_postfix_str("maps")
    map_params: dict[str, Any] = dict(
        hidden=tuple(int(h) for h in hidden),
        max_epochs=max_epochs,
        patience=patience,
        learning_rate=learning_rate,
        random_state=random_state,
        device=device,
    )
    forward_map = SensorimotorMap(**map_params).fit(qa, v)
    inverse_map = SensorimotorMap(**map_params).fit(v, qa)
    steps.update()
    steps.set_postfix_str("done")
    steps.update()
    steps.close()

    settings = {
        "n_neighbors": int(n_neighbors),
        "max_dim": int(max_dim),
        "dof": None if dof is None else int(dof),
        "random_state": int(random_state),
        "blur": float(blur),
        "geodesics": str(geodesics),
        "disconnected": str(disconnected),
        "smoothing": float(smoothing),
        "hidden": list(map_params["hidden"]),
        "max_epochs": int(max_epochs),
        "patience": int(patience),
        "learning_rate": float(learning_rate),
        "progress": bool(progress),
        "segmentation": segmentation,
    }
    return IRepresentation(
        dof=n_dof,
        images=imgs,
        masks=mask_arr,
        background=sub.background_,
        q=qa,
        joint_names=names,
        graph=iso.graph_,
        forward_map=forward_map,
        inverse_map=inverse_map,
        querier=querier,
        residual_variance=np.asarray(rv, dtype=np.float64),
        dof_evidence=evidence,
        n_fitted=n,
        settings=settings,
    )
