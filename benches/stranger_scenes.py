"""Planning in scenes the project was not tuned on, judged densely by ground truth.

    python benches/stranger_scenes.py [--pairs 30] [--scenes kuka2 kuka3 arm2_slit]

A new user's robot, camera and obstacles: pybullet's KUKA iiwa (two or three of its pitch
joints) beside a box floating at elbow height, and the built-in 2-link arm with two boxes
leaving a passage about a pixel wide at 64 px. For each scene the pipeline runs as a user
would: babble, discover, photograph the obstacles with the robot moved between pictures,
plan with the robot at hand between commands. The pairs are of three kinds: random free
pairs, *hard* ones (the straight motion between them collides), and *near* ones whose start
lies within a pixel's worth of the obstacle (found by bisection to the collision boundary).

The judge is the simulator's own test (``scene.collides``):

* truly connected: a grid flood fill of the joint box (``--grid`` cells a joint, each cell
  and the midpoints to its neighbours checked), start and goal joined to their nearest free
  cells by free straight motions;
* colliding poses: every returned path interpolated at 0.01 rad (or 1/200 of a joint's
  range, whichever is finer) and each pose checked;
* the path's clearance in pixels, as the planner says it (``RoadmapPath.clearance``);
* refusals by reason, with the truth beside them.

Writes ``bench-results/stranger_scenes.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

import vcs
from vcs.world import Box, Scene, demo_scene, obstacle_pictures, sample

KUKA = "kuka_iiwa/model.urdf"
KUKA_JOINTS = {
    "lbr_iiwa_joint_2": (-0.3, 1.4),
    "lbr_iiwa_joint_4": (-1.8, 0.2),
    "lbr_iiwa_joint_6": (-1.5, 1.5),
}
#: A box floating at the iiwa's elbow height, which the arm reaches over and under: the free
#: poses stay one connected region (a 40-cell grid a joint finds one component for two joints).
KUKA_BOX = Box(
    center=(0.55, 0.0), size=(0.12, 0.4), height=0.95, bottom=0.75, colour=(200, 120, 40)
)


@dataclass
class Stranger:
    name: str
    build: Callable[[bool], object]  # obstacles? -> scene
    n_sightings: int


def _kuka(n_joints: int, pixels: int = 64, box: Box = KUKA_BOX) -> Callable[[bool], object]:
    def build(obstacles: bool) -> object:
        from vcs.world.urdf import UrdfScene

        joints = dict(list(KUKA_JOINTS.items())[:n_joints])
        empty = UrdfScene(
            KUKA, list(joints), limits=joints, paint_links=True, resolution=(pixels, pixels)
        )
        if not obstacles:
            return empty
        return UrdfScene(
            KUKA,
            list(joints),
            limits=joints,
            paint_links=True,
            obstacles=[box],
            cameras=empty.cameras,
        )

    return build


def _arm2_slit(obstacles: bool) -> object:
    base = demo_scene("arm2", obstacles=False)
    if not obstacles:
        return base
    # Two boxes 0.16 apart (about 4 pixels at 64 px), the forearm's width and a pixel or so
    # to spare either side.
    boxes = (
        Box(center=(0.85, 0.42), size=(0.3, 0.5), colour=(150, 90, 40), name="left"),
        Box(center=(0.85, -0.24), size=(0.3, 0.5), colour=(150, 90, 40), name="right"),
    )
    return Scene(base.robot, boxes)


SCENES = {
    "kuka2": Stranger("kuka2", _kuka(2), 2000),
    "kuka2_128": Stranger("kuka2_128", _kuka(2, 128), 2000),
    "kuka3": Stranger("kuka3", _kuka(3), 3000),
    "arm2_slit": Stranger("arm2_slit", _arm2_slit, 1500),
}


class Truth:
    """The scene's collision test on poses, motions and a grid of the joint box; with a
    ``clearance`` (metres, URDF scenes), a pose counts as free only that far from the
    obstacles (pybullet's closest points)."""

    def __init__(self, scene, limits: np.ndarray, grid: int, clearance: float = 0.0) -> None:
        self.scene = scene
        self.clearance = clearance
        self.lo, self.hi = limits[:, 0], limits[:, 1]
        self.step = np.minimum(0.01, (self.hi - self.lo) / 200)
        axes = [np.linspace(a, b, grid) for a, b in zip(self.lo, self.hi, strict=True)]
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
        shape = (grid,) * len(axes)
        free = np.array([self.free(c) for c in cells])
        index = np.arange(len(cells)).reshape(shape)
        rows, cols = [], []
        for d in range(len(axes)):
            a = np.take(index, range(grid - 1), axis=d).ravel()
            b = np.take(index, range(1, grid), axis=d).ravel()
            ok = free[a] & free[b]
            mids = 0.5 * (cells[a[ok]] + cells[b[ok]])
            mid_free = np.array([self.free(m) for m in mids], dtype=bool)
            rows.append(a[ok][mid_free])
            cols.append(b[ok][mid_free])
        r, c = np.concatenate(rows), np.concatenate(cols)
        graph = csr_matrix((np.ones(len(r)), (r, c)), shape=(len(cells), len(cells)))
        _, self.labels = connected_components(graph, directed=False)
        self.graph = graph
        self.cells, self.free_cells = cells, free

    def free(self, q: np.ndarray) -> bool:
        if self.clearance <= 0:
            return not self.scene.collides(q)
        scene = self.scene
        if scene.collides(q):
            return False
        scene.robot.set_pose(q)
        for body in scene._obstacle_bodies:
            points = scene.session.call(
                "getClosestPoints", scene.robot.body, body, float(self.clearance)
            )
            if any(pt[8] <= self.clearance for pt in points):
                return False
        return True

    def collides(self, q: np.ndarray) -> bool:
        return bool(self.scene.collides(q))

    def dense(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        n = int(np.ceil(np.max(np.abs(qb - qa) / self.step))) + 1
        return qa + np.linspace(0.0, 1.0, max(n, 2))[:, None] * (qb - qa)

    def motion_free(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        return all(self.free(q) for q in self.dense(qa, qb))

    def component(self, q: np.ndarray) -> int | None:
        """The grid component ``q`` joins by a free straight motion to a near free cell."""
        ids = np.flatnonzero(self.free_cells)
        span = self.hi - self.lo
        near = ids[np.argsort(np.linalg.norm((self.cells[ids] - q) / span, axis=1))[:6]]
        for i in near:
            if self.motion_free(q, self.cells[i]):
                return int(self.labels[i])
        return None

    def connected(self, a: np.ndarray, b: np.ndarray) -> bool:
        if self.motion_free(a, b):
            return True
        ca, cb = self.component(a), self.component(b)
        return ca is not None and ca == cb

    def near_obstacle(self, rng: np.random.Generator, robot) -> np.ndarray:
        """A free pose within ``self.step`` of a colliding one: bisected from a free pose
        toward a colliding one."""
        while True:
            a, b = robot.sample_q(rng, 2)
            if self.free(a) and not self.free(b):
                break
        for _ in range(30):
            mid = 0.5 * (a + b)
            if self.free(mid):
                a = mid
            else:
                b = mid
            if np.max(np.abs(b - a)) < 0.25 * self.step.min():
                break
        return a


def _pairs(
    truth: Truth, scene, rng: np.random.Generator, n: int
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``n`` pairs, a third each random, hard (straight motion blocked) and near. A scene
    whose straight motions are nearly all free gets random pairs for hard ones after
    :data:`_HARD_TRIES` draws (the kind says so)."""
    robot = scene.robot
    out: list[tuple[str, np.ndarray, np.ndarray]] = []
    draws = 0
    while len(out) < n:
        kind = ("random", "hard", "near")[len(out) % 3]
        if kind == "near":
            a = truth.near_obstacle(rng, robot)
            b = scene.free_poses(rng, 1)[0]
        else:
            a, b = scene.free_poses(rng, 2)
            if kind == "hard":
                draws += 1
                if truth.motion_free(a, b):
                    if draws < _HARD_TRIES:
                        continue
                    kind = "random"
        out.append((kind, np.asarray(a, float), np.asarray(b, float)))
    return out


#: Draws of a hard pair (straight motion blocked) before a random one stands in.
_HARD_TRIES = 200


def _pixel_at_obstacle(scene) -> float:
    """The width one pixel of the first camera spans at the first obstacle (metres)."""
    camera = scene.cameras[0]
    box = scene.obstacles[0]
    centre = np.array([*box.center, 0.5 * (box.bottom + box.height)])
    distance = float(np.linalg.norm(centre - np.asarray(camera.position)))
    return 2 * distance * np.tan(np.radians(camera.fov) / 2) / camera.resolution[1]


def evaluate(case: Stranger, n_pairs: int, grid: int, margin: int = 1) -> dict:
    t0 = time.perf_counter()
    empty, scene = case.build(False), case.build(True)
    s = sample(empty, case.n_sightings, seed=0, progress=False)
    irep = vcs.discover(s.images, s.q, progress=False, joint_names=s.joint_names)
    roadmap = vcs.PictureRoadmap(
        irep, obstacle_pictures(scene), observe=lambda q: scene.observe(q, "both"), margin=margin
    )
    t_build = time.perf_counter() - t0
    limits = np.column_stack([irep.q.min(axis=0), irep.q.max(axis=0)])
    t1 = time.perf_counter()
    truth = Truth(scene, limits, grid)
    # Where the scene can say how far the robot is from the obstacles (pybullet), also the
    # pairs connected by poses a pixel's worth clear (at the box, from the camera): what a
    # planner that keeps a one-pixel margin can be asked to find.
    wide = None
    if hasattr(scene, "_obstacle_bodies"):
        wide = Truth(scene, limits, grid, clearance=_pixel_at_obstacle(scene))
    t_truth = time.perf_counter() - t1
    rng = np.random.default_rng(7)
    rows = []
    t2 = time.perf_counter()
    for kind, a, b in _pairs(truth, scene, rng, n_pairs):
        row = {"kind": kind, "connected": truth.connected(a, b)}
        if wide is not None:
            row["connected_a_pixel_clear"] = bool(
                wide.free(a) and wide.free(b) and wide.connected(a, b)
            )
        try:
            path = roadmap.plan(a, b)
        except vcs.PlanningError as exc:
            row.update(found=False, reason=str(exc.reason), message=str(exc))
            rows.append(row)
            continue
        poses = np.concatenate(
            [truth.dense(x, y) for x, y in zip(path.q, path.q[1:], strict=False)]
        )
        colliding = int(sum(truth.collides(q) for q in poses))
        row.update(
            found=True,
            colliding_poses=colliding,
            dense_poses=len(poses),
            clearance_px=path.min_clearance,
            observations=path.observations,
        )
        rows.append(row)
    t_plan = time.perf_counter() - t2
    found = [r for r in rows if r["found"]]
    connected = [r for r in rows if r["connected"]]
    refusals: dict[str, dict[str, int]] = {}
    for r in rows:
        if not r["found"]:
            by = refusals.setdefault(r["reason"], {"truly connected": 0, "not connected": 0})
            by["truly connected" if r["connected"] else "not connected"] += 1
    clear = [r for r in rows if r.get("connected_a_pixel_clear")]
    per_kind = {}
    for kind in ("random", "hard", "near"):
        of = [r for r in rows if r["kind"] == kind and r["connected"]]
        per_kind[kind] = {"connected": len(of), "planned": sum(r["found"] for r in of)}
    return {
        "scene": case.name,
        "margin": margin,
        "sightings": case.n_sightings,
        "dof": irep.dof,
        "pairs": len(rows),
        "truly_connected": len(connected),
        "planned_of_connected": sum(r["found"] for r in connected),
        "planned_where_truth_has_none": sum(r["found"] and not r["connected"] for r in rows),
        "connected_a_pixel_clear": len(clear) if wide is not None else None,
        "planned_of_a_pixel_clear": sum(r["found"] for r in clear) if wide is not None else None,
        "per_kind": per_kind,
        "colliding_poses": int(sum(r["colliding_poses"] for r in found)),
        "dense_poses": int(sum(r["dense_poses"] for r in found)),
        "min_clearance_px": min((r["clearance_px"] for r in found), default=None),
        "refusals": refusals,
        "seconds_build": round(t_build, 1),
        "seconds_truth": round(t_truth, 1),
        "seconds_plan": round(t_plan, 1),
        "rows": rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=30)
    parser.add_argument("--grid", type=int, default=0, help="cells a joint (default 80 / 30)")
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    parser.add_argument("--margin", type=int, default=1, help="the roadmap's margin, pixels")
    parser.add_argument("--out", type=Path, default=Path("bench-results"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    print(
        f"{'scene':<10} {'dof':>3} {'pairs':>5} {'conn':>4} {'planned':>7} {'1px clear':>9} "
        f"{'hard':>7} "
        f"{'near':>7} {'collide':>9} {'min px':>6}  refusals (truly connected / not)"
    )
    for name in args.scenes:
        case = SCENES[name]
        n_joints = 3 if name == "kuka3" else 2
        grid = args.grid or (80 if n_joints == 2 else 30)
        r = evaluate(case, args.pairs, grid, args.margin)
        results.append(r)
        k = r["per_kind"]
        refusals = ", ".join(
            f"{reason} {v['truly connected']}/{v['not connected']}"
            for reason, v in sorted(r["refusals"].items())
        )
        print(
            f"{name:<10} {r['dof']:>3} {r['pairs']:>5} {r['truly_connected']:>4} "
            f"{r['planned_of_connected']:>3}/{r['truly_connected']:<3} "
            f"{r['planned_of_a_pixel_clear']!s:>4}/{r['connected_a_pixel_clear']!s:<4} "
            f"{k['hard']['planned']:>3}/{k['hard']['connected']:<3} "
            f"{k['near']['planned']:>3}/{k['near']['connected']:<3} "
            f"{r['colliding_poses']:>4}/{r['dense_poses']:<6} {r['min_clearance_px']!s:>6}  "
            f"{refusals}",
            flush=True,
        )
    (args.out / "stranger_scenes.json").write_text(json.dumps(results, indent=1, default=str))
    print(f"wrote {args.out / 'stranger_scenes.json'}")


if __name__ == "__main__":
    main()
