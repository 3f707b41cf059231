"""Figure 6: learning q from images versus from the VCS, and the learner-free yardstick."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_robots as robots

from vcs.errors import InputError
from vcs.maps.figure6 import figure6, local_linear_rmse
from vcs.maps.joint_training import fit_jointly
from vcs.maps.sensorimotor import SensorimotorMap


@pytest.fixture(scope="module")
def disk():
    images, q = robots.disk_robot(400, res=24, seed=3)
    return (255 * images).astype(np.uint8), q


def test_local_linear_rmse_is_zero_for_an_affine_vcs_and_the_noise_otherwise():
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, size=(3000, 2))
    A = np.array([[2.0, 0.5], [-0.3, 1.5]])
    v = q @ A.T + 7.0
    train, test = slice(0, 2500), slice(2500, None)
    assert local_linear_rmse(v[train], q[train], v[test], q[test]) < 1e-10
    # Noise of std s on an isometric v is an error of about s in q: the yardstick reads the
    # noise of the VCS in the units of q.
    s = 0.01
    noisy = q + rng.normal(scale=s, size=q.shape)
    got = local_linear_rmse(noisy[train], q[train], noisy[test], q[test])
    assert 0.8 * s < got < 1.6 * s, got


def test_v_that_is_q_beats_the_pixels_and_rates_are_chosen_on_validation(disk):
    images, q = disk
    # A step of 30 wrecks Adam on either input: the choice must never fall on it.
    r = figure6(
        images,
        q,
        q,
        epochs=100,
        learning_rates=(30.0, 3e-3, 3e-2),
        batch_sizes=(128,),
        random_state=1,
    )
    assert r.image_learning_rate != 30.0 and r.vcs_learning_rate != 30.0
    assert r.vcs_rmse < r.image_rmse and r.ratio == pytest.approx(r.image_rmse / r.vcs_rmse)
    assert r.image_curve.shape == r.vcs_curve.shape == (100,)
    assert r.n_train + r.n_test == len(q) and r.n_test == 80
    assert len(r.test_index) == r.n_test and len(r.train_index) == r.n_train
    assert np.array_equal(np.sort(np.concatenate([r.train_index, r.test_index])), np.arange(len(q)))
    assert r.vcs_local_rmse < 1e-10  # v is q itself
    np.testing.assert_allclose(r.joint_range, np.ptp(q, axis=0))
    # The final errors are the per-joint errors combined.
    assert r.vcs_rmse == pytest.approx(np.sqrt(np.mean(r.vcs_rmse_per_joint**2)))


@pytest.mark.parametrize("scale", ["shared", "per_input"])
def test_the_image_learner_is_the_map_it_is_said_to_be(disk, scale):
    images, q = disk
    r = figure6(
        images,
        q,
        q,
        epochs=12,
        learning_rates=(3e-3,),
        batch_sizes=(64,),
        random_state=2,
        image_input_scale=scale,
    )
    assert r.image_input_scale == scale
    assert r.image_batch_size == r.vcs_batch_size == 64
    pixels = images.reshape(len(images), -1) / 255.0
    train, test = r.train_index, r.test_index
    # Trained as figure6 trains its learners: through the stacked trainer.
    (by_hand,) = fit_jointly(
        [
            SensorimotorMap(
                max_epochs=12,
                patience=None,
                batch_size=64,
                learning_rate=3e-3,
                input_scale=scale,
                random_state=2,
            )
        ],
        [pixels[train]],
        [q[train]],
    )
    err = by_hand.predict(pixels[test]) - q[test]
    assert r.image_rmse == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-6)
    if scale == "shared":
        assert np.ptp(by_hand.x_scale_) == 0


def test_each_learner_keeps_the_step_and_batch_with_its_lowest_validation_error(disk):
    images, q = disk
    rates, batches = (3e-3, 3e-2), (16, 128)
    r = figure6(images, q, q, epochs=15, learning_rates=rates, batch_sizes=batches, random_state=4)
    pixels = images.reshape(len(images), -1) / 255.0
    train = r.train_index
    for X, scale, chosen in (
        (pixels, "shared", (r.image_learning_rate, r.image_batch_size)),
        (q, "per_input", (r.vcs_learning_rate, r.vcs_batch_size)),
    ):
        validation = {
            (rate, batch): np.mean(
                SensorimotorMap(
                    max_epochs=15,
                    patience=None,
                    batch_size=batch,
                    learning_rate=rate,
                    input_scale=scale,
                    random_state=4,
                )
                .fit(X[train], q[train])
                .validation_rmse_
                ** 2
            )
            for rate in rates
            for batch in batches
        }
        assert chosen == min(validation, key=validation.__getitem__)


def test_each_learner_given_its_chosen_step_alone_learns_exactly_what_it_did_in_the_grid(disk):
    """The demo gives each learner only the step it chooses: the learners it keeps are the
    very networks the whole grid kept (same seeds, trained apart), so figure 6 is unchanged."""
    images, q = disk
    grid = figure6(images, q, q, epochs=20, learning_rates=(3e-4, 3e-2), batch_sizes=(128,))
    alone = figure6(
        images,
        q,
        q,
        epochs=20,
        learning_rates={"image": (grid.image_learning_rate,), "vcs": (grid.vcs_learning_rate,)},
        batch_sizes=(128,),
    )
    assert alone.image_rmse == grid.image_rmse
    np.testing.assert_array_equal(alone.image_curve, grid.image_curve)
    # The v learners of one batch size train stacked in one batched product, so the one
    # alone rounds differently in the last bits.
    np.testing.assert_allclose(alone.vcs_rmse_per_joint, grid.vcs_rmse_per_joint, rtol=1e-4)


def test_bad_arguments_are_named(disk):
    images, q = disk
    with pytest.raises(InputError, match="one row each"):
        figure6(images, q[:-1], q, epochs=1)
    with pytest.raises(InputError, match="test_fraction"):
        figure6(images, q, q, epochs=1, test_fraction=1.0)
    with pytest.raises(InputError, match="learning_rates"):
        figure6(images, q, q, epochs=1, learning_rates=())
    with pytest.raises(InputError, match="learning_rates"):
        figure6(images, q, q, epochs=1, learning_rates=(-1.0,))
    with pytest.raises(InputError, match="learning_rates must be a finite number > 0"):
        figure6(images, q, q, epochs=1, learning_rates=(1e-3, np.nan))
    with pytest.raises(InputError, match="'image' and 'vcs'"):
        figure6(images, q, q, epochs=1, learning_rates={"image": (1e-3,)})
    with pytest.raises(InputError, match=r"step size \(vcs\)"):
        figure6(images, q, q, epochs=1, learning_rates={"image": (1e-3,), "vcs": ()})
    for bad in ((), (0,), (2.5,), (True,)):
        with pytest.raises(InputError, match="batch_sizes"):
            figure6(images, q, q, epochs=1, batch_sizes=bad)
    with pytest.raises(InputError, match="image_input_scale"):
        figure6(images, q, q, epochs=1, image_input_scale="per_pixel")
