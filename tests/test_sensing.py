"""Background subtraction against the renderer's exact silhouettes, and mask packing."""

from __future__ import annotations

import numpy as np
import pytest

from vcs.errors import InputError, NotFittedError
from vcs.sense.masks import pack_masks, unpack_masks
from vcs.sense.segmentation import (
    BackgroundSubtractor,
    median_background,
    segment,
    segment_obstacle,
)
from vcs.world import DEMOS, demo_scene, sample
from vcs.world.raster import project_parts, silhouette


def _iou(a, b):
    axes = (-2, -1)
    return (a & b).sum(axes) / np.maximum((a | b).sum(axes), 1)


def _setup(name, resolution=(128, 128), n=60, **kw):
    scene = demo_scene(name, resolution=resolution, **kw)
    empty = np.stack([scene.observe(None, "empty") for _ in range(8)])
    s = sample(scene, n, seed=3, progress=False)
    truth = np.stack([scene.robot_mask(q) for q in s.q])
    return scene, empty, s, truth


@pytest.mark.parametrize("name", DEMOS)
@pytest.mark.parametrize("noise", [0.0, 8.0])
def test_segmentation_matches_ground_truth(name, noise):
    scene, empty, s, truth = _setup(name, noise_std=noise)
    masks = segment(s.images, empty)
    iou = _iou(masks, truth)
    assert np.median(iou) > 0.9 and iou.min() > 0.8, (np.median(iou), iou.min())
    # Segmentation never claims a pixel the robot does not touch (bar a noise speck).
    assert (masks & ~truth).sum() <= 2 * len(masks)


@pytest.mark.parametrize("name", ["arm2", "carrier"])
def test_segmentation_at_64_pixels(name):
    # At 64x64 a link is four pixels wide, so the half-covered border pixels weigh more.
    _, empty, s, truth = _setup(name, resolution=(64, 64), noise_std=5.0)
    iou = _iou(segment(s.images, empty), truth)
    assert np.median(iou) > 0.8


def test_median_of_sightings_as_background():
    # Without pictures of the empty workspace the median of the sightings is the background,
    # wherever the robot covers a pixel less than half the time (the disk moves everywhere).
    scene, empty, s, truth = _setup("disk", n=150, noise_std=5.0)
    bg = median_background(s.images)
    assert np.abs(bg.astype(int) - scene.background().astype(int)).max() <= 3
    iou = _iou(segment(s.images), truth)
    assert np.median(iou) > 0.9


def test_fixed_base_goes_to_the_median_background():
    scene, _, s, _ = _setup("arm2", n=150)
    masks = segment(s.images)
    cam, res = scene.cameras[0], scene.cameras[0].resolution

    def links(q):
        moving = [p for p in scene.robot.parts(q) if p.name != "base"]
        return silhouette(project_parts(moving, cam), res)

    base = silhouette(project_parts(scene.robot.parts(s.q[0])[:1], cam), res, False)
    assert masks[:, base].mean() < 0.3  # the base, always there, is background now
    # So is the hub that the first link covers in every pose.
    moving = np.stack([links(q) for q in s.q])
    moving &= ~moving.all(axis=0)
    assert np.median(_iou(masks, moving)) > 0.85


def test_lighting_change():
    scene, empty, s, truth = _setup("arm3", brightness=1.1, noise_std=4.0)
    # The background was taken under the same lighting; 10 % brighter everything still works
    # with the default threshold.
    masks = segment(s.images, scene.background())
    assert np.median(_iou(masks, truth)) > 0.85


def test_mog2_alternative():
    _, empty, s, truth = _setup("arm2", noise_std=5.0)
    empty = np.stack([empty[i % len(empty)] for i in range(40)])
    sub = BackgroundSubtractor(method="mog2").fit(empty)
    iou = _iou(sub.transform(s.images), truth)
    assert np.median(iou) > 0.85
    assert sub.background_.shape == s.images.shape[1:]


def test_obstacle_segmentation():
    for name in ("disk", "arm2", "scara", "carrier"):
        scene = demo_scene(name, resolution=(128, 128), noise_std=5.0)
        empty = np.stack([scene.observe(None, "empty") for _ in range(8)])
        sub = BackgroundSubtractor().fit(empty)
        obstacle = segment_obstacle(scene.observe(None, "obstacles"), sub)
        truth, centre = scene.obstacle_mask(), scene.obstacle_mask(conservative=False)
        # Thin axis-aligned walls gain a whole row of pixels in the conservative truth, so
        # check both sides: nothing outside it, and nearly all of the pixel-centre truth found.
        assert _iou(obstacle, truth) > 0.8, name
        assert not (obstacle & ~truth).any(), name
        assert (obstacle & centre).sum() >= 0.97 * centre.sum(), name
        again = segment_obstacle(scene.observe(None, "obstacles"), empty)
        assert _iou(again, obstacle) > 0.95


def test_what_stays_in_every_obstacle_picture_loses_its_own_speckle():
    # Two pictures with one obstacle; beside it, each shows a blob of its own (the robot
    # standing elsewhere) that the other's blob meets in a single pixel.
    background = np.full((32, 32, 3), 100, np.uint8)
    pictures = np.stack([background, background])
    pictures[:, 4:10, 4:12] = 200  # the obstacle, in both
    pictures[0, 20:26, 20:23] = 30
    pictures[1, 25:28, 22:28] = 30  # meets the first blob only at (25, 22)
    obstacle = segment_obstacle(pictures, background)
    expected = np.zeros((32, 32), bool)
    expected[4:10, 4:12] = True
    np.testing.assert_array_equal(obstacle, expected)


def test_single_image_and_errors():
    scene = demo_scene("arm2")
    sub = BackgroundSubtractor()
    with pytest.raises(NotFittedError):
        sub.transform(scene.background())
    sub.fit(scene.background())
    assert sub.transform(scene.render([0.5, 0.5])).shape == (64, 64)
    with pytest.raises(InputError, match="uint8"):
        sub.transform(scene.background().astype(float))
    with pytest.raises(InputError, match="background"):
        sub.transform(np.zeros((1, 32, 32, 3), np.uint8))
    with pytest.raises(InputError, match="method"):
        BackgroundSubtractor(method="mean").fit(scene.background())


def test_speckle_is_dropped_and_thin_parts_are_kept():
    bg = np.full((20, 20, 3), 100, np.uint8)
    img = bg.copy()
    img[3, 3] = 250  # one hot pixel
    img[3, 17:19] = 250  # two of them
    img[10:15, 10:15] = 250  # a real object
    img[2:18, 7] = 250  # a link one pixel wide: an opening would erase it
    mask = segment(img[None], bg)[0]
    assert not mask[3, 3] and not mask[3, 17:19].any()
    assert mask[10:15, 10:15].all() and mask[2:18, 7].all() and mask.sum() == 25 + 16
    assert segment(img[None], bg, min_area=1)[0].sum() == 25 + 16 + 3


def _brute_pack(masks):
    n, h, w = masks.shape
    words = np.zeros((n, -(-(h * w) // 64)), dtype=np.uint64)
    for i in range(n):
        for p, v in enumerate(masks[i].ravel()):
            if v:
                words[i, p // 64] |= np.uint64(1) << np.uint64(p % 64)
    return words


@pytest.mark.parametrize("shape", [(3, 8, 8), (2, 5, 7), (4, 64, 64), (1, 1, 1)])
def test_pack_masks_layout(shape):
    masks = np.random.default_rng(0).random(shape) < 0.3
    expected = _brute_pack(masks)
    np.testing.assert_array_equal(pack_masks(masks), expected)
    np.testing.assert_array_equal(pack_masks(masks.astype(np.uint8) * 7), expected)
    np.testing.assert_array_equal(unpack_masks(expected, shape[1:]), masks)


def test_pack_masks_rejects_bad_input():
    with pytest.raises(InputError, match="shape"):
        pack_masks(np.zeros((8, 8), bool))
    with pytest.raises(InputError, match="bool or uint8"):
        pack_masks(np.zeros((1, 8, 8), np.float32))


@pytest.mark.parametrize("n", [1, 2, 9, 40])
def test_median_background_and_foreground_equal_numpys(n):
    """The core's counted median is numpy's ``rint(median)`` (ties to even, even stacks
    the mean of the middle two), and its foreground test numpy's largest channel
    difference, on random pictures of an odd size with few grey levels (many ties)."""
    rng = np.random.default_rng(n)
    images = (rng.integers(0, 6, size=(n, 13, 7, 3)) * 51).astype(np.uint8)
    background = median_background(images)
    np.testing.assert_array_equal(background, np.rint(np.median(images, axis=0)).astype(np.uint8))
    sub = BackgroundSubtractor(threshold=50.0, min_area=1).fit(images)
    diff = np.abs(images.astype(np.int16) - background.astype(np.int16)).max(axis=-1)
    np.testing.assert_array_equal(sub.transform(images), diff > 50.0)


def test_speckle_is_judged_per_mask_as_opencv_labels_each():
    """Masks labelled in one stacked call keep exactly the regions that labelling each mask
    alone keeps: regions on a mask's last row and the next mask's first do not merge."""
    import cv2

    from vcs.sense.segmentation import drop_speckle

    rng = np.random.default_rng(0)
    masks = rng.random((30, 9, 11)) < 0.3
    masks[::2, -1, :3] = True  # a region on the last row ...
    masks[1::2, 0, :3] = True  # ... over one on the next mask's first row
    got = drop_speckle(masks, 4)
    for m, g in zip(masks, got, strict=True):
        _, labels, stats, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8), connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= 4
        keep[0] = False
        np.testing.assert_array_equal(g, keep[labels])


def test_the_noise_of_large_frames_is_read_from_a_share_of_their_pixels():
    """Frames of real size: every filter response of 50 frames of 4000 x 4000 was 2.4
    billion float64s (a MemoryError); a strided share reads the same noise. Checked against
    the noise drawn, and against reading every response of a few frames."""
    import tracemalloc

    from vcs.sense.features import estimate_noise_std, robust_std

    rng = np.random.default_rng(3)
    clean = np.tile(np.linspace(40, 200, 1200)[None, :, None], (900, 1, 3))
    frames = np.clip(clean[None] + rng.normal(0, 5.0, (12, 900, 1200, 3)), 0, 255)
    frames = np.rint(frames).astype(np.uint8)
    tracemalloc.start()
    sigma = estimate_noise_std(frames)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert sigma == pytest.approx(5.0, rel=0.03)
    # Every response, the old way, on two frames.
    import cv2

    mask = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    every = np.concatenate(
        [cv2.filter2D(f.astype(np.float32), -1, mask)[1:-1, 1:-1].ravel() for f in frames[:2]]
    )
    assert sigma == pytest.approx(robust_std(every) / 6.0, rel=0.01)
    # 12 frames' responses in float64 would be 300 MB; the share is 4 million of them.
    assert peak < 150e6, peak
