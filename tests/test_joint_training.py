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


@pytest.mark.parametrize("activation", ["tanh", "relu", "silu"])
def test_written_out_gradients_are_autograds(data, activation):
    """The stacked trainer's own back-propagation gives the gradient torch's autograd
    computes for the same weights, batch and loss (each map's mean squared error over its
    own outputs, padding left out), for every activation."""
    from vcs.maps.joint_training import _Stack

    q, v = data
    maps = _maps(hidden=(16, 8), activation=activation)
    xs = [q, v[:, :2]]
    ys = [v, q]
    stack = _Stack(maps, xs, ys)
    rows = torch.arange(40)
    x, y = stack.x_tr[:, rows], stack.y_tr[:, rows]
    sse = stack.gradients(x, y)

    flat = stack.flat.detach().clone().requires_grad_()
    layers = [stack._view(flat, *where) for where in stack._places]
    act = {"tanh": torch.tanh, "relu": torch.relu, "silu": torch.nn.functional.silu}[activation]
    h = x
    for k, (w, b) in enumerate(layers):
        h = torch.baddbmm(b, h, w)
        if k < len(layers) - 1:
            h = act(h)
    err2 = (h - y) ** 2 * stack.weight
    loss = torch.sum(err2) / x.shape[1]
    loss.backward()
    assert flat.grad is not None
    torch.testing.assert_close(stack.grad, flat.grad, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(sse, torch.sum(err2, dim=(1, 2)).detach(), rtol=1e-5, atol=1e-7)
    # The padding of the narrower map's input and output gets no gradient.
    w_first, _ = stack._view(stack.grad, *stack._places[0])
    assert torch.all(w_first[1, 2:] == 0)


def test_cosine_schedule_falls_from_the_rate_to_its_floor(data):
    q, v = data
    (m,) = fit_jointly(
        _maps(1, max_epochs=30, patience=None, schedule="cosine", learning_rate=1e-2), [q], [v]
    )
    lr = np.asarray(m.history_["lr"])
    assert lr[0] == pytest.approx(1e-2)
    assert lr[-1] == pytest.approx(1e-5)
    assert np.all(np.diff(lr) < 0)


def test_plateau_rule_is_torchs():
    """The written-out plateau schedule halves the rate on the epochs torch's
    ReduceLROnPlateau does, for the same losses, down to the same floor."""
    from vcs.maps.joint_training import _Plateau

    losses = [1.0, 0.9, 0.9, 0.95, 0.9, 0.91, 0.92, 0.5, 0.5, 0.5, 0.5] + [0.5] * 40
    ours = _Plateau(0.1, 2)
    opt = torch.optim.SGD([torch.zeros(1, requires_grad=True)], lr=0.1)
    theirs = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=2, min_lr=1e-4)
    for loss in losses:
        ours.step(loss)
        theirs.step(loss)
        assert ours.rate == pytest.approx(opt.param_groups[0]["lr"])


def test_shared_inputs_and_eval_sets_match_each_maps_own(data):
    """Maps given one input array (here two step sizes) keep one copy of it, and record the
    eval-set error of their own weights every epoch, as SensorimotorMap.fit does."""
    q, v = data
    rng = np.random.default_rng(5)
    q_new = rng.uniform(-1, 1, size=(120, 3))
    v_new = _forward(q_new)
    maps = fit_jointly(
        [SensorimotorMap(max_epochs=12, patience=None, learning_rate=r) for r in (3e-3, 3e-2)],
        [q, q],
        [v, v],
        eval_sets=[(q_new, v_new), (q_new[:50], v_new[:50])],
    )
    for m, rows in zip(maps, (120, 50), strict=True):
        curve = m.history_["eval_rmse"]
        assert len(curve) == m.n_epochs_ == 12
        # The restored weights are those of the best epoch, whose eval error was recorded.
        err = m.predict(q_new[:rows]) - v_new[:rows]
        assert curve[m.best_epoch_] == pytest.approx(float(np.sqrt(np.mean(err**2))), rel=1e-4)
        assert curve[-1] < curve[0]
    assert maps[0].history_["eval_rmse"] != maps[1].history_["eval_rmse"]


def test_pictures_mostly_one_background_train_sparse_with_the_dense_gradients():
    """Wide shared inputs that differ from their median in few places (renders of a robot)
    are kept sparse, and the first layer's gradient from the sparse rows and the offset is
    the dense product's, for every map of the stack."""
    from vcs.maps.joint_training import _Stack

    rng = np.random.default_rng(0)
    n, width = 200, 1200
    x = np.full((n, width), 0.3)
    spots = rng.random((n, width)) < 0.05
    x[spots] = rng.random(int(spots.sum()))
    y = rng.normal(size=(n, 2))
    maps = [
        SensorimotorMap(hidden=(8, 4), input_scale="shared", learning_rate=r) for r in (1e-3, 1e-2)
    ]
    stack = _Stack(maps, [x, x], [y, y], shared=True)
    assert stack.sparse is not None and stack.x_tr is None
    rows = np.arange(32)
    y_batch = stack.y_tr[:, rows]
    stack.gradients(stack.sparse.shuffled(rows), y_batch)
    sparse = stack.grad.clone()
    scaled = (x[stack.train_idx[rows]] - maps[0].x_mean_) / maps[0].x_scale_
    stack.gradients(torch.as_tensor(scaled.astype(np.float32))[None], y_batch)
    torch.testing.assert_close(sparse, stack.grad, rtol=1e-4, atol=1e-5)
    # Noise everywhere leaves nothing sparse: the dense products are kept.
    noisy = x + rng.normal(scale=0.01, size=x.shape)
    assert _Stack(maps, [noisy, noisy], [y, y], shared=True).sparse is None


def test_fused_and_written_out_adam_steps_agree(data, monkeypatch):
    """torch's fused Adam kernel and the written-out step move the weights alike, a rate
    per map, and a stopped map (rate 0) not at all."""
    import vcs.maps.joint_training as jt

    if not jt._fused_adam():
        pytest.skip("this torch has no fused Adam kernel")
    q, v = data
    results = []
    for fused in (True, False):
        monkeypatch.setattr(jt, "_fused_adam", lambda fused=fused: fused)
        stack = jt._Stack(_maps(), [q, q], [v, v])
        rates = [jt._Plateau(1e-2, 5), jt._Plateau(1e-3, 5)]
        live = [True, False]
        lr = torch.tensor([[1e-2], [0.0]])
        moments, squares = torch.zeros_like(stack.flat), torch.zeros_like(stack.flat)
        before = stack.flat.clone()
        for step in (1, 2, 3):
            stack.gradients(stack.x_tr[:, :64], stack.y_tr[:, :64])
            stack._adam(moments, squares, lr, step, live, rates)
        assert torch.equal(stack.flat[1], before[1])
        results.append(stack.flat.clone())
    torch.testing.assert_close(results[0], results[1], rtol=1e-5, atol=1e-7)
