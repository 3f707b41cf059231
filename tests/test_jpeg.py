"""Pictures a JPEG took: its quality read back, the colour it bleeds taken out of
silhouettes, and the query's acceptance judged against the sightings compressed alike.

The references are independent of the code under test: OpenCV's codec run at a known quality,
the silhouettes of the same render before compression, the poses the pictures were rendered at.
"""

from __future__ import annotations

import copy

import cv2
import numpy as np
import pytest

import vcs
from vcs.plan.pictures import Workspace
from vcs.sense.camera_model import Compression, relit, unlit
from vcs.sense.jpeg import LUMA, chroma_sharpness, compress, drop_colour_bleed, jpeg_quality
from vcs.sense.segmentation import BackgroundSubtractor
from vcs.world import Imaging, demo_scene, sample


def _taken(scene, imaging: Imaging, q: np.ndarray, noise: float, seed: int) -> np.ndarray:
    seen = copy.copy(scene.seen_with(imaging))
    seen.noise_std = noise
    rng = np.random.default_rng(seed)
    return np.stack([seen.observe(x, rng=rng) for x in q])


@pytest.fixture(scope="module")
def plain():
    """The built-in 2-link arm over its plain floor, which shows no nudge of the camera.
    2000 sightings: with 1500, JPEG 70 lets 6% of pictures nudged by a pixel pass (3% down,
    10% right), and is refused as hiding a nudge; with 2000, 2%."""
    scene = demo_scene("arm2", obstacles=False)
    s = sample(scene, 2000, seed=0, progress=False)
    irep = vcs.discover(s.images, s.q, progress=False, joint_names=s.joint_names)
    return scene, irep


# -- the quality and the bleed -------------------------------------------------------------


@pytest.mark.parametrize("quality", [30, 50, 70, 72, 90, 95])
def test_the_quality_a_picture_was_compressed_at_is_read_back(quality):
    scene = demo_scene("arm2", obstacles=False)
    q = scene.robot.sample_q(np.random.default_rng(quality), 4)
    for imaging in (Imaging(jpeg_quality=quality), Imaging(jpeg_quality=quality, exposure=0.85)):
        for picture in _taken(scene, imaging, q, noise=4.0, seed=quality):
            # Neighbouring qualities scale one table nearly alike: on a mostly flat picture
            # 50 and 52 compress it again almost equally little.
            found = jpeg_quality(picture)
            assert found is not None and abs(found - quality) <= 2


def test_a_picture_never_compressed_has_no_quality():
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    q = scene.robot.sample_q(np.random.default_rng(0), 4)
    for noise in (0.0, 4.0):
        for picture in _taken(scene, Imaging(), q, noise=noise, seed=1):
            assert jpeg_quality(picture) is None


def test_compressed_colour_is_blurrier_than_brightness_and_noise_is_not():
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    q = scene.robot.sample_q(np.random.default_rng(3), 6)
    clean = [chroma_sharpness(p) for p in _taken(scene, Imaging(), q, 0.0, 0)]
    noisy = [chroma_sharpness(p) for p in _taken(scene, Imaging(), q, 5.0, 0)]
    for quality in (95, 70, 50):
        jpeg = [chroma_sharpness(p) for p in _taken(scene, Imaging(jpeg_quality=quality), q, 0, 0)]
        assert max(jpeg) < 0.7 * min(clean)
    assert min(noisy) > 0.9 * min(clean)
    grey = np.full((64, 64, 3), 128, np.uint8)
    grey[20:40, 20:40] = 60  # a dark square, no colour anywhere
    assert np.isnan(chroma_sharpness(grey))


def test_the_bleed_is_taken_out_of_jpeg_silhouettes_and_the_robot_is_kept():
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    s = sample(scene, 200, seed=4, progress=False)
    sub = BackgroundSubtractor().fit(s.images)
    grown, kept, lost = [], [], []
    for render in s.images[:40]:
        truth = sub.transform(render)  # the silhouette before compression
        picture = compress(render, 70)
        seen = sub.transform(picture)
        fixed = drop_colour_bleed(seen[None], picture[None], sub.background_, sub.threshold)[0]
        grown.append(np.count_nonzero(seen & ~truth))
        kept.append(np.count_nonzero(fixed & ~truth))
        lost.append(np.count_nonzero(truth & ~fixed))
        # A pixel foreground by its brightness alone is never dropped.
        luma = np.abs((picture.astype(np.float32) - sub.background_) @ LUMA)
        assert not np.any(seen & (luma > sub.threshold) & ~fixed)
    # Measured: JPEG 70 grows the 121-pixel silhouette by 38 pixels; 16 stay; 7 are lost.
    assert np.mean(grown) > 25
    assert np.mean(kept) < 0.5 * np.mean(grown)
    assert np.mean(lost) < 10


def test_a_second_colour_that_differs_from_the_floor_only_in_hue_is_kept():
    background = np.full((64, 64, 3), 128, np.uint8)
    picture = background.copy()
    picture[20:44, 10:30] = (210, 40, 40)  # red: far from the floor in brightness
    picture[20:44, 30:50] = (100, 150, 60)  # green of the floor's brightness (luma 125)
    assert abs(float(np.array([100, 150, 60]) @ LUMA) - 128) < 4
    jpeg = compress(picture, 70)
    sub = BackgroundSubtractor().fit(background)
    seen = sub.transform(jpeg)
    fixed = drop_colour_bleed(seen[None], jpeg[None], sub.background_, sub.threshold)[0]
    green = np.zeros((64, 64), bool)
    green[22:42, 32:48] = True  # its inside, a pixel and more from every edge
    assert seen[green].all()
    assert fixed[green].all()


def test_imitating_a_camera_lights_compresses_and_undoes_the_light():
    scene = demo_scene("arm2", obstacles=False)
    images = _taken(scene, Imaging(), scene.robot.sample_q(np.random.default_rng(0), 3), 0, 0)
    same = Compression(70, np.ones(3), np.zeros(3))
    np.testing.assert_array_equal(same.imitate(images), compress(images, 70))
    gain, offset = np.array([0.85, 0.9, 0.8]), np.array([2.0, 0.0, -1.0])
    back = unlit(relit(images, gain, offset), gain, offset).astype(int)
    assert np.abs(back - images).max() <= 1
    darker = Compression(70, gain, offset).imitate(images).astype(int)
    lit = relit(images[0], gain, offset)[..., ::-1]
    _, data = cv2.imencode(".jpg", lit, [cv2.IMWRITE_JPEG_QUALITY, 70])
    reference = cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1].astype(np.float64)
    expected = np.clip(np.rint((reference - offset) / gain), 0, 255)
    assert np.abs(darker[0] - expected).max() <= 1


# -- visual querying of JPEG pictures ----------------------------------------------------------


def _error(batch, q, irep):
    return np.sqrt(np.mean((batch.q - q) ** 2, axis=0)) / np.ptp(irep.q, axis=0)


def test_jpeg_pictures_over_a_plain_floor_are_known_and_as_good_as_clean(plain):
    scene, irep = plain
    q = scene.robot.sample_q(np.random.default_rng(1), 60)
    clean = irep.query_many(np.stack([scene.render(x) for x in q]))
    pictures = _taken(scene, Imaging(jpeg_quality=70), q, 0.0, 2)
    before = irep.query_many(pictures, correct=False)
    after = irep.query_many(pictures)
    assert before.known.mean() < 0.2  # what vcs did before: a JPEG read as an unknown pose
    assert after.known.mean() >= 0.95
    assert np.all(_error(after, q, irep) <= 1.5 * _error(clean, q, irep) + 0.002)


def test_a_nudged_camera_is_still_refused_through_a_jpeg(plain):
    scene, irep = plain
    q = scene.robot.sample_q(np.random.default_rng(3), 60)
    pictures = _taken(scene, Imaging(jpeg_quality=70, shift=(1.0, 0.0)), q, 0.0, 4)
    batch = irep.query_many(pictures)
    # The nudge puts the pose 2 to 3% of a joint's range off: those are right to refuse.
    assert np.any(_error(batch, q, irep) > 0.02)
    assert batch.known.mean() <= 0.1


def test_a_jpeg_noisy_enough_to_hide_a_nudge_is_refused_with_one_line(plain):
    scene, irep = plain
    q = scene.robot.sample_q(np.random.default_rng(5), 20)
    pictures = _taken(scene, Imaging(jpeg_quality=75, exposure=0.85), q, 4.0, 6)
    batch = irep.query_many(pictures)
    assert not batch.known.any()
    for line in batch.camera:
        assert line is not None
        assert line.startswith("the picture is JPEG-compressed (quality 75)")
        assert "hides a nudge" in line and "vcs.refit" in line


def test_workspace_silhouettes_of_jpeg_pictures_lose_the_bleed(plain):
    scene, irep = plain
    workspace = Workspace(irep)
    q = scene.robot.sample_q(np.random.default_rng(7), 20)
    renders = np.stack([scene.render(x) for x in q])
    jpeg = _taken(scene, Imaging(jpeg_quality=70), q, 0.0, 8)
    grown, left = [], []
    for render, picture in zip(renders, jpeg, strict=True):
        truth = workspace.segment_robot(render[None])[0]
        raw = irep.subtractor(irep.background).transform(picture)
        seen = workspace.segment_robot(picture[None])[0]
        grown.append(np.count_nonzero(raw & ~truth))
        left.append(np.count_nonzero(seen & ~truth))
    assert np.mean(left) < 0.5 * np.mean(grown)
