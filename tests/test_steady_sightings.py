"""Sightings a real camera took, brought back to one camera before discovery.

The references are the renders: a corrected sighting is compared with the noise-free render
of its pose, a found nudge with the one the camera was given, and the frames set aside with
those a forearm was painted into.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

import vcs
from vcs.irep.steady_sightings import steady_sightings
from vcs.world import Imaging, demo_scene, sample


def _camera(scene, imaging: Imaging, noise_std: float = 0.0):
    seen = copy.copy(scene.seen_with(imaging))
    seen.noise_std = noise_std
    return seen


def _with_forearms(scene, q, every: int, seed: int):
    """Clean renders of ``q`` with a forearm painted into every ``every``-th: the pictures
    and the indices that hold one."""
    arm = Imaging(distractors=1.0)
    rng = np.random.default_rng(seed)
    images, painted = [], []
    for i, qi in enumerate(q):
        img = scene.render(qi)
        if i % every == 0:
            out = img.astype(np.float32)
            arm.distract(out, rng)
            img = np.clip(np.rint(out), 0, 255).astype(np.uint8)
            painted.append(i)
        images.append(img)
    return np.stack(images), np.asarray(painted)


@pytest.mark.parametrize("name", ["arm2", "arm3"])
def test_rendered_sightings_pass_unchanged(name):
    s = sample(demo_scene(name, obstacles=False), 1200, seed=0, progress=False)
    steady = steady_sightings(s.images, s.q)
    assert not steady.changed, steady.summary()
    np.testing.assert_array_equal(steady.images, s.images)
    np.testing.assert_array_equal(steady.kept, np.arange(len(s.q)))


def test_drifting_light_is_undone_against_the_renders():
    scene = demo_scene("arm2", obstacles=False)
    s = sample(_camera(scene, Imaging(exposure_drift=0.2)), 600, seed=0, progress=False)

    def light(images, q):
        # Each picture's gain against the render of its pose, per channel.
        out = []
        for im, qi in zip(images, q, strict=True):
            render = scene.render(qi).astype(float)
            lit = render > 30
            out.append(
                [np.median(im[..., c][lit[..., c]] / render[..., c][lit[..., c]]) for c in range(3)]
            )
        return np.asarray(out)

    steady = steady_sightings(s.images, s.q)
    assert steady.n_dropped == 0
    before, after = light(s.images, s.q), light(steady.images, s.q[steady.kept])
    # The gains found are the camera's, up to the sightings' typical light.
    np.testing.assert_allclose(
        steady.gains / np.median(steady.gains, 0), before / np.median(before, 0), atol=0.01
    )
    # One light for all once corrected (rounding to grey levels leaves half a level in 200).
    assert np.ptp(before, axis=0).min() > 0.3
    assert np.ptp(after, axis=0).max() < 0.01, np.ptp(after, axis=0)


def test_frames_with_a_forearm_are_dropped_and_no_others():
    scene = demo_scene("arm2", obstacles=False)
    q = scene.robot.sample_q(np.random.default_rng(0), 1500)
    images, painted = _with_forearms(scene, q, every=50, seed=3)
    # The forearm shows in a frame when it covers pixels the render does not already have.
    visible = [
        i
        for i in painted
        if (np.abs(images[i].astype(int) - scene.render(q[i])).max(axis=2) > 12).mean() > 0.03
    ]
    steady = steady_sightings(images, q)
    dropped = np.concatenate(list(steady.dropped.values()))
    assert set(dropped) <= set(painted), sorted(set(dropped) - set(painted))
    assert len(set(visible) - set(dropped)) <= 0.1 * len(visible), (visible, dropped)
    assert len(steady.kept) == len(q) - len(dropped)
    assert f"{len(dropped)} dropped" in steady.summary()


def test_a_jittering_camera_is_registered_on_a_textured_floor():
    scene = demo_scene("arm2", obstacles=False, floor_texture=12.0)
    rng = np.random.default_rng(0)
    q = scene.robot.sample_q(rng, 400)
    shifts = rng.uniform(-1.0, 1.0, size=(len(q), 2))
    images = np.stack(
        [
            scene.seen_with(Imaging(shift=tuple(d))).observe(qi, rng=rng)
            for qi, d in zip(q, shifts, strict=True)
        ]
    )
    steady = steady_sightings(images, q)
    found = steady.shifts[steady.kept]
    # The background is the median of the nudged pictures, itself off by their median nudge.
    off = np.median(shifts[steady.kept] - found, axis=0)
    err = np.hypot(*(shifts[steady.kept] - found - off).T)
    assert np.percentile(err, 95) < 0.2, np.percentile(err, [50, 95, 100])


def test_discover_on_a_real_cameras_sightings():
    # The target: drift +-20%, noise 5, JPEG 70, 2% forearms: the DOF right, the
    # frames with a forearm dropped and counted, held-out pictures located within 2%.
    clean = demo_scene("arm2", obstacles=False)
    camera = _camera(
        clean, Imaging(exposure_drift=0.2, jpeg_quality=70, distractors=0.02), noise_std=5.0
    )
    s = sample(camera, 1500, seed=0, progress=False)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        irep = vcs.discover(s.images, s.q, progress=False)
    notes = [str(w.message) for w in said if issubclass(w.category, vcs.SightingsWarning)]
    assert len(notes) == 1 and "light corrected" in notes[0] and "dropped" in notes[0], notes
    # JPEG's blocks at the links' edges make the pictures read one dimension high; the
    # commands bound it (and the DofWarning says so).
    assert irep.dof == 2
    assert irep.n_sightings < 1500 and irep.sightings_note is not None
    test_q = clean.robot.sample_q(np.random.default_rng(1), 150)
    gen = np.random.default_rng(2)
    test = np.stack(
        [
            _camera(clean, Imaging(exposure_drift=0.2, jpeg_quality=70), 5.0).observe(
                q, "robot", gen
            )
            for q in test_q
        ]
    )
    res = irep.query_many(test)
    assert res.known.mean() >= 0.95
    err = 100 * np.sqrt(np.mean((res.q - test_q) ** 2, axis=0)) / np.ptp(s.q, axis=0)
    assert np.all(err < 2.0), err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        as_given = vcs.discover(s.images, s.q, progress=False, sightings_camera="never")
    assert as_given.sightings_note is None and as_given.n_sightings == 1500


def test_the_note_is_kept_in_the_file(tmp_path):
    clean = demo_scene("arm2", obstacles=False)
    s = sample(_camera(clean, Imaging(exposure_drift=0.15)), 400, seed=0, progress=False)
    with pytest.warns(vcs.SightingsWarning):
        irep = vcs.discover(s.images, s.q, progress=False, max_epochs=5, picture_model="never")
    loaded = vcs.IRepresentation.load(irep.save(tmp_path / "irep.vcs"))
    assert loaded.sightings_note == irep.sightings_note
    assert loaded.settings.sightings_camera == "auto"
