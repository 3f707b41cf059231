"""A robot from a URDF file, loaded into a pybullet session: some joints moved, the rest held.

The learner sees only the joints it moves (``q``); every other movable joint of the model is
held at a fixed value, as a user who babbles three joints of a seven-joint arm holds the rest.
"""

from __future__ import annotations

import colorsys
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.planar import BASE_COLOUR
from vcs.world.robot import PALETTE, BaseRobot, limits_array
from vcs.world.urdf.session import Session, find_urdf

__all__ = ["UrdfRobot", "JointInfo", "JointLimits"]

#: Per moved joint, ``(lower, upper)`` or None for the URDF's own limits: a mapping from joint
#: name to pair, or a sequence in the order of the moved joints.
JointLimits = Mapping[str, "tuple[float, float] | None"] | Sequence["tuple[float, float] | None"]

# pybullet's joint type codes (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC): the two a command moves.
_REVOLUTE, _PRISMATIC = 0, 1
_KINDS = {_REVOLUTE: "revolute", _PRISMATIC: "prismatic"}


@dataclass(frozen=True)
class JointInfo:
    """One joint of the model as pybullet reads it.

    Attributes
    ----------
    index : int
        pybullet's joint index, which is also the index of the joint's child link.
    name : str
        The joint's name in the URDF.
    kind : str
        ``"revolute"``, ``"prismatic"``, or ``"fixed"`` (any joint a command cannot move).
    lower, upper : float
        The URDF's limits; ``lower > upper`` for a joint without limits (continuous).
    parent : int
        Index of the parent link (-1: the base).
    link : str
        Name of the child link.
    """

    index: int
    name: str
    kind: str
    lower: float
    upper: float
    parent: int
    link: str


def _extra_colours(n: int) -> list[tuple[int, int, int]]:
    """Colours beyond the palette for models with many links: hues a golden angle apart,
    saturated and mid-bright, so that they stay apart from each other and from a grey floor."""
    out = []
    for i in range(n):
        r, g, b = colorsys.hsv_to_rgb((0.11 + 0.618034 * i) % 1.0, 0.7, 0.8)
        out.append((int(255 * r), int(255 * g), int(255 * b)))
    return out


class UrdfRobot(BaseRobot):
    """A URDF model in a pybullet session, its base bolted where it stands.

    Made by :class:`~vcs.world.urdf.UrdfScene`, which owns the session; see there for the
    parameters.

    Attributes
    ----------
    joint_names : tuple of str
        The moved joints, in the order of ``q``.
    joint_limits : ndarray of shape (n_dof, 2)
        Their limits (radians, or metres for prismatic joints).
    joint_indices : tuple of int
        Their pybullet indices.
    held : dict of str to float
        Every other movable joint and the value it is held at.
    joints : tuple of JointInfo
        All joints of the model.
    body : int
        The model's pybullet body id.
    moved_links : frozenset of int
        Links that some moved joint moves (the others, from the base on, never change pose).
    link_colours : dict of int to tuple of int
        The colour each link was painted (empty unless ``paint_links``).
    feasible : callable or None
        Whether the robot can stand at a pose (the scene sets it: touching neither the ground
        nor itself); :meth:`sample_q` draws only such poses.
    """

    feasible: Callable[[NDArray[np.float64]], bool] | None = None

    def __init__(
        self,
        session: Session,
        urdf: str | os.PathLike[str],
        joints: Sequence[str | int],
        *,
        limits: JointLimits | None = None,
        held: Mapping[str | int, float] | None = None,
        base_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
        base_orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0),
        paint_links: bool = False,
    ) -> None:
        self._session = session
        self.urdf = find_urdf(urdf)
        self.base_position = tuple(float(x) for x in base_position)
        self.base_orientation = tuple(float(x) for x in base_orientation)
        try:
            self.body = int(
                session.call(
                    "loadURDF",
                    str(self.urdf),
                    basePosition=self.base_position,
                    baseOrientation=self.base_orientation,
                    useFixedBase=True,
                )
            )
        except session.pb.error as exc:
            raise InputError(f"pybullet could not load {self.urdf}: {exc}") from exc
        self.joints = tuple(
            self._joint_info(j) for j in range(session.call("getNumJoints", self.body))
        )
        moved = [self._lookup(j) for j in joints]
        if not moved:
            raise InputError("joints: name at least one joint to move")
        if len({j.index for j in moved}) != len(moved):
            raise InputError(f"joints: each joint once, got {list(joints)}")
        for j in moved:
            if j.kind == "fixed":
                raise InputError(f"joint {j.name!r} is fixed in the URDF: a command cannot move it")
        self.joint_names = tuple(j.name for j in moved)
        self.joint_indices = tuple(j.index for j in moved)
        self.joint_limits = self._limits(moved, limits)
        self.held = self._held(held or {})
        for name, value in self.held.items():
            session.call("resetJointState", self.body, self._lookup(name).index, value)
        self.moved_links = self._moved_links()
        self.link_colours: dict[int, tuple[int, int, int]] = {}
        if paint_links:
            self._paint()

    # -- the model's joints ---------------------------------------------------------------

    def _joint_info(self, index: int) -> JointInfo:
        info = self._session.call("getJointInfo", self.body, index)
        kind = _KINDS.get(int(info[2]), "fixed")
        name, link = info[1].decode(), info[12].decode()
        return JointInfo(index, name, kind, float(info[8]), float(info[9]), int(info[16]), link)

    def _lookup(self, joint: str | int) -> JointInfo:
        if isinstance(joint, bool) or not isinstance(joint, str | int | np.integer):
            raise InputError(f"a joint is named by its URDF name or index, got {joint!r}")
        for j in self.joints:
            if joint == j.name or (not isinstance(joint, str) and int(joint) == j.index):
                return j
        names = [j.name for j in self.joints if j.kind != "fixed"]
        raise InputError(f"no joint {joint!r} in {self.urdf.name}; its movable joints: {names}")

    def _limits(self, moved: list[JointInfo], limits: JointLimits | None) -> np.ndarray:
        if limits is None:
            given: list[tuple[float, float] | None] = [None] * len(moved)
        elif isinstance(limits, Mapping):
            unknown = set(limits) - {j.name for j in moved}
            if unknown:
                raise InputError(f"limits given for joints not moved: {sorted(unknown)}")
            given = [limits.get(j.name) for j in moved]
        else:
            given = list(limits)
            if len(given) != len(moved):
                raise InputError(f"limits: {len(given)} pairs for {len(moved)} moved joints")
        pairs = []
        for j, pair in zip(moved, given, strict=True):
            continuous = j.lower > j.upper
            if pair is None:
                # A continuous joint has no limits to take: one turn, centred on zero.
                pair = (-np.pi, np.pi) if continuous else (j.lower, j.upper)
            lo, hi = (float(x) for x in pair)
            if not continuous and (lo < j.lower - 1e-9 or hi > j.upper + 1e-9):
                raise InputError(
                    f"limits of joint {j.name!r}: [{lo:.4g}, {hi:.4g}] leaves the URDF's "
                    f"[{j.lower:.4g}, {j.upper:.4g}]"
                )
            pairs.append((lo, hi))
        return limits_array(pairs)

    def _held(self, held: Mapping[str | int, float]) -> dict[str, float]:
        out: dict[str, float] = {}
        for key, value in held.items():
            j = self._lookup(key)
            if j.name in self.joint_names:
                raise InputError(f"joint {j.name!r} is moved; it cannot also be held")
            if j.kind == "fixed":
                raise InputError(f"joint {j.name!r} is fixed in the URDF; it cannot be held")
            if j.lower <= j.upper and not j.lower - 1e-9 <= value <= j.upper + 1e-9:
                raise InputError(
                    f"held joint {j.name!r} = {value:.4g} is outside its limits "
                    f"[{j.lower:.4g}, {j.upper:.4g}]"
                )
            out[j.name] = float(value)
        for j in self.joints:
            if j.kind == "fixed" or j.name in self.joint_names or j.name in out:
                continue
            # Zero, the model's home, where the URDF allows it; the middle of its range if not.
            inside = j.lower > j.upper or j.lower <= 0.0 <= j.upper
            out[j.name] = 0.0 if inside else 0.5 * (j.lower + j.upper)
        return out

    def _moved_links(self) -> frozenset[int]:
        moved = set(self.joint_indices)
        # Joints come parents first in pybullet's order, so one pass reaches every descendant.
        for j in self.joints:
            if j.parent in moved:
                moved.add(j.index)
        return frozenset(moved)

    @property
    def links(self) -> tuple[int, ...]:
        """All link indices, the base (-1) first."""
        return (-1, *(j.index for j in self.joints))

    def link_name(self, link: int) -> str:
        """The URDF name of link ``link`` (-1: the base)."""
        if link == -1:
            return self._session.call("getBodyInfo", self.body)[0].decode()
        return self.joints[link].link

    # -- moving it ------------------------------------------------------------------------

    def set_pose(self, q: ArrayLike) -> None:
        """Put the moved joints at ``q`` (checked), teleporting: no dynamics are simulated."""
        pose = self.check_q(q)
        for index, value in zip(self.joint_indices, pose, strict=True):
            self._session.call("resetJointState", self.body, index, float(value))

    def sample_q(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Draw ``n`` poses uniformly over the feasible part of the joint limits (by
        rejection): a real robot babbles only where it can go, never through the ground or
        itself, and a link under the floor would hide from the camera.

        Raises
        ------
        InputError
            No feasible pose among many draws (the limits put the robot into the ground).
        """
        n = int(n)
        if self.feasible is None:
            return super().sample_q(rng, n)
        kept: list[NDArray[np.float64]] = []
        drawn = 0
        while len(kept) < n:
            batch = super().sample_q(rng, max(2 * (n - len(kept)), 16))
            drawn += len(batch)
            # In order, stopping at the n-th: the test costs more than the draw.
            for q in batch:
                if self.feasible(q):
                    kept.append(q)
                    if len(kept) == n:
                        break
            if not kept and drawn >= 4096:
                raise InputError(
                    f"no feasible pose of {self.urdf.name} in {drawn} draws within the joint "
                    "limits: every one touches the ground or the robot itself"
                )
        return np.array(kept, dtype=np.float64).reshape(n, self.n_dof)

    def _paint(self) -> None:
        """One flat colour per link with a visual shape, textures dropped: the links that never
        move in the base's grey, each moved link a colour of its own (paper, note 1)."""
        shapes = self._session.call("getVisualShapeData", self.body)
        visual = sorted({int(s[1]) for s in shapes})
        moved = [link for link in visual if link in self.moved_links]
        colours = list(PALETTE) + _extra_colours(max(0, len(moved) - len(PALETTE)))
        for link in visual:
            colour = colours[moved.index(link)] if link in self.moved_links else BASE_COLOUR
            self.link_colours[link] = colour
            self._session.call(
                "changeVisualShape",
                self.body,
                link,
                rgbaColor=[c / 255 for c in colour] + [1.0],
                textureUniqueId=-1,
            )

    def __repr__(self) -> str:
        return f"UrdfRobot({self.urdf.name!r}, joints={list(self.joint_names)})"
