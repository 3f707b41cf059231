"""Figure 6 of the paper: an MLP learning q from the images versus from the VCS coordinates v.

    python benches/figure6.py [--n 2000] [--epochs 200] [--learning-rates 3e-4 3e-2 ...]
                              [--batch-sizes 32 128 ...] [--supersample 16]
                              [--smoothing 100] [--image-input-scale shared]
                              [--out bench-results/figure6.png]

For the disk robot and the 2-link arm: babble ``n`` sightings, discover the VCS (``v`` at the
estimated DOF; the embedding never sees q), then train two MLPs of the same hidden sizes for
the same number of epochs with the same seed, one on the raw pixels and one on ``v``, and
report their held-out RMS error in q units (metres for the disk, radians for the arm). The
issue's target: the error from ``v`` at least 10x lower (the paper reports two orders of
magnitude). Writes the convergence curves as a PNG.

Each learner keeps the pair of step size (``--learning-rates``) and batch size
(``--batch-sizes``) with its lowest validation error (default: :func:`vcs.maps.figure6.figure6`'s,
one step that suits pixels and one that suits v, each at batch 32 and 128).
The pixels share one input scale; ``--image-input-scale per_input`` scales each pixel by its
own spread instead, which handicaps the learner on images (see :mod:`vcs.maps.figure6`).
``local fit from v`` is the learner-free yardstick (:func:`vcs.maps.figure6.local_linear_rmse`):
how precisely v determines q.

``--smooth-stand-in`` adds the learner's own limit on the VCS's shape: v is replaced by a
degree-9 polynomial of q fitted to it (its shape without its jitter), and the learner on v
is trained again on that, at its chosen step and batch size. If it does no better there than
on v, what holds it back is how v is warped against q, not the noise of v.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from sklearn.preprocessing import PolynomialFeatures

from vcs.irep import DiscoverSettings, discover
from vcs.maps.figure6 import Figure6Result, figure6, plot_figure6
from vcs.maps.sensorimotor import SensorimotorMap
from vcs.world import demo_scene, sample

UNITS = {"disk": "m", "arm2": "rad"}


def smooth_stand_in_rmse(
    q: np.ndarray, v: np.ndarray, result: Figure6Result, degree: int = 9
) -> float:
    """Test RMS error of the learner on v retrained on a degree-``degree`` polynomial of q
    fitted to v, held out on the same sightings as ``result``."""
    lo, hi = q.min(axis=0), q.max(axis=0)
    # monomials of q scaled to [-1, 1], solved by SVD: well enough conditioned at degree 9
    features = PolynomialFeatures(degree).fit_transform(2 * (q - lo) / (hi - lo) - 1)
    stand_in = features @ np.linalg.lstsq(features, v, rcond=None)[0]
    train, test = result.train_index, result.test_index
    learner = SensorimotorMap(
        hidden=result.hidden,
        max_epochs=len(result.vcs_curve),
        patience=None,
        learning_rate=result.vcs_learning_rate,
        batch_size=result.vcs_batch_size,
        random_state=0,
    ).fit(stand_in[train], q[train], eval_set=(stand_in[test], q[test]))
    return float(np.sqrt(np.mean((learner.predict(stand_in[test]) - q[test]) ** 2)))


def chosen(step: float, batch: int) -> str:
    return f"{step:g}/{batch}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=2000, help="sightings per robot")
    parser.add_argument("--epochs", type=int, default=200)
    parser.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    parser.add_argument("--learning-rates", type=float, nargs="+", help="step sizes to choose from")
    parser.add_argument("--batch-sizes", type=int, nargs="+", help="batch sizes to choose from")
    parser.add_argument(
        "--smoothing",
        type=float,
        default=DiscoverSettings().smoothing,
        help="discover's tangent smoothing; 0 for none",
    )
    parser.add_argument(
        "--image-input-scale",
        choices=["shared", "per_input"],
        default="shared",
        help="input scaling of the learner on images",
    )
    parser.add_argument(
        "--supersample", type=int, help="the camera's antialiasing factor (default the scene's)"
    )
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", default="bench-results/figure6.png")
    parser.add_argument("--robots", nargs="+", default=["disk", "arm2"])
    parser.add_argument(
        "--smooth-stand-in",
        action="store_true",
        help="also train the learner on v's shape without its jitter (see above)",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    results = {}
    header = (
        f"{'robot':<6} {'n':>5} {'dof':>3} {'epochs':>6} {'unit':>4} "
        f"{'RMS from images':>15} {'RMS from v':>11} {'ratio':>7} "
        f"{'images %range':>13} {'v %range':>9} {'images step/batch':>18} {'v step/batch':>13} "
        f"{'local fit from v':>16}"
        + (f" {'MLP on smooth v':>15}" if args.smooth_stand_in else "")
        + f" {'seconds':>8}"
    )
    rows = []
    for name in args.robots:
        start = time.perf_counter()
        scene = demo_scene(
            name,
            obstacles=False,
            **({"supersample": args.supersample} if args.supersample else {}),
        )
        s = sample(scene, args.n, seed=0, progress=False)
        irep = discover(s.images, s.q, smoothing=args.smoothing, progress=False)
        r = figure6(
            s.images,
            s.q,
            irep.v,
            hidden=args.hidden,
            epochs=args.epochs,
            **({"learning_rates": args.learning_rates} if args.learning_rates else {}),
            **({"batch_sizes": args.batch_sizes} if args.batch_sizes else {}),
            image_input_scale=args.image_input_scale,
        )
        stand_in = f" {smooth_stand_in_rmse(s.q, irep.v, r):15.4g}" if args.smooth_stand_in else ""
        elapsed = time.perf_counter() - start
        span = scene.robot.joint_limits[:, 1] - scene.robot.joint_limits[:, 0]
        pct_img = 100 * (r.image_rmse_per_joint / span).max()
        pct_v = 100 * (r.vcs_rmse_per_joint / span).max()
        rows.append(
            f"{name:<6} {args.n:>5} {irep.dof:>3} {args.epochs:>6} {UNITS.get(name, ''):>4} "
            f"{r.image_rmse:15.4g} {r.vcs_rmse:11.4g} {r.ratio:7.1f} {pct_img:13.2f} "
            f"{pct_v:9.2f} {chosen(r.image_learning_rate, r.image_batch_size):>18} "
            f"{chosen(r.vcs_learning_rate, r.vcs_batch_size):>13} "
            f"{r.vcs_local_rmse:16.4g}{stand_in} {elapsed:8.1f}"
        )
        results[name] = r
    supersampling = args.supersample or "each scene's default"
    print(
        f"MLP hidden {args.hidden}, same epochs and seed for both; held-out test split 20%; "
        f"%range = worst joint's RMS as % of its range; VCS smoothing {args.smoothing:g}; "
        f"pixels scaled {args.image_input_scale}; camera supersampling {supersampling}; "
        f"torch threads {args.threads}"
    )
    print(header)
    print("\n".join(rows))
    ok = all(r.ratio >= 10 for r in results.values())
    print(f"target (v-based error >= 10x lower on every robot): {'met' if ok else 'MISSED'}")
    png = plot_figure6(results, args.out, units=UNITS)
    print(f"convergence curves: {png}")


if __name__ == "__main__":
    main()
