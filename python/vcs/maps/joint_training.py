"""Training several small sensorimotor maps at once: ``f`` and ``f^-1`` in one loop.

The two maps of algorithm 1 are MLPs of a few thousand weights trained on the same sightings.
Each step of either is a few dozen tensor operations on 128 x 64 matrices, so the time goes
to dispatching them, not to arithmetic. :func:`fit_jointly` stacks the maps' layers along a
leading axis and steps them together with batched products: one dispatch does the work of
every map, and the two maps of discover train in about half the time of two fits (measured
in docs/benchmarks.md).

Nothing is shared between the maps but the loop: each keeps its own standardisation, seeded
split (the same rows, as two fits with one seed have), initial weights, learning-rate
schedule, early stopping and best epoch, with the semantics of
:meth:`SensorimotorMap.fit <vcs.maps.sensorimotor.SensorimotorMap.fit>`. Narrower inputs are
padded with zero columns (their weights get no gradient) and narrower outputs are left out
of their map's loss. Adam runs here on the stacked weights, with one learning rate per map,
so that one map's plateau does not slow the other.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.maps.sensorimotor import (
    _ACTIVATIONS,
    SensorimotorMap,
    _as_matrix,
    _build_mlp,
    _linear_layers,
    _standardiser,
    _torch_threads,
    pick_device,
)

__all__ = ["fit_jointly", "JointEpochCallback"]

#: Called after every epoch with ``(map_index, epoch, max_epochs, val_rmse)``.
JointEpochCallback = Callable[[int, int, int, float], None]

#: Parameters the maps must share to be stepped together.
_SHARED = (
    "hidden",
    "activation",
    "max_epochs",
    "patience",
    "batch_size",
    "validation_fraction",
    "random_state",
    "device",
)
_BETAS, _EPS = (0.9, 0.999), 1e-8


def can_fit_jointly(maps: Sequence[SensorimotorMap]) -> bool:
    """Whether :func:`fit_jointly` can train ``maps`` together: the same architecture,
    budget, split and device, no weight decay, and a validation split."""
    first = maps[0].get_params()
    return all(
        all(m.get_params()[k] == first[k] for k in _SHARED)
        and float(m.weight_decay) == 0.0
        and float(m.validation_fraction) > 0
        for m in maps
    )


def fit_jointly(
    maps: Sequence[SensorimotorMap],
    inputs: Sequence[ArrayLike],
    targets: Sequence[ArrayLike],
    *,
    on_epoch: JointEpochCallback | None = None,
) -> list[SensorimotorMap]:
    """Train each ``maps[i]`` on ``(inputs[i], targets[i])``, all in one loop.

    Each map ends fitted as by its own :meth:`~SensorimotorMap.fit` (the same attributes and
    semantics; not the same weights, as the batches are drawn by one generator). Maps that
    cannot be stepped together (:func:`can_fit_jointly`) are fitted one by one.

    Raises
    ------
    InputError
        Bad parameters or data, as :meth:`SensorimotorMap.fit`; inputs of different lengths.
    """
    if not (len(maps) == len(inputs) == len(targets)) or not maps:
        raise InputError("fit_jointly needs as many inputs and targets as maps, at least one")
    for m in maps:
        m._check_params()
    xs = [_as_matrix(x, "X") for x in inputs]
    ys = [_as_matrix(y, "y") for y in targets]
    n = len(xs[0])
    if any(len(x) != n or len(y) != n for x, y in zip(xs, ys, strict=True)):
        raise InputError("fit_jointly: every map's inputs and targets must have the same rows")
    if not can_fit_jointly(maps):
        for i, (m, x, y) in enumerate(zip(maps, xs, ys, strict=True)):
            m.fit(x, y, on_epoch=_one(on_epoch, i))
        return list(maps)
    threads = maps[0]._threads(max(x.shape[1] for x in xs))
    with _torch_threads(threads):
        _Stack(list(maps), xs, ys).train(on_epoch)
    return list(maps)


def _one(on_epoch: JointEpochCallback | None, i: int) -> Any:
    if on_epoch is None:
        return None
    return lambda epoch, max_epochs, rmse: on_epoch(i, epoch, max_epochs, rmse)


class _Stack:
    """The maps' layers stacked along a leading axis, with their data and their Adam state."""

    def __init__(
        self,
        maps: list[SensorimotorMap],
        xs: list[NDArray[np.float64]],
        ys: list[NDArray[np.float64]],
    ) -> None:
        first = maps[0]
        self.maps = maps
        self.device = pick_device(first.device)
        n = len(xs[0])
        n_val = max(1, int(round(float(first.validation_fraction) * n)))
        if n - n_val < 2:
            raise InputError(
                f"{n} samples leave {n - n_val} for training (validation_fraction = "
                f"{first.validation_fraction}); at least 2 are needed"
            )
        self.seed = int(first.random_state)
        order = np.random.default_rng(self.seed).permutation(n)
        self.val_idx, self.train_idx = order[:n_val], order[n_val:]
        self.xs, self.ys = xs, ys
        width_in = max(x.shape[1] for x in xs)
        width_out = max(y.shape[1] for y in ys)
        scaled_x, scaled_y = [], []
        models = []
        for m, x, y in zip(maps, xs, ys, strict=True):
            m.x_mean_, m.x_scale_ = _standardiser(
                x[self.train_idx], shared=m.input_scale == "shared"
            )
            m.y_mean_, m.y_scale_ = _standardiser(y[self.train_idx])
            m.n_features_in_, m.n_outputs_ = x.shape[1], y.shape[1]
            scaled_x.append(_pad((x - m.x_mean_) / m.x_scale_, width_in))
            scaled_y.append(_pad((y - m.y_mean_) / m.y_scale_, width_out))
            generator = torch.Generator().manual_seed(self.seed)
            hidden = tuple(int(h) for h in m.hidden)
            models.append(_build_mlp(x.shape[1], hidden, y.shape[1], str(m.activation), generator))
        self.models = models
        self.activation = _ACTIVATIONS[str(first.activation)]()

        def tensor(a: NDArray[np.float64]) -> torch.Tensor:
            return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32), device=self.device)

        x_all, y_all = np.stack(scaled_x), np.stack(scaled_y)  # (maps, n, width)
        self.x_tr, self.y_tr = tensor(x_all[:, self.train_idx]), tensor(y_all[:, self.train_idx])
        self.x_va, self.y_va = tensor(x_all[:, self.val_idx]), tensor(y_all[:, self.val_idx])
        # 1 where an output is the map's own, 0 on padding; and each map's output count.
        mask = np.zeros((len(maps), 1, width_out))
        for i, y in enumerate(ys):
            mask[i, 0, : y.shape[1]] = 1.0
        self.mask = tensor(mask)
        self.n_out = tensor(np.array([y.shape[1] for y in ys], dtype=np.float64))
        self.y_scale = tensor(np.stack([_pad(m.y_scale_[None], width_out) for m in maps]))
        self.params = self._stack_layers(width_in, width_out)

    def _stack_layers(self, width_in: int, width_out: int) -> list[torch.Tensor]:
        """``[W1, b1, W2, b2, ...]`` with ``W`` of shape (maps, fan_in, fan_out) (transposed,
        for batched right products) and ``b`` of shape (maps, 1, fan_out), zero padded."""
        per_map = [_linear_layers(m) for m in self.models]
        params = []
        for k in range(len(per_map[0])):
            rows = width_in if k == 0 else per_map[0][k].in_features
            cols = width_out if k == len(per_map[0]) - 1 else per_map[0][k].out_features
            w = torch.zeros(len(self.models), rows, cols, device=self.device)
            b = torch.zeros(len(self.models), 1, cols, device=self.device)
            for i, layers in enumerate(per_map):
                lin = layers[k]
                w[i, : lin.in_features, : lin.out_features] = lin.weight.detach().T
                b[i, 0, : lin.out_features] = lin.bias.detach()
            params += [w.requires_grad_(), b.requires_grad_()]
        return params

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x
        last = len(self.params) // 2 - 1
        for k in range(last + 1):
            h = torch.baddbmm(self.params[2 * k + 1], h, self.params[2 * k])
            if k < last:
                h = self.activation(h)
        return h

    def losses(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Each map's mean squared error over its own outputs, shape (maps,)."""
        err = (self.forward(x) - y) * self.mask
        return torch.sum(err * err, dim=(1, 2)) / (x.shape[1] * self.n_out)

    def train(self, on_epoch: JointEpochCallback | None) -> None:
        first = self.maps[0]
        n_maps, max_epochs = len(self.maps), int(first.max_epochs)
        patience = None if first.patience is None else int(first.patience)
        stall = 20 if patience is None else max(5, patience // 4)
        # One ReduceLROnPlateau per map, each on a stand-in optimiser holding its rate.
        rates = [torch.optim.SGD([torch.zeros(1)], lr=float(m.learning_rate)) for m in self.maps]
        schedules = [
            torch.optim.lr_scheduler.ReduceLROnPlateau(
                r, factor=0.5, patience=stall, min_lr=1e-3 * float(m.learning_rate)
            )
            for r, m in zip(rates, self.maps, strict=True)
        ]
        moments = [torch.zeros_like(p) for p in self.params]
        squares = [torch.zeros_like(p) for p in self.params]
        histories: list[dict[str, list[float]]] = [
            {"train_loss": [], "val_loss": [], "val_rmse": [], "lr": []} for _ in self.maps
        ]
        best_loss = [math.inf] * n_maps
        best_epoch = [0] * n_maps
        best_state = [self._state(i) for i in range(n_maps)]
        stopped_at: list[int | None] = [None] * n_maps
        generator = torch.Generator().manual_seed(self.seed)
        n_train, batch = len(self.train_idx), int(first.batch_size)
        step = 0
        epoch = -1
        for epoch in range(max_epochs):
            live = [s is None for s in stopped_at]
            lr = torch.tensor(
                [r.param_groups[0]["lr"] if ok else 0.0 for r, ok in zip(rates, live, strict=True)],
                device=self.device,
            ).view(-1, 1, 1)
            perm = torch.randperm(n_train, generator=generator).to(self.device)
            for start in range(0, n_train, batch):
                rows = perm[start : start + batch]
                loss = torch.sum(self.losses(self.x_tr[:, rows], self.y_tr[:, rows]))
                for p in self.params:
                    p.grad = None
                loss.backward()
                step += 1
                self._adam(moments, squares, lr, step)
            with torch.no_grad():
                train_loss = self.losses(self.x_tr, self.y_tr).tolist()
                err = (self.forward(self.x_va) - self.y_va) * self.mask
                val_loss = (torch.sum(err * err, dim=(1, 2)) / (err.shape[1] * self.n_out)).tolist()
                scaled = err * self.y_scale
                val_rmse = torch.sqrt(
                    torch.sum(scaled * scaled, dim=(1, 2)) / (err.shape[1] * self.n_out)
                ).tolist()
            for i in range(n_maps):
                if not live[i]:
                    continue
                h = histories[i]
                h["train_loss"].append(train_loss[i])
                h["val_loss"].append(val_loss[i])
                h["val_rmse"].append(val_rmse[i])
                h["lr"].append(float(rates[i].param_groups[0]["lr"]))
                if on_epoch is not None:
                    on_epoch(i, epoch, max_epochs, val_rmse[i])
                schedules[i].step(val_loss[i])
                if val_loss[i] < best_loss[i]:
                    best_loss[i], best_epoch[i] = val_loss[i], epoch
                    best_state[i] = self._state(i)
                elif patience is not None and epoch - best_epoch[i] >= patience:
                    stopped_at[i] = epoch
            if all(s is not None for s in stopped_at):
                break
        for i, m in enumerate(self.maps):
            self._finish(i, m, best_state[i], histories[i], best_epoch[i], stopped_at[i], epoch)

    def _adam(
        self, moments: list[torch.Tensor], squares: list[torch.Tensor], lr: torch.Tensor, step: int
    ) -> None:
        """One Adam step on the stacked weights with a learning rate per map (``lr`` of
        shape (maps, 1, 1); 0 freezes a map that stopped)."""
        b1, b2 = _BETAS
        grads = [p.grad for p in self.params if p.grad is not None]
        with torch.no_grad():
            torch._foreach_lerp_(moments, grads, 1 - b1)
            torch._foreach_mul_(squares, b2)
            torch._foreach_addcmul_(squares, grads, grads, 1 - b2)
            denom = torch._foreach_sqrt(squares)
            torch._foreach_div_(denom, math.sqrt(1 - b2**step))
            torch._foreach_add_(denom, _EPS)
            update = torch._foreach_div(moments, denom)
            rate = lr / (1 - b1**step)  # broadcast over each map's block
            torch._foreach_addcmul_(self.params, update, [rate] * len(update), value=-1.0)

    def _state(self, i: int) -> list[torch.Tensor]:
        return [p.detach()[i].clone() for p in self.params]

    def _finish(
        self,
        i: int,
        m: SensorimotorMap,
        state: list[torch.Tensor],
        history: dict[str, list[float]],
        best_epoch: int,
        stopped_at: int | None,
        last_epoch: int,
    ) -> None:
        """Copy map ``i``'s best weights into its own MLP and set its fitted attributes."""
        model = self.models[i].to(self.device)
        with torch.no_grad():
            for k, lin in enumerate(_linear_layers(model)):
                w, b = state[2 * k], state[2 * k + 1]
                lin.weight.copy_(w[: lin.in_features, : lin.out_features].T)
                lin.bias.copy_(b[0, : lin.out_features])
        model.eval()
        m.model_ = model
        m.device_ = str(self.device)
        m.history_ = copy.deepcopy(history)
        m.best_epoch_ = int(best_epoch)
        m.n_epochs_ = int((last_epoch if stopped_at is None else stopped_at) + 1)
        held_out = m.predict(self.xs[i][self.val_idx]) - self.ys[i][self.val_idx]
        m.validation_rmse_ = np.sqrt(np.mean(held_out**2, axis=0))


def _pad(a: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """``a`` with zero columns appended up to ``width``."""
    if a.shape[1] == width:
        return a
    return np.concatenate([a, np.zeros((len(a), width - a.shape[1]))], axis=1)
