"""The ground truth of a URDF scene: pybullet's collision test between the robot, the boxes, the
ground and the robot itself.

A contact counts when pybullet's closest-point query finds the two shapes at distance zero or
less (``getClosestPoints``, an exact query on the current link poses: nothing is simulated).
The base is bolted to the ground, so the ground counts only against links some moved joint
moves. Self-collision is tested between pairs of links whose relative pose some moved joint
changes, less the pairs joined by a joint (adjacent links overlap by design) and those touching
in every one of a few random poses (shapes that overlap by design, which MoveIt's setup
assistant disables the same way).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np

from vcs.world.urdf.robot import UrdfRobot
from vcs.world.urdf.session import Session

__all__ = ["CollisionTest"]

# Random poses tried to find the link pairs that always touch; a pair that some pose separates
# is a real self-collision wherever it touches.
_ALWAYS_POSES = 32


class CollisionTest:
    """Whether the robot, at the pose the session holds, touches anything it must not.

    Parameters
    ----------
    session : Session
    robot : UrdfRobot
    obstacles : sequence of int
        Body ids of the obstacles.
    ground : int or None
        Body id of the ground plane.
    self_collision : bool
        Test the robot against itself too.

    Attributes
    ----------
    self_pairs : tuple of (int, int)
        The link pairs tested for self-collision.
    """

    def __init__(
        self,
        session: Session,
        robot: UrdfRobot,
        obstacles: Sequence[int],
        ground: int | None,
        self_collision: bool = True,
    ) -> None:
        self._session = session
        self._robot = robot
        self.obstacles = tuple(int(b) for b in obstacles)
        self.ground = ground
        self._parent = {j.index: j.parent for j in robot.joints}
        solid = [
            link for link in robot.links if session.call("getCollisionShapeData", robot.body, link)
        ]
        self._ground_links = tuple(link for link in solid if link in robot.moved_links)
        self.self_pairs: tuple[tuple[int, int], ...] = ()
        if self_collision:
            self.self_pairs = self._pairs(solid)

    def _touch(
        self, body_a: int, body_b: int, link_a: int | None = None, link_b: int | None = None
    ) -> bool:
        kwargs = {}
        if link_a is not None:
            kwargs["linkIndexA"] = link_a
        if link_b is not None:
            kwargs["linkIndexB"] = link_b
        points = self._session.call("getClosestPoints", body_a, body_b, 0.0, **kwargs)
        return any(pt[8] <= 0.0 for pt in points)

    def _path_moves(self, a: int, b: int) -> bool:
        """Whether a moved joint lies on the kinematic path between links ``a`` and ``b``."""

        def chain(link: int) -> list[int]:
            out = [link]
            while out[-1] != -1:
                out.append(self._parent[out[-1]])
            return out

        ca, cb = chain(a), chain(b)
        common = next(link for link in ca if link in cb)
        # Joint k joins link k to its parent: the path's joints are the links below `common`.
        on_path = ca[: ca.index(common)] + cb[: cb.index(common)]
        return any(link in self._robot.joint_indices for link in on_path)

    def _pairs(self, solid: list[int]) -> tuple[tuple[int, int], ...]:
        robot, body, parent = self._robot, self._robot.body, self._parent
        candidates = [
            (a, b)
            for a, b in combinations(solid, 2)
            if parent.get(b) != a and parent.get(a) != b and self._path_moves(a, b)
        ]
        always = set(candidates)
        for q in robot.sample_q(np.random.default_rng(0), _ALWAYS_POSES):
            robot.set_pose(q)
            always = {(a, b) for a, b in always if self._touch(body, body, a, b)}
            if not always:
                break
        return tuple(pair for pair in candidates if pair not in always)

    def obstacle_contact(self) -> bool:
        """The robot touches an obstacle."""
        return any(self._touch(self._robot.body, ob) for ob in self.obstacles)

    def ground_contact(self) -> bool:
        """A link that moves touches the ground."""
        if self.ground is None:
            return False
        return any(
            self._touch(self._robot.body, self.ground, link, -1) for link in self._ground_links
        )

    def self_contact(self) -> bool:
        """Two links that can come together touch."""
        body = self._robot.body
        return any(self._touch(body, body, a, b) for a, b in self.self_pairs)

    def __call__(self) -> bool:
        return self.obstacle_contact() or self.ground_contact() or self.self_contact()
