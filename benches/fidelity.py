"""Per joint, how precisely pictures locate the robot: the built-in robots and robots vcs was
not tuned on, with the paper's VCS (image-distance graph, leading Isomap coordinates), the
"image tangents" VCS (graph of command neighbours with image lengths, non-harmonic
coordinates, smoothed along the pictures' own tangent planes), both with every joint's
commands taken as plain numbers, and today's (smoothed along the planes the commands explain,
with the picture model where discover keeps one, and the joints that turn full circles found
and compared on their circle).

Usage: ``PYTHONPATH=python:tests python benches/fidelity.py [--n 3000] [--quick]``

Tables (errors are RMS as % of each joint's sighted range, on held-out pictures):

1. robot x joint: the visual query's ``q`` (``f^-1`` of the located ``v``), the query's
   ``q_local`` (the neighbours' commands under the reconstruction weights), the inverse map on
   its validation split, and ``joint_fidelity``'s verdict; for each VCS.
2. the DOF at 64, 96 and 128 px, antialiased (the world's 4x supersampling) and point-sampled
   (1x), and with 2 and 5 grey levels of sensor noise: ``vcs.estimate_dof`` from the images
   alone, then ``vcs.discover``'s, which the commands bound.
3. where plans start: pictures of free poses of the 3-link arm beside its box, located by
   ``PictureRoadmap.locate`` (the obstacle painted out), the share it trusts and its error.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import synthetic_robots as sr

import vcs
from vcs._joints import JointPeriods
from vcs.irep.fidelity import joint_fidelity
from vcs.plan.pictures import PictureRoadmap
from vcs.space.dimension import estimate_dof
from vcs.world import demo_scene, sample

PAPER = dict(neighbourhoods="images", axes="leading", periods=None)
#: The defaults before the commands' tangent planes and the picture model.
IMAGE_TANGENTS = dict(tangents="images", smoothing=100.0, picture_model="never", periods=None)
TODAY: dict = {}
VCSES = (("paper", PAPER), ("image tangents", IMAGE_TANGENTS), ("today", TODAY))


def _uint8(images: np.ndarray) -> np.ndarray:
    return np.round(np.clip(images, 0, 1) * 255).astype(np.uint8)


def robots(n: int, quick: bool):
    """``(name, train images, train q, test images, test q, turns)`` for each robot;
    ``turns`` says which joints truly turn full circles (errors there are measured the
    shorter way round, whatever the VCS assumed)."""
    n_test = 300
    for name in ("arm2", "arm3", "scara") if not quick else ("arm3",):
        scene = demo_scene(name, obstacles=False)
        train, test = (
            sample(scene, n, seed=0, progress=False),
            sample(scene, n_test, 1, progress=False),
        )
        yield name, train.images, train.q, test.images, test.q, JointPeriods.none(train.q.shape[1])
    if quick:
        return
    variants = {
        # link lengths, widths, colours, resolution and renderer vcs was not tuned on
        "arm3 own lengths 80px": dict(n_links=3, res=80, lengths=[0.2, 0.14, 0.08],
                                      widths=[0.05, 0.04, 0.03], joint_range=120),
        "arm3 small wrist 64px": dict(n_links=3, res=64, lengths=[0.22, 0.18, 0.05],
                                      widths=0.04, joint_range=135,
                                      colours=[(0.9, 0.9, 0.1), (0.1, 0.8, 0.8), (0.5, 0.1, 0.5)]),
        "arm2 thin 48px": dict(n_links=2, res=48, lengths=[0.3, 0.15], widths=0.03,
                               joint_range=170),
        "arm4 64px": dict(n_links=4, res=64, lengths=[0.16, 0.12, 0.1, 0.06], widths=0.045,
                          joint_range=110),
    }  # fmt: skip
    for name, kw in variants.items():
        kw = dict(kw)
        n_links, res = kw.pop("n_links"), kw.pop("res")
        imgs, q = sr.planar_arm(n + n_test, n_links, res, seed=11, **kw)
        imgs = _uint8(imgs)
        yield name, imgs[:n], q[:n], imgs[n:], q[n:], JointPeriods.none(n_links)
    imgs, q = sr.telescoping_arm(n + n_test, 64, seed=13)
    imgs = _uint8(imgs)
    yield "telescoping 2-DOF 64px", imgs[:n], q[:n], imgs[n:], q[n:], JointPeriods.none(2)
    imgs, q = sr.rigid_body(n + n_test, 64, seed=12)
    imgs = _uint8(imgs)
    # It spins without stops: +-180 degrees is one pose.
    turns = JointPeriods.of([0.0, 0.0, 2 * np.pi], q)
    yield "rigid body 3 DOF, spinning", imgs[:n], q[:n], imgs[n:], q[n:], turns


def rms_share(pred: np.ndarray, truth: np.ndarray, span: np.ndarray, periods=None) -> np.ndarray:
    """RMS error as % of each joint's range; a joint that turns full circles (``periods``,
    :class:`vcs._joints.JointPeriods`) is compared the shorter way round."""
    miss = pred - truth if periods is None else periods.difference(pred, truth)
    return 100 * np.sqrt(np.mean(miss**2, axis=0)) / span


def fidelity_table(n: int, quick: bool) -> None:
    print("\n## Per joint, held-out pictures (RMS, % of range)\n")
    print(
        "| robot | joint | VCS | query q | q_local | f^-1 (validation) | fidelity says "
        "| discover s |"
    )
    print("|---|---|---|---:|---:|---:|---|---:|")
    for name, imgs, q, test_imgs, test_q, turns in robots(n, quick):
        span = q.max(0) - q.min(0)
        for label, overrides in VCSES:
            t = time.perf_counter()
            irep = vcs.discover(imgs, q, progress=False, **overrides)
            took = time.perf_counter() - t
            batch = irep.query_many(test_imgs)
            report = irep.fidelity if irep.fidelity is not None else joint_fidelity(irep)
            query = rms_share(batch.q, test_q, span, turns)
            local = rms_share(batch.q_local, test_q, span, turns)
            inverse = 100 * irep.inverse_map.validation_rmse_ / span
            for j, jf in enumerate(report.joints):
                verdict = "resolved" if jf.resolved else "NOT resolved"
                print(
                    f"| {name} (DOF {irep.dof}) | {j + 1} | {label} | {query[j]:.2f} | "
                    f"{local[j]:.2f} | {inverse[j]:.2f} | {verdict} | {took:.0f} |",
                    flush=True,
                )


def _dofs(sightings) -> tuple[int, int]:
    """The DOF from the images alone and discover's (which the commands bound; the table
    shows both, so discover's warning when they differ is not printed as well)."""
    alone = estimate_dof(sightings.images).dof
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", vcs.DofWarning)
        irep = vcs.discover(
            sightings.images, sightings.q, progress=False, max_epochs=1, picture_model="never"
        )
    return alone, irep.dof


def dof_table(n: int, quick: bool) -> None:
    print("\n## DOF by resolution, renderer and noise (vcs.estimate_dof / vcs.discover)\n")
    print(
        "| robot | true | "
        + " | ".join(
            f"{r} px {'aa' if ss > 1 else 'aliased'}" for r in (64, 96, 128) for ss in (4, 1)
        )
        + " | noise 2 | noise 5 |"
    )
    print("|---|---:|" + "---:|" * 8)
    for name, true in (("arm2", 2), ("arm3", 3)) if not quick else (("arm3", 3),):
        row = []
        for res in (64, 96, 128):
            for ss in (4, 1):
                scene = demo_scene(name, obstacles=False, resolution=(res, res), supersample=ss)
                row.append(_dofs(sample(scene, n, 0, progress=False)))
        for noise in (2.0, 5.0):
            scene = demo_scene(name, obstacles=False, noise_std=noise)
            row.append(_dofs(sample(scene, n, 0, progress=False)))
        marks = " | ".join(f"{a}/{b}{'' if a == b == true else ' !!'}" for a, b in row)
        print(f"| {name} | {true} | {marks} |", flush=True)


def location_table(n: int) -> None:
    print("\n## Where plans start: pictures of free poses of the 3-link arm beside its box\n")
    scene = demo_scene("arm3")
    empty = demo_scene("arm3", obstacles=False)
    for label, overrides in VCSES:
        sightings = sample(empty, n, seed=0, progress=False)
        irep = vcs.discover(sightings.images, sightings.q, progress=False, **overrides)
        roadmap = PictureRoadmap.offline(irep, scene.render(None, "obstacles"))
        poses = np.array(scene.free_poses(np.random.default_rng(5), 200))
        located = [roadmap.locate(scene.render(p, "both")) for p in poses]
        q_hat = np.array([lp.q for lp in located])
        span = sightings.q.max(0) - sightings.q.min(0)
        trusted = np.array(
            [
                lp.known and bool(np.all(lp.spread <= roadmap.senses.locate_tolerance * span))
                for lp in located
            ]
        )
        all_err = rms_share(q_hat, poses, span)
        ok_err = (
            rms_share(q_hat[trusted], poses[trusted], span) if trusted.any() else np.full(3, np.nan)
        )
        print(
            f"{label}: {len(poses)} pictures, all located {np.round(all_err, 2)} %; "
            f"{trusted.sum()} trusted, located {np.round(ok_err, 2)} %",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=3000, help="sightings per robot")
    ap.add_argument("--quick", action="store_true", help="the 3-link arm only")
    args = ap.parse_args()
    t = time.perf_counter()
    fidelity_table(args.n, args.quick)
    dof_table(min(args.n, 2000), args.quick)
    location_table(args.n)
    print(f"\n{time.perf_counter() - t:.0f} s in all")


if __name__ == "__main__":
    main()
