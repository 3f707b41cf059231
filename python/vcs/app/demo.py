"""The whole paper on a built-in robot (or a URDF arm in pybullet), end to end: the ``vcs demo``
command.

One run babbles the simulated robot in its empty workspace, estimates its degrees of freedom
from the pictures alone, discovers the VCS and the sensorimotor maps (algorithm 1), repeats
the figure-6 experiment, photographs the obstacles, builds the Visual Roadmap, plans between
two pictures of the robot (algorithm 2), and executes the plan in the simulator, where the
ground truth (``Scene.collides``) judges it. A batch of random start/goal pairs measures the
planner's success and the collision-free share of its routes; each pair it refuses is judged
by the truth too (:mod:`vcs.app.truth`): truly blocked or disconnected, a pose the cameras
cannot tell free, or the planner's own failure. Everything lands in a report
folder: figures, an animation, ``summary.json`` and an ``index.html`` that opens without a
server.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs._progress import progress_bar
from vcs.errors import InputError, PlanningError
from vcs.io.via_points import write_via_points
from vcs.world import DEMOS, URDF_DEMOS, BaseScene, Scene, demo_scene, obstacle_pictures, sample

__all__ = ["DemoSettings", "DEMO_SETTINGS", "run_demo"]


@dataclass(frozen=True)
class DemoSettings:
    """How one case study is run.

    Attributes
    ----------
    n_sightings : int
        Pictures babbled in the empty workspace.
    interpolate : {"q", "v"}
        How the local planner moves along an edge (``"v"`` for the closed-chain carrier).
    paper : str
        What the paper shows for this case, for the report.
    side_camera : bool
        Add a side camera for the roadmap (the VCS still comes from the first camera): a
        pose is free when it is free in either view, which gives back the poses the first
        view alone must delete.
    """

    n_sightings: int
    interpolate: str = "q"
    paper: str = ""
    side_camera: bool = False


DEMO_SETTINGS = {
    "disk": DemoSettings(1500, paper="figure 1: a disk robot moving around a table"),
    "arm2": DemoSettings(2000, paper="figure 2: a planar 2-link arm"),
    "arm3": DemoSettings(3000, paper="figure 2: a 3-DOF arm (the PUMA's first joints)"),
    "trajectory": DemoSettings(1000, paper="figure 2: Nao's 1-DOF arm trajectory"),
    "scara": DemoSettings(
        3000, paper="figure 7: a 4-DOF SCARA seen from the ceiling", side_camera=True
    ),
    "carrier": DemoSettings(
        2000, "v", paper="figure 8: two arms carry a box upright through a hole"
    ),
    # Beyond the paper: industrial arms from URDF files, pictured by pybullet's renderer. Its
    # pictures cost more (the Panda's 1000 took 66 s in one demo run, the disk's 1500 0.55 s
    # under the same load), hence fewer sightings.
    "panda": DemoSettings(
        1000, paper="beyond the paper: a Franka Panda (URDF) moves 3 joints past a box"
    ),
    "xarm": DemoSettings(800, paper="beyond the paper: an xArm6 (URDF) moves 2 joints past a box"),
}

#: Random start/goal pairs planned to measure success and safety.
N_TRIALS = 20

#: Random pairs of pictures tried for the route the report shows.
_SHOWN_PAIR_TRIES = 40

#: Batch size of both figure-6 learners in the demo.
DEMO_FIGURE6_BATCH_SIZES = (128,)
#: Each figure-6 learner's step in the demo: the one it chose from figure 6's two in every
#: case study (the pixels 3e-4, v 3e-2; ``vcs demo all``, 2026-12-18), so that the demo no
#: longer trains the two it always dropped, a network on pixels among them.
DEMO_FIGURE6_RATES = {"image": (3e-4,), "vcs": (3e-2,)}


def _route_free(scene: BaseScene, route: NDArray[np.float64]) -> bool:
    """Ground truth along the whole route: every via-point and the midpoint of each step."""
    mids = 0.5 * (route[1:] + route[:-1])
    return not any(scene.collides(q) for q in np.vstack([route, mids]))


def run_demo(
    name: str,
    out: str | Path = "vcs-report",
    *,
    n_sightings: int | None = None,
    seed: int = 0,
    progress: bool = True,
    figure6_epochs: int = 150,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the paper end to end on the built-in robot ``name``; write its report to ``out``.

    Parameters
    ----------
    name : {"disk", "arm2", "arm3", "trajectory", "scara", "carrier", "panda", "xarm"}
        ``"panda"`` and ``"xarm"`` need pybullet (the ``urdf`` extra).
    out : path-like
        Report folder (created).
    n_sightings : int, optional
        Default per robot (:data:`DEMO_SETTINGS`).
    seed : int
        Seeds the sightings, the training, and the start/goal choices.
    progress : bool
        Progress bars for the long stages.
    figure6_epochs : int
        Training budget of both figure-6 learners.
    log : callable
        Where the short progress lines go.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    import torch

    from vcs.app.report import write_summary
    from vcs.app.report.plan_sections import Trials
    from vcs.app.report.runs import DemoRun, write_demo_report
    from vcs.app.truth import VERDICTS, GroundTruth
    from vcs.irep.discovery import discover
    from vcs.maps.figure6 import figure6, plot_figure6
    from vcs.plan.pictures import PictureRoadmap

    if name not in DEMO_SETTINGS:
        raise InputError(f"unknown demo {name!r}; choose one of {DEMOS + URDF_DEMOS}")
    settings = DEMO_SETTINGS[name]
    n = int(n_sightings or settings.n_sightings)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    seconds: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[stage] = round(now - clock, 2)
        clock = now

    empty, scene = demo_scene(name, obstacles=False), demo_scene(name)
    if settings.side_camera:
        assert isinstance(scene, Scene) and isinstance(empty, Scene)  # the SCARA's
        cameras = [scene.cameras[0], scene.robot.side_camera()]  # type: ignore[attr-defined]
        empty = Scene(empty.robot, (), cameras)
        scene = Scene(scene.robot, scene.obstacles, cameras)
    robot = scene.robot
    true_dof = int(getattr(robot, "manifold_dim", robot.n_dof))

    # Algorithm 1: sightings, DOF, VCS, maps.
    sightings = sample(empty, n, seed=seed, progress=progress)
    lap("sighting")
    irep = discover(
        sightings.view(0),
        sightings.q,
        random_state=seed,
        progress=progress,
        joint_names=sightings.joint_names,
    )
    lap("discover")
    log(f"{name}: {n} sightings; estimated DOF {irep.dof} (true {true_dof}); {irep!r}")
    fidelity = irep.fidelity
    assert fidelity is not None  # discover measures it
    if fidelity.unresolved:
        log(f"{name}: joints not resolved from pictures: {', '.join(fidelity.unresolved)}")
    # One batch size keeps the demo quick; choosing it too, as figure6 does by default, costs
    # more than it shows (docs/design-notes.md).
    f6 = figure6(
        sightings.images,
        sightings.q,
        irep.v,
        epochs=figure6_epochs,
        batch_sizes=DEMO_FIGURE6_BATCH_SIZES,
        learning_rates=DEMO_FIGURE6_RATES,
        random_state=seed,
    )
    f6_figure = plot_figure6({name: f6}, folder / "figure6.png")
    lap("figure6")

    # Algorithm 2: obstacle, roadmap, a plan between two pictures, its execution.
    observe = lambda q: scene.observe(q, "both")  # noqa: E731
    roadmap = PictureRoadmap(
        irep,
        obstacle_pictures(scene, seed=seed),
        observe=observe,
        views=[sightings.view(c) for c in range(1, sightings.n_cameras)],
        interpolate=settings.interpolate,  # type: ignore[arg-type]
    )
    truth_nodes = np.array([scene.collides(q) for q in irep.q])
    rng = np.random.default_rng(seed + 1)
    # The pair to show: among random free pairs that plan, the one the obstacle makes go
    # furthest round (path length over straight distance). Each is planned from pictures.
    demo_path, demo_pair, detour = None, None, 0.0
    refused: dict[str, int] = {}  # why pairs of pictures were not planned, for the report
    for _ in range(_SHOWN_PAIR_TRIES):
        a, b = scene.free_poses(rng, 2)
        try:
            p = roadmap.plan(observe(a), observe(b))
        except PlanningError as e:
            refused[str(e.reason)] = refused.get(str(e.reason), 0) + 1
            continue
        ratio = p.length / max(float(np.linalg.norm(p.q[-1] - p.q[0])), 1e-12)
        if ratio > detour:
            demo_path, demo_pair, detour = p, (a, b), ratio
        if detour > 1.3:
            break
    lap("roadmap and plan")

    trials: list[dict[str, Any]] = []
    for a, b in progress_bar(
        [tuple(scene.free_poses(rng, 2)) for _ in range(N_TRIALS)],
        desc="planning trials",
        enabled=progress,
        leave=False,
    ):
        try:
            p = roadmap.plan(a, b)
            trials.append({"found": True, "safe": _route_free(scene, p.q), "length": p.length})
        except PlanningError as e:
            trials.append({"found": False, "reason": str(e.reason), "start": a, "goal": b})
    found = [t for t in trials if t["found"]]
    reasons: dict[str, int] = {}
    by_truth: dict[str, dict[str, int]] = {v: {} for v in VERDICTS}
    truth = None
    for t in trials:
        if not t["found"]:
            reasons[t["reason"]] = reasons.get(t["reason"], 0) + 1
            truth = truth or GroundTruth(scene, irep.q, irep.graph)
            t["truth"] = truth.judge(t.pop("start"), t.pop("goal"), t["reason"])
            verdict = by_truth[t["truth"]]
            verdict[t["reason"]] = verdict.get(t["reason"], 0) + 1
    for verdict_name, counts in by_truth.items():
        if counts:
            log(f"{name}: refused, {verdict_name}: {counts}")
    lap("planning trials")

    summary: dict[str, Any] = {
        "robot": name,
        "paper": settings.paper,
        "n_sightings": n,
        "cameras": list(scene.camera_names),
        "joints": list(irep.joint_names),
        "true_dof": true_dof,
        "estimated_dof": irep.dof,
        "residual_variance": irep.residual_variance,
        "dof_evidence": irep.dof_evidence,
        "inverse_map_rmse": irep.inverse_map.validation_rmse_,
        "fidelity": {
            j.name: {
                "query_share": j.query_share,
                "inverse_share": j.inverse_share,
                "resolution": j.resolution,
                "resolved": j.resolved,
            }
            for j in fidelity.joints
        },
        "distinguishable": fidelity.distinguishability.distinguishable,
        "figure6": {
            "image_rmse": f6.image_rmse,
            "vcs_rmse": f6.vcs_rmse,
            "ratio": f6.ratio,
            # Per joint, in the joint's units, beside the VCS's own per-joint fidelity.
            "image_rmse_per_joint": [float(e) for e in f6.image_rmse_per_joint],
            "vcs_rmse_per_joint": [float(e) for e in f6.vcs_rmse_per_joint],
            "epochs": figure6_epochs,
            "image_learning_rate": f6.image_learning_rate,
            "vcs_learning_rate": f6.vcs_learning_rate,
            "image_batch_size": f6.image_batch_size,
            "vcs_batch_size": f6.vcs_batch_size,
        },
        "roadmap": {
            "nodes": int(len(truth_nodes)),
            "kept": int(roadmap.node_free[: len(truth_nodes)].sum()),
            "truly_free": int((~truth_nodes).sum()),
            "colliding_kept": int((roadmap.node_free[: len(truth_nodes)] & truth_nodes).sum()),
            # Nodes the planner added from new pictures while planning, and those in truth
            # colliding (must be 0).
            "added": int(roadmap.mask_roadmap.added.size),
            "added_colliding": int(
                sum(scene.collides(q) for q in roadmap.q[roadmap.mask_roadmap.added])
            ),
        },
        "trials": {
            "pairs": len(trials),
            "found": len(found),
            "success_rate": len(found) / len(trials),
            "collision_free_share": (
                float(np.mean([t["safe"] for t in found])) if found else float("nan")
            ),
            "failures": reasons,
            "failures_by_truth": {v: c for v, c in by_truth.items() if c},
        },
    }
    frames, executed_free = None, None
    if demo_path is not None and demo_pair is not None:
        frames = np.stack([observe(q) for q in demo_path.q])
        executed_free = _route_free(scene, demo_path.q)
        summary["plan"] = {
            "start_q": demo_pair[0],
            "goal_q": demo_pair[1],
            "located_start_q": demo_path.q[0],
            "located_goal_q": demo_path.q[-1],
            "via_points": len(demo_path.q),
            "nodes": len(demo_path.nodes),
            "length": demo_path.length,
            "observations": demo_path.observations,
            "detour": detour,
            "execution_collision_free": executed_free,
        }
        write_via_points(folder / "path.csv", demo_path.q, irep.joint_names)
        log(
            f"{name}: planned {len(demo_path.nodes)} nodes, {len(demo_path.q)} via-points, "
            f"{demo_path.observations} pictures; execution collision-free: {executed_free}"
        )
    else:
        summary["plan"] = None
        log(f"{name}: no start/goal pair separated by the obstacle could be planned")
    # summary.json first, since the page links to it; again once the page's time is known.
    write_summary(folder, summary)
    safe_count = sum(bool(t["safe"]) for t in found)
    run = DemoRun(
        name=name,
        paper=settings.paper,
        irep=irep,
        n_cameras=sightings.n_cameras,
        true_dof=true_dof,
        roadmap=roadmap,
        colliding=truth_nodes,
        trials=Trials(len(trials), safe_count, len(found) - safe_count, reasons),
        figure6=(f6, f6_figure, figure6_epochs),
        path=demo_path,
        frames=frames,
        start_q=demo_pair[0] if demo_pair is not None else None,
        goal_q=demo_pair[1] if demo_pair is not None else None,
        detour=detour if demo_path is not None else None,
        executed_free=executed_free,
        route_refusals=refused,
    )
    write_demo_report(folder, run)
    lap("report")
    summary["seconds"] = seconds
    summary["seconds_total"] = round(sum(seconds.values()), 2)
    write_summary(folder, summary)
    rate, safe = summary["trials"]["success_rate"], summary["trials"]["collision_free_share"]
    log(
        f"{name}: {len(found)}/{len(trials)} random pairs planned ({100 * rate:.0f}%), "
        f"{100 * safe:.0f}% collision-free; figure 6: {f6.ratio:.1f}x lower error from v; "
        f"{summary['seconds_total']:.0f} s; report {folder / 'index.html'}"
    )
    return summary
