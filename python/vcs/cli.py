"""The ``vcs`` command line (also ``python -m vcs``).

    vcs dof [--robot arm2] [--n 2000] [--out vcs-report]

babbles the built-in robot, estimates its degrees of freedom from the pictures alone
(paper, algorithm 1, steps 1-3), and writes the scree plot and the VCS scatter.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from vcs.errors import VcsError

__all__ = ["main"]


def _dof(args: argparse.Namespace) -> int:
    from vcs.dimension import estimate_dof
    from vcs.manifold import Isomap
    from vcs.plots import scree_plot, vcs_scatter
    from vcs.world import demo_scene, sample

    out = Path(args.out)
    scene = demo_scene(args.robot, obstacles=False)
    t0 = time.perf_counter()
    sightings = sample(scene, args.n, seed=args.seed, progress=not args.quiet)
    t_sample = time.perf_counter() - t0
    estimate = estimate_dof(sightings.images, max_dim=args.max_dim)
    t_dof = time.perf_counter() - t0 - t_sample
    iso = Isomap(n_neighbors=10, n_components=max(2, estimate.dof)).fit(sightings.images)
    scree = scree_plot(
        estimate.residual_variance,
        estimate.dof,
        out / "scree.png",
        title=f"{args.robot}: residual variance",
    )
    scatter = vcs_scatter(
        iso.embedding_, sightings.q[:, 0], out / "vcs.png", label=sightings.joint_names[0]
    )
    summary = {
        "robot": args.robot,
        "n_sightings": args.n,
        "joints": len(sightings.joint_names),
        "estimated_dof": estimate.dof,
        "confidence": round(estimate.confidence, 3),
        "estimates": {k: round(v, 3) for k, v in estimate.estimates.items()},
        "residual_variance": np.round(estimate.residual_variance, 5).tolist(),
        "seconds": {"sighting": round(t_sample, 2), "dof": round(t_dof, 2)},
        "figures": [str(scree), str(scatter)],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    rv = " ".join(f"{v:.4f}" for v in estimate.residual_variance)
    print(
        f"{args.robot}: {args.n} sightings in {t_sample:.1f} s; "
        f"estimated DOF = {estimate.dof} (confidence {estimate.confidence:.2f})"
    )
    print(f"residual variance d=1..{args.max_dim}: {rv}")
    print(f"evidence: {estimate.evidence}")
    print(f"figures: {scree}, {scatter}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from vcs.world import DEMOS

    parser = argparse.ArgumentParser(
        prog="vcs", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    dof = sub.add_parser("dof", help="estimate the degrees of freedom of a built-in robot")
    dof.add_argument("--robot", choices=DEMOS, default="arm2")
    dof.add_argument("--n", type=int, default=2000, help="number of sightings")
    dof.add_argument("--max-dim", type=int, default=6)
    dof.add_argument("--seed", type=int, default=0)
    dof.add_argument("--out", default="vcs-report", help="folder for the figures")
    dof.add_argument("--quiet", action="store_true", help="no progress bars")
    dof.set_defaults(run=_dof)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except VcsError as exc:
        print(f"vcs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
