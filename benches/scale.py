"""The pipeline at scale: sightings on disk, approximate k-NN, Landmark Isomap, the roadmap.

    python benches/scale.py [--sizes 16000 50000 200000] [--landmarks 1000] [--pairs 100]

For each N, in a fresh process, on the 3-link arm (64x64 RGB, k = 10):

1. babble N sightings chunk by chunk into a memory-mapped :class:`vcs.io.store.SightingStore`
   with their packed silhouettes (the images never sit in memory at once);
2. the approximate k-NN graph straight from the memmap
   (:func:`vcs.space.approx_knn.approximate_knn_graph`), its recall against exact k-NN on a random
   sample of rows (exact neighbours by brute force over the memmap in chunks);
3. Landmark Isomap on that graph (max-min landmarks), the residual variance on a sample of
   pairs with its standard error; where exact Isomap fits (N = 16000) its residual variance
   beside it;
4. the Visual Roadmap on the packed node masks, with the box of the arm3 demo, and ``--pairs``
   random truly free start/goal pairs planned lazily, every returned route judged by
   ``scene.collides``.

Time and peak resident memory (sampled every 50 ms, memmapped pages included) of each stage;
the target is N = 200000 end to end in under 30 minutes and 8 GiB. Writes
``bench-results/scale.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

K = 10


class PeakMemory:
    """Largest resident set size seen, sampled on a thread (memmapped pages count too)."""

    def __init__(self) -> None:
        self.proc = psutil.Process()
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            self.peak = max(self.peak, self.proc.memory_info().rss)

    def reset(self) -> None:
        self.peak = self.proc.memory_info().rss

    def stop(self) -> int:
        self._stop.set()
        self._thread.join()
        return self.peak


def exact_neighbours(images: np.ndarray, rows: np.ndarray, k: int, chunk: int = 8192):
    """Brute-force k nearest of ``images[rows]`` among all images (self excluded), reading
    the memmap in chunks; float64 differences, so ties aside the reference is exact."""
    from vcs import _core

    n = len(images)
    queries = images[rows].reshape(len(rows), -1).astype(np.float32)
    best_d = np.full((len(rows), k + 1), np.inf)
    best_i = np.zeros((len(rows), k + 1), dtype=np.int64)
    for s in range(0, n, chunk):
        data = np.ascontiguousarray(images[s : s + chunk].reshape(-1, queries.shape[1]))
        idx, dist = _core.knn_query(queries, data.astype(np.float32), min(k + 1, len(data)))
        cand_d = np.hstack([best_d, dist])
        cand_i = np.hstack([best_i, idx + s])
        order = np.argsort(cand_d, axis=1, kind="stable")[:, : k + 1]
        best_d = np.take_along_axis(cand_d, order, axis=1)
        best_i = np.take_along_axis(cand_i, order, axis=1)
    out = np.empty((len(rows), k), dtype=np.int64)
    for r, row in enumerate(rows):
        keep = best_i[r][best_i[r] != row]
        out[r] = keep[:k]
    return out


def run_one(n: int, n_landmarks: int, n_pairs: int, folder: Path) -> dict:
    import torch

    from vcs.plan.roadmap import MaskRoadmap
    from vcs.plan.senses import CameraSenses
    from vcs.sense.segmentation import BackgroundSubtractor, segment_obstacle
    from vcs.space.approx_knn import approximate_knn_graph, knn_recall
    from vcs.space.landmark import LandmarkIsomap
    from vcs.world import demo_scene
    from vcs.world.sampling import sample_to_store

    torch.set_num_threads(1)
    peak = PeakMemory()
    out: dict = {"n": n, "landmarks": n_landmarks, "stages": {}}

    def stage(name: str, t0: float) -> None:
        out["stages"][name] = {
            "seconds": round(time.perf_counter() - t0, 1),
            "peak_gib": round(peak.peak / 2**30, 2),
        }
        print(f"  N={n} {name}: {out['stages'][name]}", file=sys.stderr, flush=True)
        peak.reset()

    empty, scene = demo_scene("arm3", obstacles=False), demo_scene("arm3")
    t_all = time.perf_counter()

    t0 = time.perf_counter()
    store = sample_to_store(empty, n, folder, seed=0, masks=True, progress=False)
    stage("sighting (to disk)", t0)

    t0 = time.perf_counter()
    knn = approximate_knn_graph(store.images, K, random_state=0)
    stage("approximate k-NN graph", t0)
    rng = np.random.default_rng(0)
    rows = np.sort(rng.choice(n, size=min(300, n), replace=False))
    t0 = time.perf_counter()
    exact = exact_neighbours(store.images, rows, K)
    out["recall"] = round(knn_recall(knn.indices[rows], exact), 5)
    out["recall_rows"] = len(rows)
    stage("exact k-NN of sampled rows (recall reference)", t0)

    t0 = time.perf_counter()
    lm = LandmarkIsomap(n_neighbors=K, n_components=3, n_landmarks=n_landmarks).fit_graph(knn.graph)
    out["residual_variance"] = np.round(lm.residual_variance_, 5).tolist()
    out["residual_variance_std"] = np.round(lm.residual_variance_std_, 5).tolist()
    stage("landmark Isomap", t0)

    if n <= 16000:
        from vcs.space.isomap import Isomap

        t0 = time.perf_counter()
        iso = Isomap(n_neighbors=K, n_components=3).fit(np.asarray(store.images))
        out["exact_residual_variance"] = np.round(iso.residual_variance_, 5).tolist()
        out["exact_recall_of_graph"] = round(knn_recall(knn.indices, iso.knn_indices_), 5)
        del iso
        stage("exact Isomap (reference)", t0)

    t0 = time.perf_counter()
    background = BackgroundSubtractor(threshold=40.0, min_area=4).fit(empty.background())
    obstacle_picture = scene.observe(None, "obstacles")
    with_obstacle = BackgroundSubtractor(threshold=40.0, min_area=4).fit(obstacle_picture)
    assert store.masks is not None
    mask_shape = empty.image_shape[:2]
    roadmap = MaskRoadmap(
        store.q,
        store.masks,
        knn.graph,
        senses=CameraSenses(
            lambda q: scene.observe(q, "both"),
            lambda images: np.stack([with_obstacle.transform(i) for i in images]),
            mask_shape=mask_shape,
        ),
        mask_shape=mask_shape,
    )
    roadmap.add_obstacle(segment_obstacle(obstacle_picture, background))
    stage("roadmap (node tests)", t0)

    t0 = time.perf_counter()
    found = safe = 0
    observations = 0
    plan_seconds = []
    for _ in range(n_pairs):
        a, b = scene.free_poses(rng, 2)
        t = time.perf_counter()
        try:
            path = roadmap.plan(a, b)
        except Exception as e:  # noqa: BLE001 - PlanningError counted; anything else raises
            if type(e).__name__ != "PlanningError":
                raise
            continue
        plan_seconds.append(time.perf_counter() - t)
        found += 1
        observations += path.observations
        mids = 0.5 * (path.q[1:] + path.q[:-1])
        safe += not any(scene.collides(q) for q in np.vstack([path.q, mids]))
    out["planning"] = {
        "pairs": n_pairs,
        "found": found,
        "collision_free": safe,
        "observations": observations,
        "median_plan_seconds": round(float(np.median(plan_seconds)), 3) if plan_seconds else None,
    }
    stage("planning", t0)
    out["seconds_total"] = round(time.perf_counter() - t_all, 1)
    out["peak_gib_overall"] = round(max(s["peak_gib"] for s in out["stages"].values()), 2)
    peak.stop()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16000, 50000, 200000])
    parser.add_argument("--landmarks", type=int, default=1000)
    parser.add_argument("--pairs", type=int, default=100)
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--folder", help="where the stores go (default a temporary folder)")
    parser.add_argument("--out", type=Path, default=Path("bench-results"))
    args = parser.parse_args()
    if args.one:
        folder = Path(args.folder)
        print(json.dumps(run_one(args.one, args.landmarks, args.pairs, folder)))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for n in args.sizes:
        folder = Path(tempfile.mkdtemp(prefix=f"vcs-scale-{n}-", dir=args.folder))
        try:
            proc = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--one",
                    str(n),
                    "--landmarks",
                    str(args.landmarks),
                    "--pairs",
                    str(args.pairs),
                    "--folder",
                    str(folder / "store"),
                ],
                stdout=subprocess.PIPE,
                text=True,
                check=True,
                env=os.environ,
            )
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        results.append(result)
        p = result["planning"]
        print(
            f"N={n}: {result['seconds_total']:.0f} s, peak {result['peak_gib_overall']} GiB, "
            f"recall {result['recall']}, RV {result['residual_variance']} "
            f"(+-{result['residual_variance_std']}), exact RV "
            f"{result.get('exact_residual_variance')}, planned {p['found']}/{p['pairs']}, "
            f"collision-free {p['collision_free']}/{p['found']}",
            flush=True,
        )
    (args.out / "scale.json").write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out / 'scale.json'}")


if __name__ == "__main__":
    main()
