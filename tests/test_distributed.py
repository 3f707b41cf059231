"""vcs.space.distributed: every stage equal on a two-worker LocalCluster and in-process, equal to
the single-call kernels, and a worker killed mid-run survived with nothing lost."""

from __future__ import annotations

import os
import pickle
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from vcs import _core
from vcs.errors import InputError
from vcs.plan.distributed import obstacle_hits
from vcs.space.distributed import knn_blocks, landmark_geodesics
from vcs.space.graph import knn_graph
from vcs.world import demo_scene, sample
from vcs.world.distributed import SceneRecipe, sample_blocks

distributed = pytest.importorskip("distributed")

# One thread per worker for every pool a worker might start (OpenMP in OpenCV, rayon in the
# core): the machine running the tests is small and shared.
_ONE_THREAD = {"OMP_NUM_THREADS": "1", "RAYON_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env=_ONE_THREAD,
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


def _assert_same_sightings(got, want) -> None:
    np.testing.assert_array_equal(got.images, want.images)
    np.testing.assert_array_equal(got.q, want.q)
    assert got.camera_names == want.camera_names
    assert got.joint_names == want.joint_names


@pytest.fixture(scope="module")
def samples() -> np.ndarray:
    """Centred float32 vectors with duplicate rows (self is then not always the first
    neighbour of a query, the case _drop_self exists for)."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((300, 40)).astype(np.float32)
    x[[11, 12, 13]] = x[5]
    x[200] = x[250]
    return np.ascontiguousarray(x - x.mean(axis=0))


# -- scene recipes ---------------------------------------------------------------------------


def test_recipe_round_trips_and_builds_the_demo_scene():
    recipe = SceneRecipe.demo("arm3", obstacles=False, noise_std=2.0, resolution=(32, 32))
    again = pickle.loads(pickle.dumps(recipe))
    assert again == recipe and hash(again) == hash(recipe)
    assert again.build() is recipe.build()  # built once per process
    scene, want = (
        again.build(),
        demo_scene("arm3", obstacles=False, noise_std=2.0, resolution=(32, 32)),
    )
    q = want.robot.sample_q(np.random.default_rng(0), 3)
    for qi in q:
        np.testing.assert_array_equal(scene.render(qi, "both"), want.render(qi, "both"))
    assert scene.noise_std == 2.0 and scene.image_shape == (32, 32, 3)


def test_recipe_refuses_unknown_demos_and_unhashable_arguments():
    with pytest.raises(InputError, match="unknown demo"):
        SceneRecipe.demo("octopus")
    with pytest.raises(InputError, match="hashable"):
        SceneRecipe.demo("arm2", resolution=[32, 32])


# -- without a cluster -----------------------------------------------------------------------
# client=None: none of these tests asks for the cluster fixture, so no cluster exists.


def test_noise_free_blocks_equal_sample_without_a_cluster():
    recipe = SceneRecipe.demo("arm3", obstacles=False, resolution=(32, 32))
    got = sample_blocks(recipe, 40, seed=3, block=16)
    want = sample(recipe.build(), 40, seed=3, progress=False)
    _assert_same_sightings(got, want)


def test_noise_does_not_depend_on_the_block_size():
    noisy = SceneRecipe.demo("arm2", obstacles=False, noise_std=3.0, resolution=(32, 32))
    a = sample_blocks(noisy, 30, seed=1, block=7)
    b = sample_blocks(noisy, 30, seed=1, block=30)
    _assert_same_sightings(a, b)
    clean = sample_blocks(SceneRecipe.demo("arm2", obstacles=False, resolution=(32, 32)), 30, 1)
    np.testing.assert_array_equal(a.q, clean.q)
    assert not np.array_equal(a.images, clean.images)


def test_empty_and_bad_inputs_without_a_cluster(samples):
    recipe = SceneRecipe.demo("disk", obstacles=False, resolution=(16, 16))
    empty = sample_blocks(recipe, 0)
    assert empty.images.shape == (0, 16, 16, 3) and empty.q.shape == (0, 2)
    with pytest.raises(InputError, match="seed"):
        sample_blocks(recipe, 3, seed=-1)
    with pytest.raises(InputError, match="block"):
        knn_blocks(samples, 3, block=0)
    with pytest.raises(InputError, match="k \\+ 1"):
        knn_blocks(samples[:3], 3)
    with pytest.raises(InputError, match="uint64"):
        obstacle_hits(np.zeros((3, 2), np.uint32), np.zeros((1, 2), np.uint64))
    graph = knn_graph(samples, 5, "connect").graph
    with pytest.raises(InputError, match="sources"):
        landmark_geodesics(graph, [0, 300])
    assert landmark_geodesics(graph, []).shape == (0, 300)


def test_knn_blocks_equal_the_core_search(samples):
    k = 6
    idx, dist = knn_blocks(samples, k, block=37)
    want_idx, want_dist = _core.knn(samples, k)
    np.testing.assert_allclose(dist, want_dist, rtol=0, atol=1e-6)
    # Where a distance ties with a neighbour's, either sample is right.
    gaps = np.diff(want_dist, axis=1)
    untied = np.ones_like(want_dist, dtype=bool)
    untied[:, 1:] &= gaps > 1e-9
    untied[:, :-1] &= gaps > 1e-9
    np.testing.assert_array_equal(idx[untied], want_idx[untied])
    assert not (idx == np.arange(len(samples))[:, None]).any()  # no sample its own neighbour


def test_landmark_geodesics_and_obstacle_hits_equal_the_core():
    rng = np.random.default_rng(2)
    points = rng.random((400, 3)).astype(np.float32)
    graph = knn_graph(points, 8, "connect").graph
    sources = rng.choice(400, 30, replace=False)
    np.testing.assert_array_equal(
        landmark_geodesics(graph, sources, block=7), graph.shortest_paths(sources)
    )
    nodes, obstacles = _masks(rng)
    want = (nodes[:, None] & obstacles[None]).any(axis=(2, 3))
    np.testing.assert_array_equal(obstacle_hits(*_packed(nodes, obstacles), block=64), want)


def _masks(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Sparse silhouettes of 500 nodes and 3 obstacles on a 20 x 24 image (not a multiple of
    64 pixels: the padding bits must not count)."""
    return rng.random((500, 20, 24)) < 0.01, rng.random((3, 20, 24)) < 0.05


def _packed(nodes: np.ndarray, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    def pack(m: np.ndarray) -> np.ndarray:
        return _core.pack_masks(np.ascontiguousarray(m).view(np.uint8))

    return pack(nodes), pack(obstacles)


# -- on the cluster --------------------------------------------------------------------------


@pytest.mark.parametrize("as_recipe", [True, False], ids=["recipe", "pickled-scene"])
def test_sample_blocks_on_the_cluster_equal_local(client, as_recipe):
    recipe = SceneRecipe.demo("arm3", obstacles=False, noise_std=2.0, resolution=(32, 32))
    scene = recipe if as_recipe else demo_scene("arm3", noise_std=2.0, resolution=(32, 32))
    want = sample_blocks(scene, 50, seed=4, what="both", block=8)
    got = sample_blocks(scene, 50, seed=4, what="both", block=8, client=client)
    _assert_same_sightings(got, want)


def test_knn_blocks_on_the_cluster_equal_local(client, samples):
    want = knn_blocks(samples, 6, block=37)
    got = knn_blocks(samples, 6, block=37, client=client)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_geodesics_and_hits_on_the_cluster_equal_local(client):
    rng = np.random.default_rng(3)
    graph = knn_graph(rng.random((400, 3)).astype(np.float32), 8, "connect").graph
    sources = rng.choice(400, 30, replace=False)
    np.testing.assert_array_equal(
        landmark_geodesics(graph, sources, block=7, client=client),
        landmark_geodesics(graph, sources, block=7),
    )
    bits = _packed(*_masks(rng))
    np.testing.assert_array_equal(
        obstacle_hits(*bits, block=64, client=client), obstacle_hits(*bits, block=64)
    )


def _holds_and_runs_blocks(client, address: str, prefix: str) -> bool:
    """Whether the worker at ``address`` holds finished blocks and is running others: killing
    it then loses both results (to recompute) and work in flight (to reschedule)."""
    held = [k for k in client.has_what([address]).get(address, ()) if str(k).startswith(prefix)]
    running = client.processing([address]).get(address, ())
    return bool(held) and bool(running)


def _slow_sampling(client=None):
    recipe = SceneRecipe.demo("arm3", obstacles=False, noise_std=2.0)
    return sample_blocks(recipe, 3000, seed=5, block=25, client=client)


def _slow_knn(client=None):
    x = np.random.default_rng(6).standard_normal((3000, 600)).astype(np.float32)
    return knn_blocks(x, 10, block=30, client=client)


@pytest.mark.parametrize(
    ("run", "prefix"),
    [(_slow_sampling, "_render_block"), (_slow_knn, "_knn_block")],
    ids=["sample_blocks", "knn_blocks-scattered"],
)
def test_a_worker_killed_mid_run_is_survived(client, run, prefix):
    want = run()
    pids = client.run(os.getpid)
    address, pid = sorted(pids.items())[0]
    with ThreadPoolExecutor(max_workers=1) as pool:
        running = pool.submit(run, client)
        deadline = time.monotonic() + 60
        while not _holds_and_runs_blocks(client, address, prefix):
            assert not running.done(), "the run ended before the worker could be killed"
            assert time.monotonic() < deadline, "the worker never took any block"
            time.sleep(0.005)
        os.kill(pid, signal.SIGKILL)
        got = running.result(timeout=120)
    assert not running.exception()
    if isinstance(want, tuple):
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
    else:
        _assert_same_sightings(got, want)
    # The nanny replaced the dead worker: the cluster is whole again, without the victim.
    client.wait_for_workers(2, timeout=60)
    assert pid not in client.run(os.getpid).values()
