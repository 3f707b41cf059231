"""The Visual Roadmap against ground truth and against OMPL's PRM* (paper, algorithm 2).

    python benches/roadmap_eval.py [--pairs 100] [--runs 5] [--cases disk arm2_1box ...]

For each case study with obstacles, the pipeline runs as a user would run it, from pictures:
babble sightings in the empty workspace, discover the i-representation, photograph the
obstacles with the robot standing in the scene (:func:`vcs.world.obstacle_pictures`), build
the roadmap, then plan between ``--pairs`` random truly free start/goal commands. The
simulator's ``scene.collides`` is the judge of:

* nodes: truly colliding nodes kept (must be 0), truly free nodes deleted, and how many of
  those the one-pixel safety margin costs (the same roadmap with ``margin=0``);
* success: a path found when one exists in the ground-truth free roadmap (the same k-NN
  graph with nodes and edges judged by ``scene.collides`` at twice the planner's resolution,
  start and goal joined to the nearest truly reachable free nodes);
* the share of returned paths collision-free along the whole interpolated route (every
  via-point and the midpoint of every step);
* pictures the local planner took, lazy (all queries on one roadmap, edges cached) and eager
  (every edge between free nodes checked once, plus each query's connections);
* path length in q against OMPL's PRM* (``ompl`` 2.x from PyPI) given the true collision
  checker and the same number of samples, over ``--runs`` seeds; the issue's target is the
  visual roadmap within 1.3x of PRM*'s length on average.

The two-arm carrier is planned in its true configuration space, the box position: OMPL
samples box positions and the commands come from inverse kinematics. The SCARA case reports
how conservative the ceiling camera alone is, and what a side camera gives back.

Writes ``bench-results/roadmap_eval.json`` and ``roadmap_eval.png``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import scipy.sparse as sp
import torch
from scipy.sparse.csgraph import connected_components, dijkstra

import vcs
from vcs.world import Box, Scene, demo_scene, obstacle_pictures, sample

RESOLUTION = 0.02  # the planner's default: 2% of each joint's sighted range
N_CONNECT = 10


@dataclass
class Case:
    name: str
    scene: Callable[[bool], Scene]  # obstacles? -> scene
    n_sightings: int
    dof: int
    interpolate: str = "q"


def _with_second_box(name: str) -> Callable[[bool], Scene]:
    def build(obstacles: bool) -> Scene:
        base = demo_scene(name, obstacles=obstacles)
        if not obstacles:
            return base
        extra = Box(center=(-0.45, -0.5), size=(0.2, 0.2), colour=(60, 110, 40), name="box2")
        return Scene(base.robot, (*base.obstacles, extra))

    return build


CASES = {
    "disk": Case("disk", lambda o: demo_scene("disk", obstacles=o), 1500, 2),
    "arm2_1box": Case("arm2_1box", lambda o: demo_scene("arm2", obstacles=o), 1500, 2),
    "arm2_2box": Case("arm2_2box", _with_second_box("arm2"), 1500, 2),
    "arm3_1box": Case("arm3_1box", lambda o: demo_scene("arm3", obstacles=o), 3000, 3),
    "arm3_2box": Case("arm3_2box", _with_second_box("arm3"), 3000, 3),
    "carrier": Case("carrier", lambda o: demo_scene("carrier", obstacles=o), 2000, 2, "v"),
}


# -- ground truth ---------------------------------------------------------------------------


class Truth:
    """``scene.collides`` along motions: straight in q, or for the carrier straight in the
    box position (its true configuration space) through inverse kinematics."""

    def __init__(self, scene: Scene, span: np.ndarray) -> None:
        self.scene = scene
        self.step = 0.5 * RESOLUTION * span  # twice as fine as the planner
        self.carrier = isinstance(scene.robot, vcs.world.TwoArmCarrier)

    def free(self, q: np.ndarray) -> bool:
        return not self.scene.collides(q)

    def motion(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        n = int(np.ceil(np.max(np.abs(qb - qa) / self.step))) + 1
        t = np.linspace(0.0, 1.0, max(n, 2))[:, None]
        if not self.carrier:
            return qa + t * (qb - qa)
        robot = self.scene.robot
        xa, xb = (np.asarray(robot.box_pose(q)[:2]) for q in (qa, qb))
        q, _ = robot.q_from_box(xa + t * (xb - xa))
        return q

    def motion_free(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        return all(self.free(q) for q in self.motion(qa, qb)[1:-1])


def truth_graph(irep: vcs.IRepresentation, node_free: np.ndarray, truth: Truth) -> sp.csr_matrix:
    g = irep.graph
    rows = np.repeat(np.arange(g.n_nodes), np.diff(g.indptr))
    cols = g.indices
    keep = (rows < cols) & node_free[rows] & node_free[cols]
    ok = [
        truth.motion_free(irep.q[i], irep.q[j]) for i, j in zip(rows[keep], cols[keep], strict=True)
    ]
    r, c = rows[keep][ok], cols[keep][ok]
    w = np.maximum(np.linalg.norm(irep.q[r] - irep.q[c], axis=1), 1e-12)
    m = sp.csr_matrix((w, (r, c)), shape=(g.n_nodes, g.n_nodes))
    return m + m.T


def truth_connect(q: np.ndarray, nodes_q: np.ndarray, free: np.ndarray, truth: Truth) -> list[int]:
    ids = np.flatnonzero(free)
    order = ids[np.argsort(np.linalg.norm(nodes_q[ids] - q, axis=1))[:N_CONNECT]]
    return [int(i) for i in order if truth.motion_free(q, nodes_q[i])]


def route_free(path_q: np.ndarray, truth: Truth) -> bool:
    mids = 0.5 * (path_q[1:] + path_q[:-1])
    return all(truth.free(q) for q in path_q) and all(truth.free(q) for q in mids)


# -- OMPL PRM* --------------------------------------------------------------------------------


def prmstar_lengths(
    case: Case, scene: Scene, pairs: list, n_samples: int, seed: int
) -> tuple[np.ndarray, int]:
    """Path lengths (in q) of PRM*'s roadmap with ``n_samples`` milestones and the true
    checker; queries join start and goal to their nearest reachable milestones as the
    visual roadmap does. NaN where it finds no path."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(seed)
    robot = scene.robot
    carrier = case.interpolate == "v"
    if carrier:
        lo, hi = np.array(robot.box_region).reshape(2, 2).T

        def to_q(x: np.ndarray) -> tuple[np.ndarray, bool]:
            q, ok = robot.q_from_box(x[None])
            return q[0], bool(ok[0])
    else:
        lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]

        def to_q(x: np.ndarray) -> tuple[np.ndarray, bool]:
            return x, True

    dim = len(lo)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def valid(state) -> bool:
        q, ok = to_q(np.array([state[i] for i in range(dim)]))
        return ok and not scene.collides(q)

    si.setStateValidityChecker(valid)
    # OMPL's resolution is a fraction of the space's extent; ours is per joint range.
    si.setStateValidityCheckingResolution(0.5 * RESOLUTION)
    si.setup()
    planner = og.PRMstar(si)
    planner.setProblemDefinition(ob.ProblemDefinition(si))
    planner.setup()
    while planner.milestoneCount() < n_samples:
        planner.growRoadmap(0.002)
    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    n = data.numVertices()
    x = np.array([[data.getVertex(i).getState()[j] for j in range(dim)] for i in range(n)])
    qs = np.array([to_q(xi)[0] for xi in x])
    rows, cols = [], []
    for i in range(n):
        for j in data.getEdges(i):
            rows.append(i)
            cols.append(j)
    rows_a, cols_a = np.array(rows), np.array(cols)
    w = _q_length_between(case, robot, x, qs, rows_a, cols_a)
    graph = sp.csr_matrix((w, (rows_a, cols_a)), shape=(n, n))
    graph = graph.maximum(graph.T)
    truth = Truth(scene, np.ptp(qs, axis=0))
    out = np.full(len(pairs), np.nan)
    all_free = np.ones(n, bool)
    for k, (a, b) in enumerate(pairs):
        if truth.motion_free(a, b):
            out[k] = float(np.linalg.norm(b - a))
            continue
        sa = truth_connect(a, qs, all_free, truth)
        sb = truth_connect(b, qs, all_free, truth)
        if not sa or not sb:
            continue
        via = dijkstra(graph, directed=False, indices=sa)[:, sb]  # (starts, goals)
        to_start = np.linalg.norm(qs[sa] - a, axis=1)[:, None]
        to_goal = np.linalg.norm(qs[sb] - b, axis=1)[None, :]
        out[k] = float(np.min(to_start + via + to_goal))
    return out, n


def _prmstar_run(name: str, pairs: list, n_samples: int, run: int) -> tuple[np.ndarray, int]:
    case = CASES[name]
    return prmstar_lengths(case, case.scene(True), pairs, n_samples, seed=run + 1)


def _q_length_between(case, robot, x, qs, rows, cols) -> np.ndarray:
    if case.interpolate != "v":
        return np.maximum(np.linalg.norm(qs[rows] - qs[cols], axis=1), 1e-12)
    # The carrier: an edge is straight in the box position; its length in q follows the IK.
    t = np.linspace(0.0, 1.0, 9)[:, None, None]
    xs = x[rows][None] + t * (x[cols] - x[rows])[None]
    q, _ = robot.q_from_box(xs.reshape(-1, 2))
    q = q.reshape(len(t), len(rows), -1)
    return np.maximum(np.linalg.norm(np.diff(q, axis=0), axis=2).sum(axis=0), 1e-12)


# -- one case ---------------------------------------------------------------------------------


def evaluate(case: Case, n_pairs: int, runs: int) -> dict:
    t0 = time.perf_counter()
    empty, scene = case.scene(False), case.scene(True)
    s = sample(empty, case.n_sightings, seed=0, progress=False)
    irep = vcs.discover(s.images, s.q, dof=case.dof, progress=False)
    pictures = obstacle_pictures(scene)
    observe = lambda q: scene.observe(q, "both")  # noqa: E731
    kwargs = dict(observe=observe, resolution=RESOLUTION, interpolate=case.interpolate)
    roadmap = vcs.PictureRoadmap(irep, pictures, **kwargs)
    no_margin = vcs.PictureRoadmap(irep, pictures, margin=0, **kwargs)
    t_build = time.perf_counter() - t0

    truth = Truth(scene, np.ptp(irep.q, axis=0))
    collide = np.array([scene.collides(q) for q in irep.q])
    free = roadmap.node_free
    nodes = {
        "n": int(len(free)),
        "truly_free": int((~collide).sum()),
        "kept": int(free.sum()),
        "colliding_kept": int((free & collide).sum()),
        "free_deleted": int((~free & ~collide).sum()),
        "free_deleted_margin0": int((~no_margin.node_free & ~collide).sum()),
        "colliding_kept_margin0": int((no_margin.node_free & collide).sum()),
    }

    tg = truth_graph(irep, ~collide, truth)
    _, labels = connected_components(tg, directed=False)
    rng = np.random.default_rng(7)
    pairs = [tuple(scene.free_poses(rng, 2)) for _ in range(n_pairs)]
    exists, found, safe, lengths, lazy_obs, tilts = [], [], [], [], 0, []
    reasons: dict[str, int] = {}
    t1 = time.perf_counter()
    for a, b in pairs:
        sa = truth_connect(a, irep.q, ~collide, truth)
        sb = truth_connect(b, irep.q, ~collide, truth)
        has = bool(sa and sb and labels[sa[0]] == labels[sb[0]]) or truth.motion_free(a, b)
        exists.append(has)
        try:
            path = roadmap.plan(a, b, mode="lazy")
        except vcs.PlanningError as e:
            found.append(False)
            lengths.append(np.nan)
            # Split by whether the ground truth has a path: only those failures count.
            key = ("exists: " if has else "none in truth: ") + str(e.reason)
            reasons[key] = reasons.get(key, 0) + 1
            continue
        found.append(True)
        lazy_obs += path.observations
        safe.append(route_free(path.q, truth))
        lengths.append(path.length)
        if truth.carrier:
            tilts.append(max(abs(np.degrees(scene.robot.box_pose(q)[2])) for q in path.q))
    t_plan = time.perf_counter() - t1
    exists_a, found_a = np.array(exists), np.array(found)

    eager_obs = roadmap.check_edges()
    for a, b in pairs:
        try:
            eager_obs += roadmap.plan(a, b, mode="eager").observations
        except vcs.PlanningError:
            pass

    ompl_runs, milestones = [], []
    # One process per PRM* run: OMPL's Python bindings leak the state wrappers handed to the
    # validity callback (about a kilobyte per call, millions of calls), and a process that
    # exits gives them back. Spawned, not forked, so no thread state is inherited.
    spawn = multiprocessing.get_context("spawn")
    for run in range(runs):
        with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
            lens, m = pool.submit(_prmstar_run, case.name, pairs, case.n_sightings, run).result()
        ompl_runs.append(lens)
        milestones.append(m)
    ompl = np.array(ompl_runs)
    ours = np.array(lengths)
    both = np.isfinite(ours) & np.isfinite(ompl).all(axis=0)
    ratio = ours[both] / ompl[:, both].mean(axis=0) if both.any() else np.array([np.nan])
    per_run = [float(np.mean(ours[both] / r[both])) for r in ompl] if both.any() else []
    return {
        "case": case.name,
        "sightings": case.n_sightings,
        "dof": case.dof,
        "nodes": nodes,
        "pairs": n_pairs,
        "exist_in_truth": int(exists_a.sum()),
        "found": int(found_a.sum()),
        "found_where_exists": int((found_a & exists_a).sum()),
        "found_where_truth_has_none": int((found_a & ~exists_a).sum()),
        "success_rate": float((found_a & exists_a).sum() / max(exists_a.sum(), 1)),
        "collision_free_share": float(np.mean(safe)) if safe else float("nan"),
        "failures": reasons,
        "length_ratio_mean": float(np.mean(ratio)),
        "length_ratio_median": float(np.median(ratio)),
        "length_ratio_per_run": per_run,
        "compared_pairs": int(both.sum()),
        "ompl_found_share": float(np.isfinite(ompl).mean()),
        "ompl_milestones": milestones,
        "observations_lazy": int(lazy_obs),
        "observations_eager": int(eager_obs),
        "max_box_tilt_deg": float(max(tilts)) if tilts else None,
        "seconds_build": round(t_build, 1),
        "seconds_plan_lazy": round(t_plan, 1),
        "ours_lengths": [None if not np.isfinite(v) else float(v) for v in ours],
    }


def scara_views() -> dict:
    """Free poses the ceiling camera alone deletes, and what a side camera gives back."""
    scene = demo_scene("scara")
    robot = scene.robot
    cameras = [robot.ceiling_camera(), robot.side_camera()]
    both = Scene(robot, scene.obstacles, cameras)
    s = sample(Scene(robot, (), cameras), 3000, seed=0, progress=False)
    irep = vcs.discover(s.view(0), s.q, progress=False, dof=4)
    single = vcs.PictureRoadmap(
        irep, obstacle_pictures(scene), observe=lambda q: scene.observe(q, "both")
    )
    double = vcs.PictureRoadmap(
        irep,
        obstacle_pictures(both),
        observe=lambda q: both.observe(q, "both"),
        views=[s.view(1)],
    )
    collide = np.array([scene.collides(q) for q in s.q])
    out = {"n": len(s.q), "truly_free": int((~collide).sum())}
    for name, r in (("ceiling", single), ("ceiling+side", double)):
        out[name] = {
            "kept": int(r.node_free.sum()),
            "free_deleted": int((~r.node_free & ~collide).sum()),
            "colliding_kept": int((r.node_free & collide).sum()),
        }
    return out


def plot(results: list[dict], path: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    names = [r["case"] for r in results]
    x = np.arange(len(names))
    axes[0].bar(x - 0.2, [100 * r["success_rate"] for r in results], 0.4, label="success")
    axes[0].bar(
        x + 0.2, [100 * r["collision_free_share"] for r in results], 0.4, label="collision-free"
    )
    axes[0].set_ylabel("%")
    axes[0].set_ylim(0, 105)
    axes[0].legend(loc="lower left")
    axes[0].set_title("paths judged by ground truth")
    axes[1].bar(x, [r["length_ratio_mean"] for r in results], color="tab:green")
    axes[1].axhline(1.3, color="k", ls="--", lw=1, label="target 1.3")
    axes[1].set_title("length / PRM* length (mean)")
    axes[1].legend()
    axes[2].bar(x - 0.2, [r["observations_lazy"] for r in results], 0.4, label="lazy")
    axes[2].bar(x + 0.2, [r["observations_eager"] for r in results], 0.4, label="eager")
    axes[2].set_yscale("log")
    axes[2].set_title("pictures taken by the local planner")
    axes[2].legend()
    for ax in axes:
        ax.set_xticks(x, names, rotation=30, ha="right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=100)
    parser.add_argument("--runs", type=int, default=5, help="PRM* seeds")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--no-scara", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("bench-results"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    header = (
        f"{'case':<10} {'kept/free':>10} {'bad':>4} {'-margin':>7} {'exist':>5} "
        f"{'found':>5} {'success':>7} {'safe':>6} {'len/PRM*':>8} {'lazy obs':>8} "
        f"{'eager obs':>9}"
    )
    print(header)
    for name in args.cases:
        r = evaluate(CASES[name], args.pairs, args.runs)
        results.append(r)
        n = r["nodes"]
        print(
            f"{name:<10} {n['kept']:>5}/{n['truly_free']:<4} {n['colliding_kept']:>4} "
            f"{n['free_deleted'] - n['free_deleted_margin0']:>7} {r['exist_in_truth']:>5} "
            f"{r['found']:>5} {100 * r['success_rate']:>6.1f}% "
            f"{100 * r['collision_free_share']:>5.1f}% {r['length_ratio_mean']:>8.3f} "
            f"{r['observations_lazy']:>8} {r['observations_eager']:>9}",
            flush=True,
        )
    report: dict = {"cases": results}
    if not args.no_scara:
        report["scara"] = scara_views()
        print("scara", json.dumps(report["scara"]))
    (args.out / "roadmap_eval.json").write_text(json.dumps(report, indent=1))
    plot(results, args.out / "roadmap_eval.png")
    print(f"wrote {args.out / 'roadmap_eval.json'} and {args.out / 'roadmap_eval.png'}")


if __name__ == "__main__":
    main()
