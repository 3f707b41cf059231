"""The Rust kernels under a fork and past the memory there is: they go on in a forked child,
and work too large for the machine is refused with a vcs error before it is allocated,
never a Rust abort that takes Python with it."""

from __future__ import annotations

import multiprocessing as mp
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import vcs
from vcs import _core
from vcs.space.graph import NeighbourhoodGraph


def _neighbours(x: np.ndarray) -> np.ndarray:
    return _core.knn(x, 5, 128)[0]


def _packed(masks: np.ndarray) -> np.ndarray:
    return vcs.pack_masks(masks)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    x = rng.random((600, 16)).astype(np.float32)
    masks = rng.random((50, 32, 32)) > 0.5
    return x, masks


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_a_child_process_runs_the_kernels_after_the_parent_did(data, method):
    if method not in mp.get_all_start_methods():
        pytest.skip(f"{method} is not a start method here")
    x, masks = data
    # The parent's pool is running before the child starts: what used to hang a forked child.
    expected_nb, expected_bits = _neighbours(x), _packed(masks)
    with mp.get_context(method).Pool(2) as pool:
        nb = pool.apply_async(_neighbours, (x,))
        bits = pool.apply_async(_packed, (masks,))
        # A hang is a failure here, not a stuck test run.
        np.testing.assert_array_equal(nb.get(timeout=120), expected_nb)
        np.testing.assert_array_equal(bits.get(timeout=120), expected_bits)
    # And the parent's own pool still serves it.
    np.testing.assert_array_equal(_neighbours(x), expected_nb)


def test_the_brute_force_neighbours_agree_in_a_forked_child(data):
    """The child's answer is the right one, not just an answer."""
    if "fork" not in mp.get_all_start_methods():
        pytest.skip("fork is not a start method here")
    x, _ = data
    _neighbours(x)
    with mp.get_context("fork").Pool(1) as pool:
        nb = pool.apply_async(_neighbours, (x,)).get(timeout=120)
    d = ((x[:, None, :].astype(np.float64) - x[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    brute = np.argsort(d, axis=1, kind="stable")[:, :5]
    np.testing.assert_array_equal(np.sort(nb, axis=1), np.sort(brute, axis=1))


def test_discover_refuses_more_sightings_than_their_geodesics_fit_at_once():
    # 100000 sightings of 8 x 8: the geodesics between all of them are 80 GB. This ended in
    # Rust's "memory allocation of 80000000000 bytes failed" and SIGABRT after 90 s.
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (100_000, 8, 8, 3), dtype=np.uint8)
    q = rng.random((100_000, 2))
    t0 = time.perf_counter()
    with pytest.raises(vcs.TooLargeError, match=r"100000 x 100000 float64\) need 80 GB") as err:
        vcs.discover(images, q, progress=False)
    assert time.perf_counter() - t0 < 30, "refused only after the silhouettes and neighbours"
    assert isinstance(err.value, MemoryError)
    assert "sightings fit all pairs" in str(err.value)
    assert "vcs.LandmarkIsomap" in str(err.value)


def test_a_graph_refuses_geodesics_beyond_the_memory_there_is():
    n = 200_000  # all pairs: 320 GB
    chain = NeighbourhoodGraph.from_edges(n, np.arange(n - 1), np.arange(1, n), np.ones(n - 1))
    with pytest.raises(vcs.TooLargeError, match="200000 x 200000"):
        chain.shortest_paths()
    # A few sources of the same graph fit, and are right.
    d = chain.shortest_paths([0, n - 1])
    np.testing.assert_array_equal(d[0, :5], [0, 1, 2, 3, 4])
    assert d[1, 0] == n - 1


def test_a_buffer_the_kernel_cannot_get_is_an_error_not_an_abort():
    """Past the Python checks, the kernel's own allocation fails softly: in a child limited
    to 3 GB of address space, all-pairs geodesics of 40000 nodes (12.8 GB) raise
    TooLargeError and the child goes on to print."""
    script = textwrap.dedent(
        """
        import resource, numpy as np
        from vcs import _core
        import vcs
        n = 40_000
        src = np.arange(n - 1); dst = np.arange(1, n)
        g = vcs.space.graph.NeighbourhoodGraph.from_edges(n, src, dst, np.ones(n - 1))
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, resource.RLIM_INFINITY))
        try:
            _core.shortest_paths(g.indptr, g.indices, g.weights, None, False)
        except vcs.TooLargeError as exc:
            print("refused:", exc)
        print("alive")
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused: geodesic distances (40000 x 40000) needs 12.800 GB" in out.stdout
    assert out.stdout.rstrip().endswith("alive")


def test_features_whose_squared_distances_overflow_are_an_input_error():
    # 3e38 is a finite float32 whose square is not: the search found fewer neighbours than
    # asked and ended in "internal shape error" (a bare RuntimeError).
    data = np.full((20, 8), 3e38, dtype=np.float32)
    with pytest.raises(vcs.InputError, match="overflow float32"):
        _core.knn_query(data[:2], data, 3, 64)
    with pytest.raises(vcs.InputError, match="overflow float32"):
        _core.knn(data, 3, 64)
    # The largest values that still fit give the brute-force answer.
    rng = np.random.default_rng(1)
    big = (rng.random((30, 8)) * 1e18).astype(np.float32)
    d = ((big[:, None].astype(np.float64) - big[None]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    np.testing.assert_array_equal(_core.knn(big, 1, 64)[0][:, 0], d.argmin(axis=1))


def test_discover_refuses_pictures_whose_working_copies_cannot_fit():
    """Frames of real size past the memory there is: 50 pictures of 4000 x 4000 passed the
    file budget and ended in a MemoryError traceback in segmentation. In a child left about
    300 MB, 20 frames of 1000 x 1000 (60 MB, at least 240 MB of working copies) are refused
    before any work, in seconds, naming the pictures."""
    script = textwrap.dedent(
        """
        import resource, time, numpy as np, vcs
        rng = np.random.default_rng(0)
        images = rng.integers(0, 256, (20, 1000, 1000, 3), dtype=np.uint8)
        q = rng.random((20, 2))
        with open("/proc/self/statm") as fh:
            size = int(fh.read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (size + (300 << 20), resource.RLIM_INFINITY))
        t0 = time.perf_counter()
        try:
            vcs.discover(images, q, progress=False, n_neighbors=5)
        except vcs.TooLargeError as exc:
            print(f"{time.perf_counter() - t0:.1f}", exc)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    seconds, message = out.stdout.strip().split(" ", 1)
    assert float(seconds) < 5
    assert message.startswith("discover's working copies of 20 pictures of 1000 x 1000 need")
