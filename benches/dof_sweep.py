"""Sweep of vcs.estimate_dof over test robots and variants: one table, one run.

Usage: ``PYTHONPATH=python:tests python benches/dof_sweep.py [--n 2000] [--res 64] [--quick]``

Columns: robot variant, true DOF, each estimator (calibrated), the final dof, confidence,
the measured pixel noise (grey levels) and the neighbour rank n1 the estimators were read at,
residual variance for d = 1..6, seconds. Rows marked ``!!`` are wrong. The numpy renderers of
``tests/synthetic_robots.py`` always run; the robots of ``vcs.world`` run when that module
imports. Rows ``noise s`` add i.i.d. Gaussian sensor noise of ``s`` grey levels (the world's
``noise_std``; ``synthetic_robots.sensor_noise`` for the numpy renderers).
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import numpy as np
import synthetic_robots as sr

from vcs.space.dimension import estimate_dof

Case = tuple[str, int, Callable[[], np.ndarray]]


def synthetic_cases(n: int, res: int) -> list[Case]:
    def imgs(f, *a, **kw):
        return lambda: f(*a, **kw)[0]

    other = [(0.9, 0.9, 0.1), (0.1, 0.8, 0.8), (0.5, 0.1, 0.5)]
    return [
        ("disk", 2, imgs(sr.disk_robot, n, res)),
        ("arm2 +-135", 2, imgs(sr.planar_arm, n, 2, res)),
        ("trajectory (1 DOF)", 1, imgs(sr.trajectory_arm, n, res)),
        ("arm3", 3, imgs(sr.planar_arm, n, 3, res)),
        ("body, full rotation", 3, imgs(sr.rigid_body, n, res)),
        ("body, rotation +-20", 3, imgs(sr.rigid_body, n, res, rotation_range=20)),
        ("scara", 4, imgs(sr.scara, n, res)),
        # variants the rule was not tuned on
        ("arm2 thin long +-170 48px", 2, imgs(sr.planar_arm, n, 2, 48, lengths=[0.3, 0.15],
                                            widths=0.03, joint_range=170, seed=3)),
        ("arm3 tapered +-90 96px", 3, imgs(sr.planar_arm, n, 3, 96, lengths=[0.2, 0.15, 0.1],
                                         widths=[0.08, 0.05, 0.03], joint_range=90,
                                         colours=other, seed=4)),
        ("arm4", 4, imgs(sr.planar_arm, n, 4, res, seed=7)),
        ("scara small tool uint8 48px", 4,
         lambda: np.round(sr.scara(n, 48, tool_size=0.1, seed=6)[0] * 255).astype(np.uint8)),
        ("body small, rotation +-10 48px (hard)", 3,
         imgs(sr.rigid_body, n, 48, rotation_range=10, size=0.15, seed=5)),
    ]  # fmt: skip


def noisy_synthetic_cases(n: int, res: int, noises=(2.0, 5.0)) -> list[Case]:
    """The 3- and 4-DOF numpy renderers through a camera with sensor noise."""
    base = [
        ("body, full rotation", 3, lambda: sr.rigid_body(n, res)[0]),
        ("body, rotation +-20", 3, lambda: sr.rigid_body(n, res, rotation_range=20)[0]),
        ("arm3", 3, lambda: sr.planar_arm(n, 3, res)[0]),
        ("scara", 4, lambda: sr.scara(n, res)[0]),
    ]
    return [
        (
            f"{name} {res}px noise {s:g}",
            true,
            lambda make=make, s=s: sr.sensor_noise(make(), s, seed=5),
        )
        for s in noises
        for name, true, make in base
    ]


def world_variant_cases(n: int) -> list[Case]:
    """SCARA and carrier variants of ``vcs.world`` that no default was tuned on."""
    try:
        from vcs import world
    except ImportError:
        return []

    def babble(scene, count: int = n) -> Callable[[], np.ndarray]:
        return lambda: np.asarray(world.sample(scene, count, seed=7, progress=False).images)

    scara = world.Scara
    return [
        ("world scara 48px links .5/.5 tool .5", 4,
         babble(world.Scene(scara(link_lengths=(0.5, 0.5), tool_length=0.5),
                            resolution=(48, 48)))),
        ("world scara travel .4, wide limits", 4,
         babble(world.Scene(scara(travel=0.4, limit_deg=(150, 120, 150))))),
        ("world scara camera at 3 m", 4,
         babble(world.Scene(scara(), cameras=[scara().ceiling_camera(height=3.0)]))),
        ("world carrier 48px", 2,
         babble(world.demo_scene("carrier", obstacles=False, resolution=(48, 48)))),
        ("world carrier 48px noise 5", 2,
         babble(world.demo_scene("carrier", obstacles=False, noise_std=5.0,
                                 resolution=(48, 48)))),
        ("world scara 48px links .5/.5 noise 5", 4,
         babble(world.Scene(scara(link_lengths=(0.5, 0.5), tool_length=0.5),
                            resolution=(48, 48), noise_std=5.0))),
        # one joint filmed densely: neighbours far closer than the noise
        ("world trajectory x2 sightings noise 1", 1,
         babble(world.demo_scene("trajectory", obstacles=False, noise_std=1.0), 2 * n)),
        ("world trajectory x2 sightings noise 2", 1,
         babble(world.demo_scene("trajectory", obstacles=False, noise_std=2.0), 2 * n)),
    ]  # fmt: skip


def world_cases(n: int, res: int, noise_std: float = 0.0) -> list[Case]:
    """The project's simulated robots (``vcs.world.demo_scene`` without obstacles, babbled
    with ``vcs.world.sample``), when ``vcs.world`` imports; ``noise_std`` grey levels of
    sensor noise."""
    try:
        from vcs import world
    except ImportError:
        return []
    cases: list[Case] = []
    suffix = f" noise {noise_std:g}" if noise_std else ""
    for name in ("disk", "arm2", "arm3", "trajectory", "scara", "carrier"):
        try:
            scene = world.demo_scene(
                name, obstacles=False, resolution=(res, res), noise_std=noise_std
            )
        except Exception as exc:  # a demo that is not constructible yet
            print(f"# skip world {name}: {type(exc).__name__}: {exc}")
            continue

        def sightings(scene=scene) -> np.ndarray:
            return np.asarray(world.sample(scene, n, seed=0, progress=False).images)

        # the carrier's 4 joints move on a 2-D set (closed chain, level box): manifold_dim
        robot = scene.robot
        true = int(getattr(robot, "manifold_dim", robot.n_dof))
        cases.append((f"world {name}{suffix}", true, sightings))
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="sightings per robot")
    ap.add_argument("--res", type=int, default=64, help="image side of the default variants")
    ap.add_argument("--quick", action="store_true", help="n=1200, res=32")
    ap.add_argument("--no-noise", action="store_true", help="skip the sensor-noise rows")
    args = ap.parse_args()
    n, res = (1200, 32) if args.quick else (args.n, args.res)

    head = f"{'robot':40s} {'true':>4s} {'twonn':>6s} {'mle':>6s} {'lpca':>6s} {'rv':>3s}"
    head += f" {'dof':>4s} {'conf':>5s} {'noise':>5s} {'n1':>3s}"
    head += f"  residual variance d=1..6{'':14s} {'time':>6s}"
    print(f"# N={n}, default resolution {res}x{res}")
    print(head)
    wrong = 0
    cases = synthetic_cases(n, res) + world_cases(n, res) + world_variant_cases(n)
    if not args.no_noise:
        cases += noisy_synthetic_cases(n, 32)
        cases += world_cases(n, res, noise_std=2.0) + world_cases(n, res, noise_std=5.0)
    for name, true, make in cases:
        try:
            x = make()
        except Exception as exc:
            print(f"# skip {name}: {type(exc).__name__}: {exc}")
            continue
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = estimate_dof(x)
        dt = time.perf_counter() - t0
        e = est.estimates
        rv = " ".join(f"{v:.3f}" for v in est.residual_variance)
        bad = true >= 0 and est.dof != true
        wrong += bad
        print(
            f"{name:40s} {true:4d} {e['twonn']:6.2f} {e['mle']:6.2f} {e['local_pca']:6.2f}"
            f" {e['residual_variance']:3.0f} {est.dof:4d} {est.confidence:5.2f}"
            f" {est.noise_std:5.2f} {est.scale:3d}  {rv}"
            f" {dt:6.1f}{'  !!' if bad else ''}"
        )
    print(f"# wrong: {wrong}")


if __name__ == "__main__":
    main()
