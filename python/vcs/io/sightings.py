"""Sightings: images of the robot with the motor command of each, and their file format.

Sightings are the paper's input to algorithm 1: images ``I^(i)`` and commands ``q^(i)``. They
come from :func:`vcs.world.sample` or from a user's own robot (a folder of images or a video,
with a CSV of ``q`` per frame; or a ROS bag, :mod:`vcs.io.bags`), and are kept in one ``.npz``
file.

File format (version 1): a deflate-compressed numpy ``.npz`` archive,
readable with ``allow_pickle=False``, with entries ``format`` (the string
``"vcs-sightings"``), ``version`` (int), ``images`` (uint8), ``q`` (float64), ``camera_names``
and ``joint_names`` (unicode string arrays).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import still_joints
from vcs.errors import FileFormatError, InputError
from vcs.io.atomic import atomic_write
from vcs.io.bags import BagFrames, read_bag_frames
from vcs.io.command_csv import read_q_csv
from vcs.io.images import captured_stderr, read_image
from vcs.io.safe_npz import NpyHeader, SafeArchive
from vcs.io.untrusted import checked_path, memory_budget, open_regular

__all__ = ["Sightings", "read_q_csv", "FORMAT_NAME", "FORMAT_VERSION"]

FORMAT_NAME = "vcs-sightings"
FORMAT_VERSION = 1
_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"}


@dataclass(eq=False)
class Sightings:
    """Images of a robot and the motor command that produced each.

    Parameters
    ----------
    images : ndarray of uint8
        ``(N, H, W, 3)`` RGB for one camera, or ``(N, n_cameras, H, W, 3)`` for several
        (row ``i`` is what :meth:`vcs.world.Scene.observe` returns for ``q[i]``).
    q : ndarray of shape (N, n_dof)
        Motor commands, converted to float64.
    camera_names : sequence of str
        One name per camera.
    joint_names : sequence of str, optional
        One name per joint; default ``("q0", "q1", ...)``.

    Raises
    ------
    InputError
        Wrong dtype, shape, non-finite ``q``, or names that do not match the arrays.
    """

    images: NDArray[np.uint8]
    q: NDArray[np.float64]
    camera_names: tuple[str, ...] = ("camera",)
    joint_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        images = np.asarray(self.images)
        if images.dtype != np.uint8:
            raise InputError(f"images must be uint8, got {images.dtype}")
        self.camera_names = tuple(str(c) for c in self.camera_names)
        n_cam = len(self.camera_names)
        if n_cam < 1 or len(set(self.camera_names)) != n_cam:
            raise InputError(
                f"camera_names must be distinct and non-empty, got {self.camera_names}"
            )
        want_ndim = 4 if n_cam == 1 else 5
        if images.ndim != want_ndim or images.shape[-1] != 3:
            layout = "(N, H, W, 3)" if n_cam == 1 else f"(N, {n_cam}, H, W, 3)"
            raise InputError(
                f"images must have shape {layout} for {n_cam} camera(s), got {images.shape}"
            )
        if n_cam > 1 and images.shape[1] != n_cam:
            raise InputError(f"images has {images.shape[1]} cameras, camera_names {n_cam}")
        q = np.asarray(self.q, dtype=np.float64)
        if q.ndim == 1:
            q = q[:, None]
        if q.ndim != 2 or len(q) != len(images):
            raise InputError(f"q must have shape ({len(images)}, n_dof), got {q.shape}")
        if not np.all(np.isfinite(q)):
            bad = int(np.argwhere(~np.isfinite(q))[0, 0])
            raise InputError(f"q must be finite; row {bad} is {q[bad].tolist()}")
        if self.joint_names is None:
            self.joint_names = tuple(f"q{i}" for i in range(q.shape[1]))
        self.joint_names = tuple(str(j) for j in self.joint_names)
        if len(self.joint_names) != q.shape[1]:
            raise InputError(f"{len(self.joint_names)} joint_names for {q.shape[1]} columns of q")
        self.images = np.ascontiguousarray(images)
        self.q = np.ascontiguousarray(q)

    def __len__(self) -> int:
        return len(self.q)

    @property
    def n_dof(self) -> int:
        """Number of motor commands per sighting."""
        return self.q.shape[1]

    @property
    def n_cameras(self) -> int:
        """Number of cameras."""
        return len(self.camera_names)

    def view(self, camera: str | int = 0) -> NDArray[np.uint8]:
        """Images of one camera, ``(N, H, W, 3)``, by name or index (no copy)."""
        idx = self.camera_names.index(camera) if isinstance(camera, str) else int(camera)
        if not 0 <= idx < self.n_cameras:
            raise InputError(f"no camera {camera!r}; cameras are {self.camera_names}")
        return self.images if self.n_cameras == 1 else self.images[:, idx]

    def __getitem__(self, index: slice | ArrayLike) -> Sightings:
        """A subset of the sightings (slice, integer array or boolean mask)."""
        rows: slice | NDArray[np.intp] | NDArray[np.bool_]
        if isinstance(index, slice):
            rows = index
        else:
            rows = np.atleast_1d(np.asarray(index))
            if rows.size == 0:
                rows = rows.astype(np.intp)  # [] is a float array to numpy
        return Sightings(self.images[rows], self.q[rows], self.camera_names, self.joint_names)

    def moving_joints(self) -> tuple[Sightings, tuple[str, ...]]:
        """These sightings without the joints whose commands never move (a ROS bag's joint
        states list every joint of the robot, the held ones too), and the names left out.

        Raises
        ------
        InputError
            No joint moves at all.
        """
        still = still_joints(self.q)
        if still.size == 0:
            return self, ()
        names = self.joint_names or ()
        if still.size == self.q.shape[1]:
            raise InputError(
                f"no joint moves in the commands ({', '.join(names)} each hold one value): "
                "there is nothing to discover"
            )
        keep = np.setdiff1d(np.arange(self.q.shape[1]), still)
        moving = Sightings(
            self.images, self.q[:, keep], self.camera_names, tuple(names[j] for j in keep)
        )
        return moving, tuple(names[j] for j in still)

    # -- files ----------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the sightings to one file, atomically.

        The archive is written to a temporary file in the same folder, flushed to disk and
        renamed over ``path``, so a crash leaves either the old file or the new one, never half.

        Parameters
        ----------
        path : path-like
            Destination, conventionally ending in ``.npz`` (kept as given).

        Returns
        -------
        pathlib.Path
        """
        return atomic_write(
            path,
            lambda fh: np.savez_compressed(
                fh,
                format=np.array(FORMAT_NAME),
                version=np.array(FORMAT_VERSION, dtype=np.int64),
                images=self.images,
                q=self.q,
                camera_names=np.array(self.camera_names, dtype=np.str_),
                joint_names=np.array(self.joint_names, dtype=np.str_),
            ),
        )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Sightings:
        """Read sightings written by :meth:`save`.

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist.
        FileFormatError
            If the file is not a vcs sightings file, is of another format version, or is
            truncated or corrupt.
        """
        fields = _read_archive(path)
        try:
            return cls(
                fields["images"],
                fields["q"],
                tuple(fields["camera_names"].tolist()),
                tuple(fields["joint_names"].tolist()),
            )
        except InputError as e:
            raise FileFormatError(f"{path}: inconsistent sightings file ({e})") from e

    # -- a user's own robot -----------------------------------------------------------------

    @classmethod
    def from_folder(
        cls,
        folder: str | os.PathLike[str],
        q_csv: str | os.PathLike[str],
        *,
        camera_name: str = "camera",
        joint_names: Sequence[str] | None = None,
    ) -> Sightings:
        """Sightings from a folder of images (sorted by file name) and a CSV of ``q`` per image.

        Parameters
        ----------
        folder : path-like
            Folder holding the images (png, jpg, bmp, tif, webp; other files are ignored).
        q_csv : path-like
            One row of ``q`` per image, in the same order; see :func:`read_q_csv`.
        camera_name : str
            Name given to the camera.
        joint_names : sequence of str, optional
            Overrides the CSV header.

        Raises
        ------
        InputError
            No images, images of different sizes, or a row count that does not match the
            image count.
        FileFormatError
            An image or the CSV is damaged or not what it should be
            (:func:`vcs.io.images.read_image`, :func:`read_q_csv`), or the images would take
            more memory than this process can give them.
        """
        folder = checked_path(folder, "folder of images")
        if not folder.is_dir():
            raise InputError(f"{folder} is not a folder")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"{folder} holds no images ({sorted(_IMAGE_SUFFIXES)})")
        frames: list[NDArray[np.uint8]] = []
        room = memory_budget()
        for p in files:
            img = read_image(p)
            if frames and img.shape != frames[0].shape:
                raise InputError(f"image {p.name} is {img.shape}, the first one {frames[0].shape}")
            frames.append(img)
            room = _take(room, 2 * img.nbytes, f"the images in {folder}")
        return cls._with_csv(
            frames, q_csv, f"{len(frames)} images in {folder}", camera_name, joint_names
        )

    @classmethod
    def from_video(
        cls,
        video: str | os.PathLike[str],
        q_csv: str | os.PathLike[str],
        *,
        camera_name: str = "camera",
        joint_names: Sequence[str] | None = None,
    ) -> Sightings:
        """Sightings from a video (read with OpenCV) and a CSV of ``q`` per frame.

        Raises
        ------
        FileNotFoundError
            ``video`` does not exist.
        FileFormatError
            ``video`` is not a regular file, cannot be opened or has no frames, its frames
            would take more memory than this process can give them, or the CSV is damaged.
        InputError
            The CSV's row count differs from the frame count.
        """
        # open_regular refuses a missing path, a folder or a FIFO before OpenCV sees it (a
        # missing file would print a warning of OpenCV's own and look like a bad video).
        open_regular(video, "video").close()
        # OpenCV's stubs say str, but its binding takes bytes too (the name's own bytes).
        # The demuxers and decoders print what they dislike straight to descriptor 2
        # ("Unexpected element. Expected: LIST."): it goes into the error, not beside it.
        with captured_stderr() as printed:
            cap = cv2.VideoCapture(_opencv_path(video))  # type: ignore[arg-type]
            try:
                frames: list[NDArray[np.uint8]] = []
                room = memory_budget()
                while cap.isOpened():
                    ok, frame = cap.read()
                    if not ok:
                        break
                    rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
                    frames.append(np.asarray(rgb, dtype=np.uint8))
                    room = _take(room, 2 * frames[-1].nbytes, f"the frames of {video}")
                opened = cap.isOpened() or bool(frames)
            finally:
                cap.release()
        said = "; ".join(line.strip() for line in printed if line.strip())[:300]
        why = f" ({said})" if said else ""
        if not opened:
            raise FileFormatError(f"{video}: cannot be opened as a video{why}")
        if not frames:
            raise FileFormatError(f"{video}: has no readable frames{why}")
        return cls._with_csv(
            frames, q_csv, f"{len(frames)} frames in {video}", camera_name, joint_names
        )

    @classmethod
    def from_bag(
        cls,
        path: str | os.PathLike[str],
        image_topic: str,
        joint_topic: str,
        *,
        joints: Sequence[str] | None = None,
        max_lag: float | None = None,
        camera_name: str | None = None,
        progress: bool = False,
    ) -> Sightings:
        """Sightings from a ROS bag (ROS 1 ``.bag``, ROS 2 sqlite3 or mcap): each frame of
        ``image_topic`` with the ``sensor_msgs/JointState`` of ``joint_topic`` nearest to it in
        header time, frames farther than ``max_lag`` seconds from every joint state dropped.

        Needs the rosbags library (``pip install 'visual-cspace[ros]'``). The parameters are
        those of :func:`vcs.io.bags.read_bag_frames`; :func:`vcs.io.read_bag` also returns
        the counts of frames paired, dropped and skipped (:class:`vcs.io.bags.BagReport`).

        Raises
        ------
        InputError
            No such file, topic or joint, an unsupported encoding, or no frame paired.
        FileFormatError
            Not a ROS bag, or a damaged one.
        MissingDependencyError
            rosbags is not installed.
        """
        return cls.from_bag_frames(
            read_bag_frames(
                path,
                image_topic,
                joint_topic,
                joints=joints,
                max_lag=max_lag,
                camera_name=camera_name,
                progress=progress,
            )
        )

    @classmethod
    def from_bag_frames(cls, read: BagFrames) -> Sightings:
        """Sightings of the frames and joint states :func:`vcs.io.bags.read_bag_frames` read."""
        return cls(read.frames, read.q, (read.camera_name,), read.joint_names)

    @classmethod
    def _with_csv(cls, frames, q_csv, what, camera_name, joint_names) -> Sightings:
        q, header = read_q_csv(q_csv)
        if len(q) != len(frames):
            raise InputError(f"{q_csv} has {len(q)} rows of q but there are {what}")
        names = tuple(joint_names) if joint_names is not None else header
        return cls(np.stack(frames), q, (camera_name,), names)


def _opencv_path(path: str | os.PathLike[str]) -> str | bytes:
    """``path`` as OpenCV can take it: text, or the file system's own bytes for a name that
    is not UTF-8 (Python holds its undecodable bytes as lone surrogates, and OpenCV's
    conversion of those to UTF-8 crashes the process)."""
    text = os.fspath(path)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return os.fsencode(text)
    return text


def _take(room: int, n_bytes: int, what: str) -> int:
    """What is left of a memory budget once ``n_bytes`` more are held, or FileFormatError."""
    if n_bytes > room:
        raise FileFormatError(f"{what} would take more memory than this process can give them")
    return room - n_bytes


_MEMBERS = ("images", "q", "camera_names", "joint_names")


def _check_headers(heads: dict[str, NpyHeader], what: str) -> None:
    """Refuse members whose declared shapes cannot be one sightings set, before any of them
    is read: images ``(N, H, W, 3)`` or ``(N, C, H, W, 3)`` with C camera names, ``q``
    ``(N, D)`` with D joint names."""
    images, q = heads["images"].shape, heads["q"].shape
    cams, joints = heads["camera_names"].shape, heads["joint_names"].shape
    n_cams = 1 if len(images) == 4 else images[1] if len(images) == 5 else -1
    if (
        n_cams < 1
        or images[-1] != 3
        or len(q) != 2
        or q[0] != images[0]
        or cams != (n_cams,)
        or joints != (q[1],)
    ):
        raise FileFormatError(
            f"{what}: members declare images {images}, q {q}, camera_names {cams} and "
            f"joint_names {joints}: not one row of q and one name per joint and camera"
        )


def _read_archive(path: str | os.PathLike[str]) -> dict[str, NDArray]:
    """The four arrays of a sightings archive, checked for marker and version, read without
    trusting the file (:class:`vcs.io.safe_npz.SafeArchive`): every member's header is
    checked against the others before any array is allocated."""
    kind = "vcs sightings file"
    with SafeArchive.open(path, kind) as archive:
        what = archive.what
        if "format" not in archive.names or archive.read_text("format") != FORMAT_NAME:
            raise FileFormatError(
                f"{what}: not a {kind} (an .npz without the {FORMAT_NAME!r} marker)"
            )
        version = archive.read_int("version") if "version" in archive.names else None
        if version != FORMAT_VERSION:
            raise FileFormatError(
                f"{what}: sightings file version {version}; this vcs reads version {FORMAT_VERSION}"
            )
        members = archive.names - {"format", "version"}
        if members != set(_MEMBERS):
            missing, extra = set(_MEMBERS) - members, members - set(_MEMBERS)
            raise FileFormatError(
                f"{what}: sightings file lacks {sorted(missing)} / holds unknown {sorted(extra)}"
            )
        _check_headers({name: archive.header(name) for name in _MEMBERS}, what)
        return {
            "images": archive.read("images", "|u1"),
            "q": archive.read("q", ("<f8", "<f4")),
            "camera_names": archive.read("camera_names", "<U"),
            "joint_names": archive.read("joint_names", "<U"),
        }
