"""Pictures as real cameras take them: the camera's imaging options, the camera model that
brings later pictures back to the sightings' camera, and visual querying through it.

The references are the renders themselves: a corrected picture is compared with the
noise-free render of the same pose by the sightings' camera, a recovered gain or shift with
the one the camera was given.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

import vcs
from vcs.errors import InputError
from vcs.sense.camera_model import CameraModel
from vcs.sense.features import feature_noise_energy, preprocess_images
from vcs.sense.segmentation import median_background, segment
from vcs.world import Imaging, demo_scene, sample


@pytest.fixture(scope="module")
def textured():
    """The 2-link arm on a mottled floor, and its camera model from 400 sightings."""
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    s = sample(scene, 400, seed=0, progress=False)
    model = CameraModel.from_sightings(s.images, segment(s.images), median_background(s.images))
    return scene, model


# -- the camera's imaging ----------------------------------------------------------------------


def test_ideal_imaging_draws_the_same_noise_as_before():
    # Sightings sampled before Imaging existed must not change: the ideal camera's noise is
    # drawn exactly as the scene drew it.
    plain = demo_scene("arm2", obstacles=False, noise_std=3.0)
    q = np.array([0.3, -0.4])
    expected = plain.render(q).astype(np.float32)
    expected += np.random.default_rng(5).standard_normal(expected.shape, dtype=np.float32) * 3.0
    expected = np.clip(np.rint(expected), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(plain.observe(q, rng=np.random.default_rng(5)), expected)


def test_imaging_changes_pictures_as_a_camera_does():
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    q = np.array([0.3, -0.4])
    render = scene.render(q).astype(np.float64)
    rng = np.random.default_rng(0)
    dark = scene.seen_with(Imaging(exposure=0.8)).observe(q, rng=rng).astype(np.float64)
    assert np.allclose(dark, np.clip(np.rint(0.8 * render), 0, 255), atol=0.51)
    wb = scene.seen_with(Imaging(white_balance=(1.1, 1.0, 0.85))).observe(q, rng=rng)
    assert np.allclose(wb[..., 2], np.rint(0.85 * render[..., 2]), atol=0.51)
    shifted = scene.seen_with(Imaging(shift=(2.0, 0.0))).observe(q, rng=rng)
    np.testing.assert_array_equal(shifted[:, 2:], render[:, :-2].astype(np.uint8))
    jpeg = scene.seen_with(Imaging(jpeg_quality=70)).observe(q, rng=rng).astype(np.float64)
    assert 0.3 < np.abs(jpeg - render).mean() < 5.0
    arm = scene.seen_with(Imaging(distractors=1.0)).observe(q, rng=rng).astype(np.float64)
    changed = np.abs(arm - render).max(axis=2) > 40
    assert changed.mean() > 0.02  # a forearm a tenth of the view wide
    drift = scene.seen_with(Imaging(exposure_drift=0.2))
    means = [drift.observe(q, rng=rng).mean() for _ in range(20)]
    assert 0.05 < np.ptp(means) / render.mean() <= 0.4


@pytest.mark.parametrize(
    "bad",
    [
        {"exposure": 0.0},
        {"exposure_drift": 1.0},
        {"white_balance": (1.0, 1.0)},
        {"jpeg_quality": 0},
        {"distractors": 1.5},
        {"jitter": -1.0},
        {"rotation": float("nan")},
    ],
)
def test_imaging_refuses_impossible_cameras(bad):
    with pytest.raises(InputError):
        Imaging(**bad)


def test_seen_with_refuses_what_is_not_imaging():
    with pytest.raises(InputError, match="Imaging"):
        demo_scene("arm2").seen_with({"exposure": 0.8})  # type: ignore[arg-type]


# -- the camera model --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "imaging",
    [
        Imaging(exposure=0.8),
        Imaging(exposure=1.2),
        Imaging(white_balance=(1.1, 1.0, 0.85)),
        Imaging(shift=(1.0, 0.0)),
        Imaging(shift=(-1.5, 2.0)),
        Imaging(shift=(5.0, 0.0)),
        Imaging(rotation=2.0),
        Imaging(exposure=0.85, shift=(0.0, -2.0)),
    ],
    ids=lambda i: repr(i)[8:50],
)
def test_correction_brings_the_picture_back_to_the_render(textured, imaging):
    scene, model = textured
    assert model.registrable and model.turn_registrable
    q = np.array([0.9, 1.1])
    render = scene.render(q).astype(np.float64)
    seen = scene.seen_with(imaging).observe(q, rng=np.random.default_rng(0))
    fix = model.correct(seen)
    assert fix.problem is None
    # Within a twentieth of a pixel and a twentieth of a degree (measured: 5 px reads 5.001,
    # -0.006 and 0.008 degrees, once the light is fit at each warp; before, fit on the
    # unaligned picture, 5.24, 0.28 and -0.53).
    np.testing.assert_allclose(fix.shift, imaging.shift, atol=0.05)
    assert fix.rotation == pytest.approx(imaging.rotation, abs=0.05)
    gains = imaging.exposure * np.asarray(imaging.white_balance)
    np.testing.assert_allclose(fix.gain, gains, rtol=0.03)
    # Away from the border the camera no longer sees, the corrected picture is the render.
    margin = 8
    inner = (slice(margin, -margin), slice(margin, -margin))
    before = np.abs(seen.astype(np.float64) - render)[inner].mean()
    after = np.abs(fix.image.astype(np.float64) - render)[inner].mean()
    assert after < 2.0 and after < 0.6 * before


def test_the_strip_a_moved_camera_no_longer_sees_is_the_floor_where_the_robot_never_goes(
    textured,
):
    scene, model = textured
    q = np.array([0.9, 1.1])
    fix = model.correct(scene.seen_with(Imaging(shift=(5.0, 0.0))).observe(q))
    render = scene.render(q)
    strip = np.zeros(render.shape[:2], bool)
    strip[:, -5:] = True
    floor = strip & model.floor
    assert floor.sum() > 50
    # Filled from the sightings' background, which is what the render shows there.
    assert np.abs(fix.image[floor].astype(int) - render[floor]).max() <= 2


def test_channels_clipped_by_brighter_light_are_read_as_the_sightings_colour():
    # The built-in arm's red (220) saturates under 20% more light: 255 / 1.2 = 212 is only a
    # bound; the sightings' palette says what it was.
    scene = demo_scene("arm2", obstacles=False)
    s = sample(scene, 300, seed=0, progress=False)
    model = CameraModel.from_sightings(s.images, segment(s.images), median_background(s.images))
    q = np.array([0.4, -0.8])
    render = scene.render(q)
    bright = scene.seen_with(Imaging(exposure=1.2)).observe(q)
    clipped = (bright == 255).any(axis=2)
    assert clipped.sum() > 20
    fix = model.correct(bright)
    np.testing.assert_allclose(fix.gain, 1.2, rtol=0.01)
    error = np.abs(fix.image.astype(int) - render.astype(int))
    # The bound alone is 8 grey levels short; an antialiased rim pixel may take a neighbour
    # colour of the palette.
    assert error[clipped].max() <= 4 and error[clipped].mean() < 0.5, error[clipped]
    assert np.percentile(error, 99) <= 1


def test_correction_measures_the_pictures_own_noise(textured):
    scene, model = textured
    noisy = copy.copy(scene)
    noisy.noise_std = 5.0
    fix = model.correct(noisy.observe(np.array([0.2, 0.3]), rng=np.random.default_rng(1)))
    assert fix.noise_std == pytest.approx(5.0, rel=0.1)
    assert model.noise_std == 0.0  # the sightings were noise-free


def test_a_camera_moved_too_far_is_named_in_one_line(textured):
    scene, model = textured
    fix = model.correct(scene.seen_with(Imaging(shift=(9.0, 0.0))).observe(np.array([0.2, 0.3])))
    assert fix.problem is not None and "\n" not in fix.problem
    assert fix.problem.startswith("the camera moved")
    assert "vcs.refit" in fix.problem


def test_something_new_in_view_is_named_with_its_place(textured):
    scene, model = textured
    q = np.array([0.2, 0.3])
    picture = scene.observe(q).copy()
    ys, xs = np.nonzero(model.floor)
    # A dark object where the robot never goes: a cup left on the floor.
    y, x = ys[len(ys) // 3], xs[len(xs) // 3]
    picture[max(0, y - 3) : y + 3, max(0, x - 3) : x + 3] = (20, 20, 160)
    fix = model.correct(picture)
    assert fix.problem is not None and fix.problem.startswith("something new is in view")
    assert f"(x {x}" in fix.problem or f"(x {x - 1}" in fix.problem or "px about" in fix.problem
    # The same picture with the object declared known is fine.
    known = np.zeros(model.floor.shape, bool)
    known[max(0, y - 5) : y + 5, max(0, x - 5) : x + 5] = True
    assert model.correct(picture, ignore=known).problem is None


def test_light_changed_in_part_of_the_scene(textured):
    scene, model = textured
    picture = scene.observe(np.array([0.2, 0.3])).astype(np.float64)
    shade = np.zeros(model.floor.shape, bool)
    shade[:, :20] = True  # a shadow across the left third
    picture[shade] *= 0.55
    fix = model.correct(np.clip(np.rint(picture), 0, 255).astype(np.uint8))
    # Refused in one line. (The shadow's edge also throws the registration, which then
    # names the change only as broadly as "the camera moved or the scene changed".)
    assert fix.problem is not None and "\n" not in fix.problem
    assert fix.problem.startswith(("the light changed in part", "the camera moved or the scene"))


def test_a_plain_floor_cannot_show_a_nudge():
    # The built-in arm's floor is one colour and its first link sweeps its base: no still
    # pixel has texture, so no shift is read (rather than a wrong one).
    scene = demo_scene("arm2", obstacles=False)
    s = sample(scene, 300, seed=0, progress=False)
    model = CameraModel.from_sightings(s.images, segment(s.images), median_background(s.images))
    assert not model.registrable
    fix = model.correct(
        scene.seen_with(Imaging(shift=(1.0, 0.0), exposure=0.8)).observe([0.1, 0.2])
    )
    np.testing.assert_array_equal(fix.shift, [0.0, 0.0])
    np.testing.assert_allclose(fix.gain, 0.8, rtol=0.01)


def test_noise_energy_matches_noise_through_the_features():
    shape = (64, 64, 3)
    rng = np.random.default_rng(0)
    noise = rng.standard_normal((400, *shape)) * 10.0  # grey levels
    grey = np.full((400, *shape), 128.0)
    feats = preprocess_images(grey + noise, 0.09) - preprocess_images(grey, 0.09)
    # preprocess scales only uint8 by 1/255: do it here for the float stack.
    norms = np.sum((feats / 255.0) ** 2, axis=1) / 10.0**2
    assert feature_noise_energy(shape, 0.09) == pytest.approx(norms.mean(), rel=0.05)
    assert feature_noise_energy(shape, 0.09, quantile=0.99) == pytest.approx(
        np.quantile(norms, 0.99), rel=0.15
    )


# -- visual querying through the camera model -----------------------------------------------


@pytest.fixture(scope="module")
def arm_irep():
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    s = sample(scene, 1500, seed=0, progress=False)
    return scene, vcs.discover(s.images, s.q, progress=False, joint_names=s.joint_names)


@pytest.mark.parametrize(
    ("imaging", "noise"),
    [
        (Imaging(exposure=0.8), 0.0),
        (Imaging(exposure=1.2), 0.0),
        (Imaging(white_balance=(1.1, 1.0, 0.85)), 0.0),
        (Imaging(), 5.0),
        (Imaging(shift=(1.0, 0.0)), 0.0),
        (Imaging(shift=(1.4, 1.4)), 0.0),
        (Imaging(shift=(5.0, 0.0)), 0.0),
        (Imaging(rotation=2.0), 0.0),
        (Imaging(jpeg_quality=70), 0.0),
        (Imaging(exposure=0.85, jpeg_quality=75), 4.0),
    ],
    ids=[
        "darker",
        "brighter",
        "white balance",
        "noise 5",
        "shift 1",
        "shift 2",
        "shift 5",
        "turn 2",
        "jpeg 70",
        "darker, noise 4, jpeg 75",
    ],
)
def test_query_under_a_changed_camera_is_as_good_as_clean(arm_irep, imaging, noise):
    scene, irep = arm_irep
    q = scene.robot.sample_q(np.random.default_rng(1), 60)
    clean = irep.query_many(np.stack([scene.render(x) for x in q]))
    seen = copy.copy(scene.seen_with(imaging))
    seen.noise_std = noise
    gen = np.random.default_rng(2)
    pictures = np.stack([seen.observe(x, rng=gen) for x in q])
    span = np.ptp(irep.q, axis=0)

    def error(batch):
        return np.sqrt(np.mean((batch.q - q) ** 2, axis=0)) / span

    before = irep.query_many(pictures, correct=False)
    after = irep.query_many(pictures)
    assert after.known.mean() >= 0.95
    assert np.all(error(after) <= 1.5 * error(clean) + 0.002)
    # Without the camera model the same pictures were refused or located worse.
    assert before.known.mean() < 0.5 or np.any(error(before) > 2 * error(after))


def test_a_query_from_a_moved_camera_is_unknown_and_says_why(arm_irep):
    scene, irep = arm_irep
    picture = scene.seen_with(Imaging(shift=(9.0, 3.0))).observe(np.array([0.3, 0.2]))
    result = irep.query(picture)
    assert not result.known
    assert result.camera is not None and result.camera.startswith("the camera moved")
