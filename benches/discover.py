"""Where ``vcs.discover``'s time goes, beside its own Isomap fit and the pipeline a user would
otherwise write.

For each N (2-link arm sightings, 64 x 64, seed 0) three pipelines run on the same sightings,
each in a fresh process so that its peak memory is its own:

* ``isomap``: ``vcs.Isomap(n_neighbors=10, n_components=2).fit(images)`` alone;
* ``discover``: ``vcs.discover(images, q)`` with the default settings, each step timed
  (``IRepresentation.step_seconds``), and the held-out error of the inverse map;
* ``sklearn``: scikit-learn's ``Isomap`` on the same images, then two ``MLPRegressor`` maps
  (64, 64 tanh, early stopping) from q to v and back, the inverse map's error on a held-out
  fifth (skipped above ``--sklearn-max``: its dense geodesics grow as N^2 log N in Python).

Prints one table and writes ``bench-results/discover.json``. Run::

    PYTHONPATH=python python benches/discover.py --n 1000 4000 16000

On a CUDA machine the maps train on the GPU, as they do by default; ``--device cpu`` gives
the CPU's times on the same machine beside them.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _load(path: str) -> tuple[np.ndarray, np.ndarray]:
    with np.load(path) as f:
        return f["images"], f["q"]


def run_isomap(path: str) -> dict:
    import vcs

    images, _ = _load(path)
    t = time.perf_counter()
    vcs.Isomap(n_neighbors=10, n_components=2).fit(images)
    return {"seconds": time.perf_counter() - t, "peak_mb": _peak_mb()}


def run_discover(path: str, device: str | None = None) -> dict:
    import vcs

    images, q = _load(path)
    t = time.perf_counter()
    discover = vcs.discover  # imports torch and the maps: once per process, not per call
    imported = time.perf_counter() - t
    t = time.perf_counter()
    irep = discover(images, q, progress=False, device=device)
    seconds = time.perf_counter() - t
    return {
        "seconds": seconds,
        "import_seconds": imported,
        "steps": irep.step_seconds,
        "dof": irep.dof,
        "inverse_rmse": irep.inverse_map.validation_rmse_.tolist(),
        "epochs": [irep.forward_map.n_epochs_, irep.inverse_map.n_epochs_],
        "device": irep.forward_map.device_,
        "peak_mb": _peak_mb(),
    }


def run_sklearn(path: str) -> dict:
    from sklearn.manifold import Isomap
    from sklearn.neural_network import MLPRegressor

    images, q = _load(path)
    t = time.perf_counter()
    x = images.reshape(len(images), -1).astype(np.float32)
    v = Isomap(n_neighbors=10, n_components=2).fit_transform(x)
    t_iso = time.perf_counter() - t
    order = np.random.default_rng(0).permutation(len(q))
    test, train = order[: len(q) // 5], order[len(q) // 5 :]

    def mlp() -> MLPRegressor:
        return MLPRegressor(
            hidden_layer_sizes=(64, 64),
            activation="tanh",
            early_stopping=True,
            max_iter=600,
            random_state=0,
        )

    def scaled(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mean, scale = a[train].mean(axis=0), a[train].std(axis=0)
        return (a - mean) / scale, mean, scale

    qs, qm, qsd = scaled(q)
    vs, _, _ = scaled(v)
    mlp().fit(qs[train], vs[train])
    inverse = mlp().fit(vs[train], qs[train])
    err = inverse.predict(vs[test]) * qsd + qm - q[test]
    return {
        "seconds": time.perf_counter() - t,
        "isomap_seconds": t_iso,
        "inverse_rmse": np.sqrt(np.mean(err**2, axis=0)).tolist(),
        "peak_mb": _peak_mb(),
    }


def _in_child(fn, *args) -> dict:
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
        return pool.submit(fn, *args).result()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[1000, 4000])
    parser.add_argument("--robot", default="arm2")
    parser.add_argument("--sklearn-max", type=int, default=4000)
    parser.add_argument("--out", type=Path, default=Path("bench-results"))
    parser.add_argument(
        "--device", default=None, help="where discover trains its maps (default: CUDA if present)"
    )
    args = parser.parse_args()

    from vcs.world import demo_scene, sample

    results = []
    header = (
        f"{'N':>6} {'isomap s':>8} {'discover s':>10} {'ratio':>6} {'maps s':>7} "
        f"{'sklearn s':>9} {'f^-1 rms (rad)':>18} {'sklearn f^-1 rms':>18} {'peak MB':>16}"
    )
    print(header)
    for n in args.n:
        s = sample(demo_scene(args.robot, obstacles=False), n, seed=0, progress=False)
        with tempfile.TemporaryDirectory() as tmp:
            path = str(Path(tmp) / "sightings.npz")
            np.savez(path, images=s.images, q=s.q)
            iso = _in_child(run_isomap, path)
            disc = _in_child(run_discover, path, args.device)
            skl = _in_child(run_sklearn, path) if n <= args.sklearn_max else None
        row = {"n": n, "robot": args.robot, "isomap": iso, "discover": disc, "sklearn": skl}
        row["ratio_discover_isomap"] = disc["seconds"] / iso["seconds"]
        results.append(row)
        rms = "/".join(f"{e:.4f}" for e in disc["inverse_rmse"])
        skl_rms = "/".join(f"{e:.4f}" for e in skl["inverse_rmse"]) if skl else "-"
        peaks = f"{iso['peak_mb']:.0f}/{disc['peak_mb']:.0f}/" + (
            f"{skl['peak_mb']:.0f}" if skl else "-"
        )
        print(
            f"{n:>6} {iso['seconds']:>8.2f} {disc['seconds']:>10.2f} "
            f"{row['ratio_discover_isomap']:>6.1f} {disc['steps']['maps']:>7.2f} "
            f"{(skl['seconds'] if skl else float('nan')):>9.1f} {rms:>18} {skl_rms:>18} "
            f"{peaks:>16}",
            flush=True,
        )
        steps = ", ".join(f"{k} {v:.2f}" for k, v in disc["steps"].items())
        print(f"       discover steps (s) on {disc['device']}: {steps}", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "discover.json").write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out / 'discover.json'}")


if __name__ == "__main__":
    main()
