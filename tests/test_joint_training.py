"""Maps trained together (vcs.maps.joint_training) against maps trained one by one."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vcs.errors import InputError
from vcs.maps.joint_training import can_fit_jointly, fit_jointly
from vcs.maps.sensorimotor import SensorimotorMap


def _forward(q: np.ndarray) -> np.ndarray:
    """A smooth 3 -> 2 map, as q -> v of a 3-joint robot with a 2-D VCS."""
    return np.column_stack([np.sin(q[:, 0]) + 0.5 * q[:, 1], np.cos(q[:, 1]) * q[:, 2]])


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, size=(900, 3))
    return q, _forward(q)


def _maps(n: int = 2, **kw) -> list[SensorimotorMap]:
    params = dict(max_epochs=150, patience=20, random_state=1) | kw
    return [SensorimotorMap(**params) for _ in range(n)]


def test_maps_trained_together_are_as_accurate_as_alone(data):
    """A 3 -> 2 map and a 2 -> 3 map (padded to a common width) trained in one loop reach
    held-out errors within 1.5x of the same maps trained alone, on fresh samples too; each
    keeps its own split, standardisation and early stopping."""
    q, v = data
    together = fit_jointly(_maps(), [q, v[:, :2]], [v, q])
    alone = [_maps(1)[0].fit(q, v), _maps(1)[0].fit(v[:, :2], q)]
    rng = np.random.default_rng(9)
    q_new = rng.uniform(-1, 1, size=(300, 3))
    truth = _forward(q_new)
    for joint, single in zip(together, alone, strict=True):
        assert np.all(joint.validation_rmse_ <= 1.5 * single.validation_rmse_ + 1e-4)
        assert joint.n_features_in_ == single.n_features_in_
        assert joint.n_outputs_ == single.n_outputs_
        np.testing.assert_array_equal(joint.x_mean_, single.x_mean_)
        assert len(joint.history_["val_loss"]) == joint.n_epochs_
        best = int(np.argmin(joint.history_["val_loss"]))
        assert joint.best_epoch_ == best
    err = together[0].predict(q_new) - truth
    assert np.sqrt(np.mean(err**2)) < 0.05
    # The reported error is that of the restored best weights on the validation split.
    order = np.random.default_rng(1).permutation(len(q))
    val = order[: round(0.2 * len(q))]
    rmse = np.sqrt(np.mean((together[0].predict(q[val]) - v[val]) ** 2, axis=0))
    np.testing.assert_allclose(together[0].validation_rmse_, rmse, rtol=1e-6)


def test_a_map_that_stops_early_keeps_its_best_weights(data):
    """With little patience one map stops before the other: its epochs, history and weights
    end at its own stop, while the other trains on."""
    q, v = data
    noise = np.random.default_rng(0).normal(size=(len(q), 2))
    quick, slow = fit_jointly(
        _maps(max_epochs=120, patience=5), [q, q], [noise, v]
    )  # noise: nothing to learn, it stops at once
    assert quick.n_epochs_ < slow.n_epochs_ <= 120
    assert len(quick.history_["val_loss"]) == quick.n_epochs_
    assert quick.n_epochs_ - 1 - quick.best_epoch_ == 5


def test_progress_is_reported_per_map(data):
    q, v = data
    seen: list[tuple[int, int]] = []
    maps = fit_jointly(
        _maps(max_epochs=7, patience=None),
        [q, v],
        [v, q],
        on_epoch=lambda i, epoch, max_epochs, rmse: seen.append((i, epoch)),
    )
    assert sorted(seen) == [(i, e) for i in range(2) for e in range(7)]
    assert [m.n_epochs_ for m in maps] == [7, 7]


def test_maps_that_differ_are_fitted_one_by_one(data):
    q, v = data
    maps = [SensorimotorMap(hidden=(16,), max_epochs=5), SensorimotorMap(max_epochs=5)]
    assert not can_fit_jointly(maps)
    fitted = fit_jointly(maps, [q, v], [v, q])
    assert [m.n_epochs_ for m in fitted] == [5, 5]
    assert [
        tuple(lin.out_features for lin in m.model_ if isinstance(lin, torch.nn.Linear))
        for m in fitted
    ] == [(16, 2), (64, 64, 3)]


def test_bad_input_is_refused(data):
    q, v = data
    with pytest.raises(InputError, match="same rows"):
        fit_jointly(_maps(), [q, v[:-1]], [v, q])
    with pytest.raises(InputError, match="as many"):
        fit_jointly(_maps(), [q], [v, q])
    with pytest.raises(InputError):
        fit_jointly(_maps(), [q, np.full_like(v, np.nan)], [v, q])
