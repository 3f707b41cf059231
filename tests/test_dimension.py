"""Tests of vcs.space.dimension: the DOF estimate on rendered robots, the estimators on point clouds
of known dimension, the residual variance against brute force, and input validation."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import synthetic_robots as robots
from scipy.sparse.csgraph import shortest_path
from scipy.spatial.distance import cdist, pdist, squareform

from vcs import world
from vcs.errors import InputError
from vcs.sense import features
from vcs.space import dimension as dim
from vcs.space.graph import exact_neighbours

# ------------------------------------------------------------------------------------------
# Robots of the required list. Sizes are the smallest at which the estimate is reliable here;
# the sweep bench (benches/dof_sweep.py) runs the same robots at paper-like sizes.

REQUIRED = {
    "disk": (2, lambda: robots.disk_robot(1200, 32)),
    "arm2": (2, lambda: robots.planar_arm(1500, 2, 32)),
    "trajectory": (1, lambda: robots.trajectory_arm(1200, 32)),
    "arm3": (3, lambda: robots.planar_arm(2000, 3, 32)),
    "body_full_rotation": (3, lambda: robots.rigid_body(2000, 32)),
    "body_small_rotation": (3, lambda: robots.rigid_body(2000, 32, rotation_range=30)),
    "scara": (4, lambda: robots.scara(2000, 32)),
}


@pytest.mark.parametrize("name", list(REQUIRED))
def test_required_robots(name: str) -> None:
    true_dof, make = REQUIRED[name]
    images, _ = make()
    est = dim.estimate_dof(images)
    assert est.dof == true_dof, est.evidence
    assert 0.0 <= est.confidence <= 1.0
    assert est.residual_variance.shape == (6,)


# Variants the rule was not tuned on: other link lengths, widths, colours, joint ranges,
# resolutions and image dtypes.
UNSEEN = {
    "arm2_long_thin_48px": (
        2,
        lambda: robots.planar_arm(
            1500, 2, 48, lengths=[0.3, 0.15], widths=0.03, joint_range=170, seed=11
        ),
    ),
    "arm2_colours_uint8": (
        2,
        lambda: robots.planar_arm(
            1500, 2, 32, colours=[(0.9, 0.9, 0.1), (0.5, 0.1, 0.5)], joint_range=90, seed=12
        ),
    ),
    "arm3_tapered_48px": (
        3,
        lambda: robots.planar_arm(
            2000,
            3,
            48,
            lengths=[0.2, 0.15, 0.1],
            widths=[0.08, 0.05, 0.04],
            colours=[(0.9, 0.9, 0.1), (0.1, 0.8, 0.8), (0.5, 0.1, 0.5)],
            joint_range=100,
            seed=13,
        ),
    ),
    "disk_small_96px": (2, lambda: robots.disk_robot(1200, 96, radius=0.06, seed=14)),
    "body_square_48px": (3, lambda: robots.rigid_body(2000, 48, size=0.3, seed=15)),
    "scara_small_tool_uint8": (4, lambda: robots.scara(2000, 32, tool_size=0.1, seed=16)),
}
SLOW_UNSEEN = {"arm3_tapered_48px", "body_square_48px", "disk_small_96px"}


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_UNSEEN else n for n in UNSEEN],
)
def test_unseen_variants(name: str) -> None:
    true_dof, make = UNSEEN[name]
    images, _ = make()
    if name.endswith("uint8"):
        images = np.round(images * 255).astype(np.uint8)
    est = dim.estimate_dof(images)
    assert est.dof == true_dof, est.evidence


# ------------------------------------------------------------------------------------------
# The robots of vcs.world, babbled in their empty demo scenes at 64x64. The true DOF is the
# dimension of the pose set: the joint count, except for the two-arm carrier, whose closed
# chain and level box leave 2 of its 4 joints free (paper, figure 8).

WORLD = {"disk": 1200, "arm2": 1500, "trajectory": 1200, "arm3": 2000, "scara": 2000}
WORLD_SLOW = {"carrier": 2000}


def _world_sightings(name: str, n: int, seed: int = 0, **scene_kwargs):
    scene = world.demo_scene(name, obstacles=False, **scene_kwargs)
    robot = scene.robot
    true_dof = int(getattr(robot, "manifold_dim", robot.n_dof))
    return world.sample(scene, n, seed=seed, progress=False).images, true_dof


@pytest.mark.parametrize(
    "name",
    [*WORLD, *(pytest.param(n, marks=pytest.mark.slow) for n in WORLD_SLOW)],
)
def test_world_robots(name: str) -> None:
    images, true_dof = _world_sightings(name, {**WORLD, **WORLD_SLOW}[name])
    est = dim.estimate_dof(images)
    assert est.dof == true_dof, est.evidence


def test_world_carrier_is_two_dimensional() -> None:
    # Kept fast (N = 1500, 48x48) so that the closed-chain case runs in every test session.
    images, true_dof = _world_sightings("carrier", 1500, seed=1, resolution=(48, 48))
    assert true_dof == 2
    est = dim.estimate_dof(images)
    assert est.dof == 2, est.evidence


# ------------------------------------------------------------------------------------------
# Sensor noise: the same robots through a camera with i.i.d. Gaussian noise of 2 and 5 grey
# levels. Without the noise floor the local estimators read the noise as extra dimensions
# (the 64 x 64 carrier at 2 grey levels: TwoNN 6.8, dof 6).


def test_world_carrier_with_sensor_noise() -> None:
    # the fast case: the robot whose motion covers fewest pixels, so noise hurts it most
    images, true_dof = _world_sightings("carrier", 1500, seed=1, resolution=(48, 48), noise_std=2)
    est = dim.estimate_dof(images)
    assert est.dof == true_dof == 2, est.evidence
    assert est.noise_std == pytest.approx(2.0, rel=0.15)
    assert est.scale > 1 and "sensor noise" in est.evidence


@pytest.mark.slow
@pytest.mark.parametrize("noise", [2.0, 5.0])
@pytest.mark.parametrize("name", [*WORLD, *WORLD_SLOW])
def test_world_robots_with_sensor_noise(name: str, noise: float) -> None:
    n = {**WORLD, **WORLD_SLOW}[name]
    images, true_dof = _world_sightings(name, n, noise_std=noise)
    est = dim.estimate_dof(images)
    assert est.dof == true_dof, est.evidence
    assert est.noise_std == pytest.approx(noise, rel=0.15)


NOISY_SYNTHETIC = {
    "body_full_rotation": REQUIRED["body_full_rotation"],
    "body_small_rotation": REQUIRED["body_small_rotation"],
    "arm3": REQUIRED["arm3"],
    "scara": REQUIRED["scara"],
}


@pytest.mark.slow
@pytest.mark.parametrize("noise", [2.0, 5.0])
@pytest.mark.parametrize("name", list(NOISY_SYNTHETIC))
def test_synthetic_robots_with_sensor_noise(name: str, noise: float) -> None:
    true_dof, make = NOISY_SYNTHETIC[name]
    images = robots.sensor_noise(make()[0], noise, seed=5)
    est = dim.estimate_dof(images)
    assert est.dof == true_dof, est.evidence


@pytest.mark.slow
@pytest.mark.parametrize(
    ("label", "robot_kwargs", "res"),
    [
        ("scara_48px_long_links", {"link_lengths": (0.5, 0.5), "tool_length": 0.5}, 48),
        ("scara_short_travel_wide_limits", {"travel": 0.4, "limit_deg": (150, 120, 150)}, 64),
    ],
)
def test_world_scara_variants(label: str, robot_kwargs: dict, res: int) -> None:
    robot = world.Scara(**robot_kwargs)
    scene = world.Scene(robot, resolution=(res, res))
    images = world.sample(scene, 2000, seed=7, progress=False).images
    est = dim.estimate_dof(images)
    assert est.dof == 4, f"{label}: {est.evidence}"


# ------------------------------------------------------------------------------------------
# Estimators on point clouds of known dimension, randomly rotated into R^D.


def _embedded(points: np.ndarray, ambient: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(ambient, ambient)))
    padded = np.zeros((len(points), ambient))
    padded[:, : points.shape[1]] = points
    return padded @ q


def _sphere(n: int, d: int, seed: int) -> np.ndarray:
    """Uniform on the unit d-sphere in R^{d+1}, rotated into R^(d+8)."""
    x = np.random.default_rng(seed).normal(size=(n, d + 1))
    return _embedded(x / np.linalg.norm(x, axis=1, keepdims=True), d + 8, seed + 1)


def _cube(n: int, d: int, seed: int) -> np.ndarray:
    return _embedded(np.random.default_rng(seed).uniform(size=(n, d)), d + 8, seed + 1)


def _knn(x: np.ndarray, k: int = 10) -> tuple[np.ndarray, np.ndarray]:
    d = cdist(x, x)
    np.fill_diagonal(d, np.inf)
    idx = np.argsort(d, axis=1)[:, :k]
    return idx, np.take_along_axis(d, idx, axis=1)


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("shape", ["sphere", "cube"])
def test_raw_estimators_on_point_clouds(shape: str, d: int) -> None:
    x = (_sphere if shape == "sphere" else _cube)(1500, d, seed=d)
    idx, dist = _knn(x)
    # TwoNN and MacKay-Ghahramani MLE are nearly unbiased at these sizes, boundaries lower
    # them in the cube; local PCA at 10 neighbours is biased low from d = 3 on.
    tol = 0.12 * d + 0.1 + (0.1 * d if shape == "cube" else 0.0)
    assert abs(dim.twonn_dimension(dist) - d) < tol
    assert abs(dim.mle_dimension(dist) - d) < tol
    pca = dim.local_pca_dimension(x, idx)
    assert d - 0.3 * d - 0.1 < pca <= d + 0.05


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5])
def test_estimate_dof_on_spheres(d: int) -> None:
    est = dim.estimate_dof(_sphere(1500, d, seed=10 + d))
    assert est.dof == d, est.evidence


@pytest.mark.parametrize("d", [1, 2, 3])
def test_estimate_dof_on_cubes(d: int) -> None:
    est = dim.estimate_dof(_cube(1500, d, seed=20 + d))
    assert est.dof == d, est.evidence


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_gride_and_censored_mle_on_point_clouds(d: int) -> None:
    x = _sphere(1500, d, seed=30 + d)
    _, dist = _knn(x, 24)
    # GRIDE (1, 2) is the TwoNN likelihood, whose maximum is n / sum(log mu)
    mu = dist[:, 1] / dist[:, 0]
    assert dim.gride_dimension(dist, 1, 2) == pytest.approx(len(mu) / np.log(mu).sum())
    # censoring at rank 1 is the plain estimator
    assert dim.mle_dimension(dist, 10, min_rank=1) == pytest.approx(dim.mle_dimension(dist[:, :10]))
    tol = 0.1 * d + 0.1
    assert abs(dim.gride_dimension(dist, 4, 8) - d) < tol
    assert abs(dim.gride_dimension(dist, 8, 16) - d) < tol
    assert abs(dim.mle_dimension(dist, 13, min_rank=4) - d) < tol


def test_noise_std_is_measured_on_images() -> None:
    clean, _ = robots.planar_arm(40, 2, 32)
    assert features.estimate_noise_std(clean) == 0.0
    assert features.estimate_noise_std(robots.sensor_noise(clean, 0.0)) == 0.0
    for sigma in (1.0, 2.0, 5.0):
        # rounding to uint8 adds 1/12 grey level^2 of its own; the antialiased edges of
        # these thin links at 32 px add up to ~7% (an upper bound, as documented)
        want = np.sqrt(sigma**2 + 1 / 12)
        got = features.estimate_noise_std(robots.sensor_noise(clean, sigma, seed=1))
        assert want * 0.97 < got < want * 1.1


def test_noise_floor_matches_distances_of_pure_noise() -> None:
    # two noisy renders of the same pose lie delta apart
    clean, _ = robots.disk_robot(1, 32)
    pair = robots.sensor_noise(np.repeat(clean, 400, axis=0), 5.0, seed=2)
    f = features.preprocess_images(pair).astype(np.float64)
    got = np.sqrt(np.mean(np.sum((f[::2] - f[1::2]) ** 2, axis=1)))
    want = dim._noise_floor(pair.shape, 5.0 / 255, 0.09, True, None)
    assert got == pytest.approx(want, rel=0.05)


def test_local_pca_noise_variance_removes_isotropic_noise() -> None:
    # a unit square in R^200 with noise of norm ~ the neighbourhood radius; many ambient
    # dimensions keep the spread of the noise spectrum (Marchenko-Pastur, k / D) small
    rng = np.random.default_rng(7)
    x = _embedded(rng.uniform(size=(1500, 2)), 200, seed=8)
    sigma = 0.002
    noisy = x + sigma * rng.normal(size=x.shape)
    idx, _ = _knn(noisy)
    plain = dim.local_pca_dimension(noisy, idx)
    denoised = dim.local_pca_dimension(noisy, idx, noise_variance=sigma**2 * x.shape[1])
    assert plain > 5.0 and abs(denoised - 2.0) < 0.2


def test_noise_edge_is_the_quantile_of_pure_noise_spectra() -> None:
    # fresh pure-noise neighbourhoods, white and blurred, rise above the edge 1% of the time
    white = 40

    def white_noise(count: int, seed: int) -> np.ndarray:
        return np.random.default_rng(seed).normal(size=(count, white)) * 0.3

    shape = (1, 32, 32, 3)

    def image_noise(count: int, seed: int) -> np.ndarray:
        return dim._noise_features(shape, 2.0 / 255, 0.09, True, None, count, seed)

    for noise in (white_noise, image_noise):
        ratio = dim._noise_edge_ratio(noise, 11)
        f = noise(11 * 3000, 1000).reshape(3000, 11, -1)
        tau = np.mean(np.sum(f * f, axis=2))
        f -= f.mean(axis=1, keepdims=True)
        top = np.linalg.eigvalsh(f @ f.transpose(0, 2, 1))[:, -1]
        assert 0.003 < np.mean(top > ratio * tau) < 0.025
        # far above the mean: what subtracting tau alone leaves standing
        assert ratio > 2.0


def test_local_pca_noise_edge_counts_only_directions_above_the_noise() -> None:
    # an arc in R^30 under noise of about its neighbour spacing: with few ambient dimensions
    # the noise eigenvalues spread far about their mean, and subtracting the mean alone
    # leaves them in as extra directions (Marchenko-Pastur); the edge removes them
    rng = np.random.default_rng(7)
    t = rng.uniform(size=1500)
    x = _embedded(np.stack([np.cos(2 * t), np.sin(2 * t)], axis=1), 30, seed=8)
    sigma = 0.0015
    noisy = x + sigma * rng.normal(size=x.shape)
    idx, _ = _knn(noisy)
    tau = sigma**2 * x.shape[1]
    ratio = dim._noise_edge_ratio(
        lambda count, seed: np.random.default_rng(seed).normal(size=(count, 30)) * sigma, 11
    )
    mean_only = dim.local_pca_dimension(noisy, idx, noise_variance=tau)
    edged = dim.local_pca_dimension(noisy, idx, noise_variance=tau, noise_edge=ratio * tau)
    assert mean_only > 2.0 and abs(edged - 1.0) < 0.1
    # without noise the edge changes nothing; with nothing above it there is no reading
    clean_idx, _ = _knn(x)
    assert dim.local_pca_dimension(x, clean_idx, noise_edge=0.0) == pytest.approx(
        dim.local_pca_dimension(x, clean_idx)
    )
    assert np.isnan(dim.local_pca_dimension(noisy, idx, noise_edge=1e6))


def test_estimate_dof_refuses_sightings_lost_in_their_noise() -> None:
    # a noise floor 100x the distances between the samples leaves no distance, no direction
    x = np.random.default_rng(0).normal(size=(300, 50)) * 0.01
    with pytest.raises(InputError, match="lost in their noise"):
        dim.estimate_dof(x, noise_std=1.0)
    assert np.isnan(dim.mle_dimension(np.zeros((5, 4))))


def test_estimate_dof_on_a_densely_filmed_noisy_joint() -> None:
    # 3000 sightings of one joint at 32 px lie far closer than 1 grey level of noise: local
    # PCA read 2.9 with the noise's mean taken off, and 1 with only directions above it
    images = robots.sensor_noise(robots.trajectory_arm(3000, 32)[0], 1.0, seed=5)
    est = dim.estimate_dof(images)
    assert est.dof == 1, est.evidence
    for name in dim.LOCAL_ESTIMATORS:
        assert abs(est.estimates[name] - 1.0) < 0.25, est.evidence
    assert est.confidence > 0.7


def test_estimate_dof_with_known_noise_on_features() -> None:
    x = _sphere(1500, 2, seed=8) * 0.3
    noisy = x + 0.004 * np.random.default_rng(8).normal(size=x.shape)
    assert dim.estimate_dof(noisy, max_dim=4).dof > 2  # noise at the neighbour scale
    est = dim.estimate_dof(noisy, max_dim=4, noise_std=0.004)
    assert est.dof == 2, est.evidence
    assert est.noise_floor == pytest.approx(0.004 * np.sqrt(2 * x.shape[1]))


def test_mle_is_the_inverse_average() -> None:
    # hand-made distances: 1/m_k(x) = mean_j log(T_k / T_j) over j < k
    dist = np.array([[1.0, 2.0, 4.0], [1.0, 1.0, np.e]])
    inv = [(np.log(4) + np.log(2)) / 2, (1 + 1) / 2]
    assert dim.mle_dimension(dist) == pytest.approx(1 / np.mean(inv))


def test_twonn_ignores_duplicates() -> None:
    x = _sphere(800, 2, seed=3)
    x = np.concatenate([x, x[:50]])  # 50 exact duplicates: r1 = 0 for 100 samples
    _, dist = _knn(x)
    assert abs(dim.twonn_dimension(dist) - 2) < 0.3
    assert abs(dim.mle_dimension(dist) - 2) < 0.3


# ------------------------------------------------------------------------------------------
# Residual variance.


def test_residual_variance_matches_corrcoef() -> None:
    rng = np.random.default_rng(0)
    y = rng.normal(size=(60, 4))
    g = squareform(pdist(y[:, :2])) + 0.05 * squareform(pdist(rng.normal(size=(60, 3))))
    rv = dim.residual_variance(g, y)
    iu = np.triu_indices(60, 1)
    want = [1 - np.corrcoef(g[iu], pdist(y[:, :d]))[0, 1] ** 2 for d in range(1, 5)]
    np.testing.assert_allclose(rv, want, rtol=1e-10, atol=1e-12)


def test_isomap_residual_variance_matches_brute_force() -> None:
    # what estimate_dof reads from vcs.space.isomap.Isomap, against an independent computation
    x = _sphere(300, 2, seed=5)
    k, m = 8, 4
    rv, idx, dist = dim._isomap(x, k, m)
    # brute force: k-NN graph, Floyd-Warshall geodesics, dense classical MDS, corrcoef
    full = cdist(x, x)
    np.fill_diagonal(full, np.inf)
    nn = np.argsort(full, axis=1)[:, :k]
    np.testing.assert_array_equal(np.sort(idx, axis=1), np.sort(nn, axis=1))
    # the core's k-NN works in float32
    np.testing.assert_allclose(dist, np.take_along_axis(full, idx, axis=1), rtol=1e-5)
    graph = np.zeros_like(full)
    rows = np.repeat(np.arange(len(x)), k)
    graph[rows, nn.ravel()] = full[rows, nn.ravel()]
    graph = np.maximum(graph, graph.T)
    geo = shortest_path(graph, method="FW", directed=False)
    n = len(x)
    c = np.eye(n) - 1.0 / n
    w, v = np.linalg.eigh(-0.5 * c @ (geo**2) @ c)
    order = np.argsort(w)[::-1][:m]
    emb = v[:, order] * np.sqrt(w[order])
    iu = np.triu_indices(n, 1)
    want = [1 - np.corrcoef(geo[iu], pdist(emb[:, :d]))[0, 1] ** 2 for d in range(1, m + 1)]
    np.testing.assert_allclose(rv, want, rtol=1e-6, atol=1e-9)


def test_knn_matches_brute_force() -> None:
    x = _cube(400, 3, seed=6) + 50.0  # an offset that float32 Gram distances would feel
    found = exact_neighbours(x, 7)
    want_idx, want_dist = _knn(x, 7)
    np.testing.assert_array_equal(found.indices, want_idx)
    # re-ranked in float64: exact, where the core's float32 Gram distances are off by 1e-4
    np.testing.assert_allclose(found.distances, want_dist, rtol=1e-12)


def test_elbow_rule() -> None:
    assert dim.residual_variance_elbow([1e-5, 1e-5, 1e-5]) == 1
    assert dim.residual_variance_elbow([0.56, 0.001, 0.001, 0.001]) == 2
    assert dim.residual_variance_elbow([0.3, 0.2, 0.02, 0.015, 0.015]) == 3


# ------------------------------------------------------------------------------------------
# The result and preprocessing.


def test_result_is_frozen_and_complete() -> None:
    est = dim.estimate_dof(_sphere(400, 2, seed=1), max_dim=4)
    assert isinstance(est.dof, int)
    assert est.residual_variance.shape == (4,)
    assert set(est.estimates) == {"twonn", "mle", "local_pca", "residual_variance"}
    assert 0.0 <= est.confidence <= 1.0
    assert isinstance(est.disagreement, bool)
    assert "median" in est.rule and "TwoNN" in est.rule
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.dof = 3  # type: ignore[misc]


def test_estimate_is_deterministic() -> None:
    x = _cube(500, 3, seed=2)
    a, b = dim.estimate_dof(x), dim.estimate_dof(x)
    assert a.dof == b.dof and a.estimates == b.estimates
    # ARPACK starts from a random vector: equal to rounding, not bit for bit
    np.testing.assert_allclose(a.residual_variance, b.residual_variance, rtol=1e-9)


def test_disconnected_graph_is_reported_not_raised() -> None:
    x = _sphere(300, 2, seed=4)
    x = np.concatenate([x, x + 100.0])
    est = dim.estimate_dof(x, max_dim=3)
    assert est.dof == 2
    assert "disconnected" in est.evidence


def test_preprocess_uint8_equals_scaled_float() -> None:
    images, _ = robots.disk_robot(5, 32)
    u8 = np.round(images * 255).astype(np.uint8)
    np.testing.assert_allclose(
        features.preprocess_images(u8),
        features.preprocess_images(u8.astype(np.float64) / 255),
        atol=1e-6,
    )


def test_preprocess_blur_downsample_and_mask() -> None:
    images, _ = robots.planar_arm(3, 2, 64)
    assert features.preprocess_images(images, blur=0.0).shape == (3, 64 * 64 * 3)
    # sigma = 0.09 * 64 = 5.76 px -> downsampled by 5 to 12 x 12
    assert features.preprocess_images(images).shape == (3, 12 * 12 * 3)
    assert features.preprocess_images(images, downsample=False).shape == (3, 64 * 64 * 3)
    gray = images.mean(axis=3)
    mask = np.zeros((64, 64), bool)
    mask[:, :32] = True
    out = features.preprocess_images(gray, blur=0.0, mask=mask).reshape(3, 64, 64)
    assert np.all(out[:, :, 32:] == 0) and np.all(out[:, :, :32] == gray[:, :, :32])


@pytest.mark.parametrize(
    ("shape", "blur", "downsample", "masked"),
    [
        ((7, 64, 64, 3), 0.09, True, False),  # the default: sigma 5.76, area factor 5
        ((5, 50, 37, 3), 0.09, True, True),  # not square, not divisible, a mask per image
        ((4, 48, 48), 0.2, True, False),  # grey, a wide blur
        ((3, 40, 40, 3), 0.05, False, False),  # blurred, not downsampled
        ((3, 24, 30, 1), 0.0, True, False),  # neither
    ],
)
def test_preprocess_equals_opencv_image_by_image(shape, blur, downsample, masked) -> None:
    """The two matrix products per stack give what OpenCV's blur and area resize give on
    each image, whatever the size, channels, blur and mask."""
    rng = np.random.default_rng(sum(shape))
    images = rng.integers(0, 256, size=shape, dtype=np.uint8)
    mask = rng.random(shape[:3]) < 0.7 if masked else None
    got = features.preprocess_images(images, blur, downsample=downsample, mask=mask)
    n, h, w = shape[:3]
    sigma = blur * max(h, w)
    factor = max(1, int(np.floor(sigma))) if downsample else 1
    for i in range(n):
        im = images[i].astype(np.float32) / 255
        if mask is not None:
            im = im * (mask[i][..., None] if im.ndim == 3 else mask[i])
        if sigma > 0:
            im = cv2.GaussianBlur(im, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        if factor > 1:
            im = cv2.resize(im, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
        np.testing.assert_allclose(got[i], im.reshape(-1), atol=2e-6)


# ------------------------------------------------------------------------------------------
# Bad input.


@pytest.mark.parametrize(
    ("x", "kwargs", "match"),
    [
        (np.zeros((0, 5)), {}, "empty"),
        (np.ones(30), {}, "ndim"),
        (np.ones((30, 2, 2, 2, 2)), {}, "ndim"),
        (np.where(np.eye(30) > 0, np.nan, 0.0), {}, "NaN"),
        (np.where(np.eye(30) > 0, np.inf, 0.0), {}, "infinite"),
        (np.ones((10, 3)), {}, "too few samples"),
        (np.ones((30, 3), complex), {}, "dtype"),
        (np.ones((30, 3)), {"n_neighbors": 2}, "n_neighbors"),
        (np.ones((30, 3)), {"max_dim": 0}, "max_dim"),
        (np.ones((30, 8, 8)), {"mask": np.ones((4, 4), bool)}, "mask"),
        (np.ones((30, 8, 8)), {"blur": -1.0}, "blur"),
        (np.ones((30, 3)), {"noise_std": -1.0}, "noise_std"),
        (np.ones((30, 3)), {"noise_std": "loud"}, "noise_std"),
    ],
)
def test_bad_input_raises_input_error(x, kwargs, match) -> None:
    with pytest.raises(InputError, match=match):
        dim.estimate_dof(x, **kwargs)


def test_input_error_is_value_error() -> None:
    with pytest.raises(ValueError):
        dim.estimate_dof([[1.0, 2.0]])
