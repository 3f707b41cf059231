"""The sensorimotor maps: torch MLPs trained with standardisation and early stopping."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vcs.errors import InputError, NotFittedError
from vcs.maps.sensorimotor import SensorimotorMap, _build_mlp, pick_device


def _smooth(q: np.ndarray) -> np.ndarray:
    """A smooth, non-linear, invertible map of [-1, 1]^2 (its Jacobian determinant is at
    least 1 - 0.36), with a large offset and scale, like Isomap's v."""
    v = np.column_stack([q[:, 0] + 0.3 * np.sin(2 * q[:, 1]), q[:, 1] + 0.3 * q[:, 0] ** 2])
    return 300.0 * v + 1000.0


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, size=(1200, 2))
    q_test = rng.uniform(-1, 1, size=(300, 2))
    return q, _smooth(q), q_test, _smooth(q_test)


@pytest.fixture(scope="module")
def fitted(data):
    q, v, *_ = data
    return SensorimotorMap(max_epochs=300, patience=40).fit(q, v)


def test_held_out_error_is_small_in_output_units(fitted, data):
    _, v, q_test, v_test = data
    span = v.max(axis=0) - v.min(axis=0)
    rmse = np.sqrt(np.mean((fitted.predict(q_test) - v_test) ** 2, axis=0))
    assert np.all(rmse < 0.01 * span), rmse / span
    # The reported validation error is in the same (output) units and of the same size.
    assert fitted.validation_rmse_.shape == (2,)
    assert np.all(fitted.validation_rmse_ < 0.01 * span)
    assert np.all(fitted.validation_rmse_ > 0.2 * rmse)


def test_inverse_direction_recovers_q(data):
    q, v, q_test, v_test = data
    inv = SensorimotorMap(max_epochs=300, patience=40).fit(v, q)
    rmse = np.sqrt(np.mean((inv.predict(v_test) - q_test) ** 2, axis=0))
    assert np.all(rmse < 0.02 * 2.0), rmse  # q spans 2


def test_training_is_deterministic_for_a_seed(data):
    q, v, q_test, _ = data
    a = SensorimotorMap(max_epochs=20, random_state=3).fit(q[:300], v[:300])
    b = SensorimotorMap(max_epochs=20, random_state=3).fit(q[:300], v[:300])
    c = SensorimotorMap(max_epochs=20, random_state=4).fit(q[:300], v[:300])
    np.testing.assert_array_equal(a.predict(q_test), b.predict(q_test))
    assert a.history_ == b.history_
    assert not np.array_equal(a.predict(q_test), c.predict(q_test))


def test_fit_leaves_the_global_torch_rng_alone(data):
    q, v, *_ = data
    torch.manual_seed(123)
    want = torch.rand(3)
    torch.manual_seed(123)
    SensorimotorMap(max_epochs=2).fit(q[:100], v[:100])
    assert torch.equal(torch.rand(3), want)


def test_early_stopping_restores_the_best_epoch():
    # Few noisy samples and a wide net: the validation loss turns up while training goes on.
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, size=(60, 1))
    y = np.sin(3 * x) + rng.normal(scale=0.3, size=x.shape)
    m = SensorimotorMap(
        hidden=(256, 256), max_epochs=2000, patience=30, learning_rate=1e-2, batch_size=16
    ).fit(x, y)
    h = m.history_
    assert m.n_epochs_ < 2000
    assert m.n_epochs_ == m.best_epoch_ + 30 + 1
    assert m.best_epoch_ == int(np.argmin(h["val_loss"]))
    # The kept weights are those of the best epoch: their validation error is the minimum.
    assert float(m.validation_rmse_[0]) == pytest.approx(min(h["val_rmse"]), rel=1e-4)
    assert h["val_loss"][-1] > min(h["val_loss"])


def test_standardisation_makes_scale_irrelevant(data):
    q, v, q_test, _ = data
    a = SensorimotorMap(max_epochs=30).fit(q[:400], v[:400])
    b = SensorimotorMap(max_epochs=30).fit(1e4 * q[:400] - 5, 1e-3 * v[:400])
    np.testing.assert_allclose(
        1e3 * b.predict(1e4 * q_test - 5), a.predict(q_test), rtol=1e-3, atol=1e-2
    )


def test_shared_input_scale_keeps_a_seldom_lit_pixel_in_range():
    rng = np.random.default_rng(1)
    n = 400
    X = rng.uniform(0.0, 1.0, size=(n, 6))
    # The seed-0 split holds out order[:80] for validation; light column 0 in one training
    # sample only, as a pixel the robot covers in one pose of hundreds.
    train = np.random.default_rng(0).permutation(n)[80:]
    X[:, 0] = 0.0
    X[train[0], 0] = 1.0
    y = 2.0 * X[:, 1:2] - X[:, 2:3]
    per_input = SensorimotorMap(max_epochs=2).fit(X, y)
    shared = SensorimotorMap(max_epochs=2, input_scale="shared").fit(X, y)
    np.testing.assert_allclose(per_input.x_mean_, X[train].mean(axis=0))
    np.testing.assert_allclose(per_input.x_scale_, X[train].std(axis=0))
    root_mean_variance = np.sqrt(np.mean(X[train].var(axis=0)))
    np.testing.assert_allclose(shared.x_scale_, np.full(6, root_mean_variance))
    lit = X[train[0]]
    # Scaled by its own spread the lit pixel stands sqrt(n_train - 1) deviations out, far
    # beyond where tanh units respond; under the shared scale it stays within a few.
    assert ((lit - per_input.x_mean_) / per_input.x_scale_)[0] > 17
    assert ((lit - shared.x_mean_) / shared.x_scale_)[0] < 5


def test_shared_input_scale_ignores_a_common_unit_and_survives_a_round_trip(data):
    q, v, q_test, _ = data
    a = SensorimotorMap(max_epochs=30, input_scale="shared").fit(q[:400], v[:400])
    b = SensorimotorMap(max_epochs=30, input_scale="shared").fit(1e3 * q[:400], v[:400])
    np.testing.assert_allclose(b.predict(1e3 * q_test), a.predict(q_test), rtol=1e-4, atol=1e-2)
    config, arrays = a.to_arrays()
    back = SensorimotorMap.from_arrays(config, arrays)
    assert back.input_scale == "shared"
    np.testing.assert_array_equal(back.predict(q_test), a.predict(q_test))
    # Files written before the setting existed still load: their maps scaled per input.
    del config["params"]["input_scale"]
    assert SensorimotorMap.from_arrays(config, arrays).input_scale == "per_input"


def test_initial_biases_are_drawn_like_the_weights():
    # Zero biases would put every first-layer boundary through the centre of the inputs;
    # torch's default draws them uniform in +-1/sqrt(fan_in), as the weights.
    model = _build_mlp(2, (64, 64), 2, "tanh", torch.Generator().manual_seed(0))
    for layer in (m for m in model if isinstance(m, torch.nn.Linear)):
        bound = 1.0 / np.sqrt(layer.in_features)
        for values in (layer.weight.detach().numpy(), layer.bias.detach().numpy()):
            assert np.abs(values).max() <= bound
            assert np.abs(values).max() > 0.7 * bound  # spread over the interval, not zero
    again = _build_mlp(2, (64, 64), 2, "tanh", torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(again[0].bias.detach().numpy(), model[0].bias.detach().numpy())


def test_plain_array_round_trip(fitted, data):
    _, _, q_test, _ = data
    config, arrays = fitted.to_arrays()
    assert all(isinstance(a, np.ndarray) and a.dtype.kind == "f" for a in arrays.values())
    assert {k: a.shape for k, a in arrays.items()} == SensorimotorMap.array_shapes(config)
    back = SensorimotorMap.from_arrays(config, arrays)
    np.testing.assert_array_equal(back.predict(q_test), fitted.predict(q_test))
    np.testing.assert_array_equal(back.validation_rmse_, fitted.validation_rmse_)
    bad = dict(arrays, **{"layer1.weight": arrays["layer1.weight"][:, :3]})
    with pytest.raises(InputError, match="layer1.weight"):
        SensorimotorMap.from_arrays(config, bad)


def test_eval_set_records_a_convergence_curve(data):
    q, v, q_test, v_test = data
    m = SensorimotorMap(max_epochs=15, patience=None).fit(
        q[:300], v[:300], eval_set=(q_test, v_test)
    )
    assert len(m.history_["eval_rmse"]) == m.n_epochs_ == 15
    assert m.history_["eval_rmse"][-1] < m.history_["eval_rmse"][0]


def test_no_validation_split_trains_on_everything(data):
    q, v, *_ = data
    m = SensorimotorMap(max_epochs=5, validation_fraction=0.0).fit(q[:50], v[:50])
    assert m.n_epochs_ == 5 and np.isnan(m.validation_rmse_).all()


def test_device_defaults_to_cuda_when_present():
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert pick_device(None).type == want
    assert pick_device("cpu").type == "cpu"
    with pytest.raises(InputError, match="device"):
        pick_device("no-such-device")


def test_bad_input_is_named(fitted, data):
    q, v, *_ = data
    with pytest.raises(NotFittedError, match="not trained"):
        SensorimotorMap().predict(q)
    with pytest.raises(InputError, match="columns"):
        fitted.predict(np.zeros((3, 5)))
    with pytest.raises(InputError, match="NaN"):
        fitted.predict(np.array([[0.0, np.nan]]))
    with pytest.raises(InputError, match="samples"):
        SensorimotorMap().fit(q[:10], v[:9])
    with pytest.raises(InputError, match="NaN"):
        SensorimotorMap().fit(np.where(q == q[3, 0], np.nan, q), v)
    with pytest.raises(InputError, match="hidden"):
        SensorimotorMap(hidden=(0,)).fit(q, v)
    with pytest.raises(InputError, match="validation_fraction"):
        SensorimotorMap(validation_fraction=1.0).fit(q, v)
    with pytest.raises(InputError, match="activation"):
        SensorimotorMap(activation="sigmoid").fit(q, v)
    # an infinite step used to be accepted and trained without a word; a string or a bool
    # is not a step size either
    for rate in (np.inf, 0.0, -1e-3, "0.01", True):
        with pytest.raises(InputError, match="learning_rate must be a finite number > 0"):
            SensorimotorMap(learning_rate=rate).fit(q, v)
    for decay in (-1.0, np.nan):
        with pytest.raises(InputError, match="weight_decay must be a finite number >= 0"):
            SensorimotorMap(weight_decay=decay).fit(q, v)
    with pytest.raises(InputError, match="at least 2"):
        SensorimotorMap().fit(q[:2], v[:2])
    with pytest.raises(InputError, match="input_scale must be 'per_input' or 'shared'"):
        SensorimotorMap(input_scale="per_pixel").fit(q, v)


def test_a_small_net_trains_on_one_thread_and_reports_each_epoch(data):
    """The per-epoch callback sees every epoch in order, with the held-out error; a q -> v
    net trains on one torch thread (its steps are too small to share), a net on image-sized
    inputs on torch's own, and the caller's thread count is restored either way."""
    q, v, *_ = data
    before = torch.get_num_threads()
    seen: list[tuple[int, int, float, int]] = []

    def on_epoch(epoch: int, max_epochs: int, val_rmse: float) -> None:
        seen.append((epoch, max_epochs, val_rmse, torch.get_num_threads()))

    m = SensorimotorMap(max_epochs=12, patience=None, random_state=0).fit(q, v, on_epoch=on_epoch)
    assert [s[0] for s in seen] == list(range(m.n_epochs_)) == list(range(12))
    assert {s[1] for s in seen} == {12} and {s[3] for s in seen} == {1}
    # The callback's error is the history's, over all outputs.
    np.testing.assert_allclose([s[2] for s in seen], m.history_["val_rmse"])
    assert torch.get_num_threads() == before
    images = np.random.default_rng(0).random((40, 64 * 64 * 3))
    seen.clear()
    SensorimotorMap(max_epochs=2, patience=None).fit(images, q[:40], on_epoch=on_epoch)
    assert {s[3] for s in seen} == {before} and torch.get_num_threads() == before


def test_discover_draws_no_bars_into_a_log(capsys):
    """progress=True draws bars on a terminal only: captured stderr (a pipe) gets none."""
    import vcs
    from vcs.world import demo_scene, sample

    s = sample(demo_scene("disk", obstacles=False), 120, seed=0, progress=False)
    vcs.discover(s.images, s.q, progress=True, max_epochs=3, dof=2)
    assert capsys.readouterr().err == ""


def test_cosine_schedule_runs_its_whole_budget_from_the_rate_to_the_floor():
    """Under ``schedule="cosine"`` the step follows half a cosine to 1e-3 of the start and
    patience does not cut the budget short (noise: nothing to learn, so the plateau
    schedule stops at once)."""
    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(200, 2)), rng.normal(size=(200, 1))
    m = SensorimotorMap(max_epochs=25, patience=3, schedule="cosine", learning_rate=1e-2).fit(X, y)
    lr = np.asarray(m.history_["lr"])
    assert m.n_epochs_ == 25
    assert lr[0] == pytest.approx(1e-2) and lr[-1] == pytest.approx(1e-5)
    assert np.all(np.diff(lr) < 0)
    plateau = SensorimotorMap(max_epochs=25, patience=3, learning_rate=1e-2).fit(X, y)
    assert plateau.n_epochs_ < 25
    with pytest.raises(InputError, match="schedule"):
        SensorimotorMap(schedule="step").fit(X, y)
