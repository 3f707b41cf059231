"""vcs against the tools a user would otherwise pick: scikit-learn's Isomap, scipy's Dijkstra,
faiss' exact k-NN, and the bare float32 Gram product that bounds exact k-NN on raw pixels.

Same data (64x64 RGB sightings of the built-in 2-link arm), same machine, one run each; every
measurement runs in a fresh subprocess so that its peak memory (ru_maxrss) is its own.

    python benches/compare_sklearn.py                 # N = 1000, 2000, 4000, 8000
    python benches/compare_sklearn.py --sizes 1000 4000 --sweep-max 4000
    python benches/compare_sklearn.py --sizes 16000 --tools vcs.Isomap   # peak memory
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CACHE = Path(os.environ.get("VCS_BENCH_CACHE", "/tmp/vcs-bench"))
K, M, SWEEP = 10, 2, 6


def sightings(n: int) -> np.ndarray:
    """(n, 12288) uint8 sightings of the 2-link arm, cached between subprocesses."""
    path = CACHE / f"arm2_{n}.npy"
    if not path.exists():
        from vcs.world import demo_scene, sample

        CACHE.mkdir(parents=True, exist_ok=True)
        images = sample(demo_scene("arm2", obstacles=False), n, seed=0, progress=False).images
        np.save(path, images.reshape(n, -1))
    return np.load(path)


class Clock:
    def __init__(self) -> None:
        self.stages: dict[str, float] = {}

    def __call__(self, name: str):
        clock = self

        class _Stage:
            def __enter__(self):
                self.t = time.perf_counter()

            def __exit__(self, *exc):
                clock.stages[name] = clock.stages.get(name, 0.0) + time.perf_counter() - self.t

        return _Stage()


def run_vcs(x: np.ndarray, clock: Clock, sweep: bool) -> None:
    from vcs import _core
    from vcs.space.graph import NeighbourhoodGraph

    m = SWEEP if sweep else M
    with clock("knn"):
        # The estimator's path for bytes: exact integer distances (AVX-512 VNNI).
        idx, dist = _core.knn(x, K)
        n = len(x)
        graph = NeighbourhoodGraph.from_edges(
            n, np.repeat(np.arange(n), K), idx.ravel(), dist.ravel()
        )
    with clock("geodesics"):
        g = graph.shortest_paths()
    with clock("eigen"):
        emb, *_ = _core.classical_mds(g, m)
    with clock("residual"):
        _core.residual_variance(g, emb)


def run_vcs_estimator(x: np.ndarray, clock: Clock, sweep: bool) -> None:
    from vcs import Isomap

    with clock("total"):
        Isomap(n_neighbors=K, n_components=SWEEP if sweep else M).fit(x)


def run_sklearn(x: np.ndarray, clock: Clock, sweep: bool) -> None:
    from scipy.sparse.csgraph import shortest_path
    from scipy.spatial.distance import pdist
    from sklearn.decomposition import KernelPCA
    from sklearn.manifold import Isomap
    from sklearn.neighbors import NearestNeighbors, kneighbors_graph

    data = x.astype(np.float64)
    if not sweep:
        with clock("total"):
            Isomap(n_neighbors=K, n_components=M).fit(data)
        # The stages of Isomap.fit, run one by one with the same calls.
        with clock("knn"):
            nbrs = NearestNeighbors(n_neighbors=K).fit(data)
            graph = kneighbors_graph(nbrs, K, mode="distance")
        with clock("geodesics"):
            g = shortest_path(graph, method="D", directed=False)
        with clock("eigen"):
            emb = KernelPCA(n_components=M, kernel="precomputed").fit_transform(-0.5 * g**2)
        with clock("residual"):
            geo = g[np.triu_indices(len(g), 1)]
            np.corrcoef(geo, pdist(emb))
        return
    # What a user does without vcs: refit for every dimension and compute 1 - R^2 each time.
    with clock("total"):
        for d in range(1, SWEEP + 1):
            iso = Isomap(n_neighbors=K, n_components=d).fit(data)
            geo = iso.dist_matrix_[np.triu_indices(len(data), 1)]
            np.corrcoef(geo, pdist(iso.embedding_))


def run_faiss(x: np.ndarray, clock: Clock, sweep: bool) -> None:
    import faiss

    data = np.ascontiguousarray(x, dtype=np.float32)
    with clock("knn"):
        index = faiss.IndexFlatL2(data.shape[1])
        index.add(data)
        index.search(data, K + 1)


def run_gram(x: np.ndarray, clock: Clock, sweep: bool) -> None:
    data = np.ascontiguousarray(x, dtype=np.float32)
    with clock("gram"):
        data @ data.T


def run_scipy_geodesics(x: np.ndarray, clock: Clock, sweep: bool) -> None:
    """scipy's Dijkstra on vcs's own k-NN graph: the geodesic stage alone, same graph."""
    from scipy.sparse.csgraph import shortest_path

    from vcs import Isomap

    est = Isomap(n_neighbors=K, n_components=M).fit(x)
    graph = est.graph_.to_scipy()
    with clock("geodesics"):
        shortest_path(graph, method="D", directed=False)
    with clock("geodesics_vcs"):
        est.graph_.shortest_paths()


RUNNERS = {
    "vcs": run_vcs,
    "vcs.Isomap": run_vcs_estimator,
    "sklearn": run_sklearn,
    "faiss": run_faiss,
    "numpy-gram": run_gram,
    "scipy-geodesics": run_scipy_geodesics,
}


def worker(tool: str, n: int, sweep: bool) -> None:
    x = sightings(n)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    clock = Clock()
    RUNNERS[tool](x, clock, sweep)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"stages": clock.stages, "peak_mib": peak / 1024, "data_mib": base / 1024}))


def measure(tool: str, n: int, sweep: bool = False) -> dict:
    cmd = [sys.executable, __file__, "--worker", tool, str(n)] + (["--sweep"] if sweep else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000, 8000])
    parser.add_argument(
        "--sweep-max",
        type=int,
        default=4000,
        help="largest N at which scikit-learn's d = 1..6 refit sweep is run",
    )
    parser.add_argument(
        "--tools",
        nargs="+",
        choices=sorted(RUNNERS),
        default=sorted(RUNNERS),
        help="only these tools (ratios need all of them)",
    )
    parser.add_argument("--json", type=Path, help="also write all measurements here")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    parser.add_argument("--sweep", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker[0], int(args.worker[1]), args.sweep)
        return

    rows = []
    print(
        f"{'N':>6} {'tool':<16} {'knn':>7} {'geodes':>7} {'eigen':>7} {'resid':>7} "
        f"{'total':>8} {'peakMiB':>8}"
    )
    for n in args.sizes:
        sightings(n)
        res = {tool: measure(tool, n) for tool in RUNNERS if tool in args.tools}
        if "vcs" in args.tools:
            res["vcs sweep"] = measure("vcs", n, sweep=True)
        if "vcs.Isomap" in args.tools:
            res["vcs.Isomap sweep"] = measure("vcs.Isomap", n, sweep=True)
        if n <= args.sweep_max and "sklearn" in args.tools:
            res["sklearn sweep"] = measure("sklearn", n, sweep=True)
        for tool, r in res.items():
            s = r["stages"]
            total = s.get("total", sum(v for k, v in s.items() if k != "geodesics_vcs"))
            cells = [
                f"{s[k]:7.2f}" if k in s else f"{'':>7}"
                for k in ("knn", "geodesics", "eigen", "residual")
            ]
            print(
                f"{n:>6} {tool:<16} {' '.join(cells)} {total:8.2f} {r['peak_mib']:8.0f}", flush=True
            )
            rows.append({"n": n, "tool": tool, **r})
        if set(args.tools) != set(RUNNERS):
            continue
        vcs_total = res["vcs.Isomap"]["stages"]["total"]
        ratios = {
            "Isomap.fit sklearn/vcs": res["sklearn"]["stages"]["total"] / vcs_total,
            "vcs fit / numpy gram": vcs_total / res["numpy-gram"]["stages"]["gram"],
            "knn faiss/vcs": res["faiss"]["stages"]["knn"] / res["vcs"]["stages"]["knn"],
            "geodesics scipy/vcs": res["scipy-geodesics"]["stages"]["geodesics"]
            / res["scipy-geodesics"]["stages"]["geodesics_vcs"],
        }
        if "sklearn sweep" in res:
            ratios["sweep sklearn/vcs"] = (
                res["sklearn sweep"]["stages"]["total"] / res["vcs.Isomap sweep"]["stages"]["total"]
            )
        print(
            "       ratios: " + ", ".join(f"{k} = {v:.1f}x" for k, v in ratios.items()), flush=True
        )
        rows.append({"n": n, "ratios": ratios})
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
