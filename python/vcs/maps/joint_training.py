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
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from vcs._lazy import LazyModule
from vcs.errors import InputError
from vcs.maps.sensorimotor import (
    _MIN_RATE,
    SensorimotorMap,
    _as_matrix,
    _build_mlp,
    _linear_layers,
    _standardiser,
    _torch_threads,
    cosine_rate,
    pick_device,
)
from vcs.maps.sparse_inputs import SparseRows, sparse_enough

if TYPE_CHECKING:
    import torch
else:
    torch = LazyModule("torch")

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
    "schedule",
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
    eval_sets: Sequence[tuple[ArrayLike, ArrayLike] | None] | None = None,
    on_epoch: JointEpochCallback | None = None,
) -> list[SensorimotorMap]:
    """Train each ``maps[i]`` on ``(inputs[i], targets[i])``, all in one loop.

    Each map ends fitted as by its own :meth:`~SensorimotorMap.fit` (the same attributes and
    semantics; not the same weights, as the batches are drawn by one generator). Maps that
    cannot be stepped together (:func:`can_fit_jointly`) are fitted one by one. Maps given
    the same input array (the same object) with the same input scaling share one copy of
    it: several step sizes tried on one set of images cost no more memory than one.
    ``eval_sets[i]``, when given, is map ``i``'s ``eval_set`` (:meth:`SensorimotorMap.fit`).

    Raises
    ------
    InputError
        Bad parameters or data, as :meth:`SensorimotorMap.fit`; inputs of different lengths.
    """
    if not (len(maps) == len(inputs) == len(targets)) or not maps:
        raise InputError("fit_jointly needs as many inputs and targets as maps, at least one")
    for m in maps:
        m._check_params()
    shared = all(x is inputs[0] for x in inputs) and len({m.input_scale for m in maps}) == 1
    first_input = _as_matrix(inputs[0], "X")
    xs = [first_input if shared else _as_matrix(x, "X") for x in inputs]
    ys = [_as_matrix(y, "y") for y in targets]
    evals = list(eval_sets) if eval_sets is not None else [None] * len(maps)
    if len(evals) != len(maps):
        raise InputError(f"fit_jointly: {len(evals)} eval_sets for {len(maps)} maps")
    n = len(xs[0])
    if any(len(x) != n or len(y) != n for x, y in zip(xs, ys, strict=True)):
        raise InputError("fit_jointly: every map's inputs and targets must have the same rows")
    if not can_fit_jointly(maps):
        for i, (m, x, y) in enumerate(zip(maps, xs, ys, strict=True)):
            m.fit(x, y, eval_set=evals[i], on_epoch=_one(on_epoch, i))
        return list(maps)
    checked = [
        None if e is None else _eval_set(e, xs[i].shape[1], ys[i].shape[1])
        for i, e in enumerate(evals)
    ]
    threads = maps[0]._threads(max(x.shape[1] for x in xs))
    with _torch_threads(threads):
        _Stack(list(maps), xs, ys, shared=shared, eval_sets=checked).train(on_epoch)
    return list(maps)


def _eval_set(
    eval_set: tuple[ArrayLike, ArrayLike], n_in: int, n_out: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    ex = _as_matrix(eval_set[0], "eval_set X", n_in)
    ey = _as_matrix(eval_set[1], "eval_set y", n_out)
    if len(ex) != len(ey):
        raise InputError(f"eval_set: {len(ex)} inputs but {len(ey)} targets")
    return ex, ey


def _one(on_epoch: JointEpochCallback | None, i: int) -> Any:
    if on_epoch is None:
        return None
    return lambda epoch, max_epochs, rmse: on_epoch(i, epoch, max_epochs, rmse)


class _Stack:
    """The maps' layers stacked along a leading axis, with their data and their Adam state.

    The weights of every map live in one flat ``(maps, n_weights)`` tensor, each layer's
    ``W`` and ``b`` a view into it, and the gradients in another: one Adam step is then a
    handful of operations on two tensors, not a handful per layer. The gradients are the
    textbook back-propagation of the MLP written out (checked against autograd in
    tests/test_joint_training.py), which dispatches about half the operations autograd does
    for the same step; the step is dispatch-bound at these sizes.
    """

    def __init__(
        self,
        maps: list[SensorimotorMap],
        xs: list[NDArray[np.float64]],
        ys: list[NDArray[np.float64]],
        *,
        shared: bool = False,
        eval_sets: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]] | None] = (),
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
        scaled_y: list[NDArray[np.float64]] = []
        models = []
        for m, x, y in zip(maps, xs, ys, strict=True):
            m.x_mean_, m.x_scale_ = _standardiser(
                x[self.train_idx], shared=m.input_scale == "shared"
            )
            m.y_mean_, m.y_scale_ = _standardiser(
                y[self.train_idx], shared=m.output_scale == "shared"
            )
            m.n_features_in_, m.n_outputs_ = x.shape[1], y.shape[1]
            scaled_y.append(_pad((y - m.y_mean_) / m.y_scale_, width_out))
            generator = torch.Generator().manual_seed(self.seed)
            hidden = tuple(int(h) for h in m.hidden)
            models.append(_build_mlp(x.shape[1], hidden, y.shape[1], str(m.activation), generator))
        self.models = models
        self.activation = str(first.activation)

        def tensor(a: NDArray[np.float64]) -> torch.Tensor:
            return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32), device=self.device)

        def scaled(rows: NDArray[np.int64] | slice, inputs: list[NDArray[np.float64]]) -> Any:
            """Rows of every map's inputs as it standardises them: (maps, rows, width), or
            (1, rows, width) for shared inputs, or the sparse rows of wide shared pictures
            that are mostly one background (renders of a robot)."""
            if self.sparse is not None:
                return self.sparse.encode(inputs[0][rows])
            used = maps[:1] if shared else maps
            return tensor(
                np.stack(
                    [
                        _pad((x[rows] - m.x_mean_) / m.x_scale_, width_in)
                        for m, x in zip(used, inputs, strict=False)
                    ]
                )
            )

        self.sparse = (
            SparseRows(xs[0][self.train_idx], maps[0].x_mean_, maps[0].x_scale_)
            if shared and self.device.type == "cpu" and sparse_enough(xs[0][self.train_idx])
            else None
        )
        y_all = np.stack(scaled_y)
        self.x_tr = None if self.sparse is not None else scaled(self.train_idx, xs)
        self.y_tr = tensor(y_all[:, self.train_idx])
        self.x_va, self.y_va = scaled(self.val_idx, xs), tensor(y_all[:, self.val_idx])
        # Eval sets: each map's inputs scaled as its own (one copy if they are one array),
        # its targets in output units. Maps without one, or with fewer rows, get zero rows.
        evals = list(eval_sets) or [None] * len(maps)
        self.eval_targets = [None if e is None else e[1] for e in evals]
        if any(e is not None for e in evals):
            rows = max(len(e[0]) for e in evals if e is not None)
            if shared and all(e is not None and e[0] is evals[0][0] for e in evals):  # type: ignore[index]
                self.eval_x = scaled(slice(None), [evals[0][0]])  # type: ignore[index]
            else:
                eval_x = np.zeros((len(maps), rows, width_in))
                for i, (m, e) in enumerate(zip(maps, evals, strict=True)):
                    if e is not None:
                        eval_x[i, : len(e[0])] = _pad((e[0] - m.x_mean_) / m.x_scale_, width_in)
                self.eval_x = tensor(eval_x)
        # Each map's share of the loss per output: 1 / its output count on its own outputs,
        # 0 on padding, so that the loss of map i is its own mean squared error.
        weight = np.zeros((len(maps), 1, width_out))
        for i, y in enumerate(ys):
            weight[i, 0, : y.shape[1]] = 1.0 / y.shape[1]
        self.weight = tensor(weight)
        self.y_scale = tensor(np.stack([_pad(m.y_scale_[None], width_out) for m in maps]))
        self.flat, self.layers = self._stack_layers(width_in, width_out)
        self.grad = torch.zeros_like(self.flat)
        self.grads = [tuple(self._view(self.grad, *where)) for where in self._places]

    def _stack_layers(
        self, width_in: int, width_out: int
    ) -> tuple[torch.Tensor, list[tuple[torch.Tensor, torch.Tensor]]]:
        """The flat weights and, per layer, the views ``W`` of shape (maps, fan_in, fan_out)
        (transposed, for batched right products) and ``b`` of shape (maps, 1, fan_out), zero
        padded."""
        per_map = [_linear_layers(m) for m in self.models]
        shapes = []
        for k in range(len(per_map[0])):
            rows = width_in if k == 0 else per_map[0][k].in_features
            cols = width_out if k == len(per_map[0]) - 1 else per_map[0][k].out_features
            shapes.append((rows, cols))
        self._places, offset = [], 0
        for rows, cols in shapes:
            self._places.append((offset, rows, cols))
            offset += rows * cols + cols
        flat = torch.zeros(len(self.models), offset, device=self.device)
        layers = [self._view(flat, *where) for where in self._places]
        for i, linears in enumerate(per_map):
            for (w, b), lin in zip(layers, linears, strict=True):
                w[i, : lin.in_features, : lin.out_features] = lin.weight.detach().T
                b[i, 0, : lin.out_features] = lin.bias.detach()
        return flat, layers

    @staticmethod
    def _view(
        flat: torch.Tensor, offset: int, rows: int, cols: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        w = flat[:, offset : offset + rows * cols].view(-1, rows, cols)
        b = flat[:, offset + rows * cols : offset + rows * cols + cols].view(-1, 1, cols)
        return w, b

    def forward(self, x: torch.Tensor | sp.csr_matrix) -> list[torch.Tensor]:
        """Every layer's output from ``x`` (maps, rows, width_in), or a batch of the sparse
        training rows: hidden activations and, last, the maps' outputs. SiLU's layers keep
        their pre-activation too (its derivative needs it): ``[z, h]`` in place of ``h``."""
        keep: list[torch.Tensor] = []
        h = x if isinstance(x, sp.csr_matrix) else self._broadcast(x)
        last = len(self.layers) - 1
        for k, (w, b) in enumerate(self.layers):
            if isinstance(h, sp.csr_matrix):
                assert self.sparse is not None
                z = self.sparse.forward(h, w, b)
            else:
                z = torch.baddbmm(b, h, w)
            if k == last:
                keep.append(z)
            elif self.activation == "tanh":
                h = _tanh_(z)
                keep.append(h)
            elif self.activation == "relu":
                h = z.clamp_(min=0.0)
                keep.append(h)
            else:
                h = torch.nn.functional.silu(z)
                keep += [z, h]
        return keep

    def _broadcast(self, x: torch.Tensor) -> torch.Tensor:
        """Shared inputs (1, rows, width) as every map's, without a copy."""
        return x.expand(len(self.maps), -1, -1) if x.shape[0] != len(self.maps) else x

    def _hidden(self, keep: list[torch.Tensor], k: int) -> torch.Tensor:
        return keep[2 * k + 1] if self.activation == "silu" else keep[k]

    def _through_activation(self, d: torch.Tensor, keep: list[torch.Tensor], k: int) -> None:
        """``d``, the gradient at hidden layer ``k``'s output, times the activation's
        derivative there: the gradient at its pre-activation (in place)."""
        if self.activation == "tanh":
            h = keep[k]
            d.addcmul_(d * h, h, value=-1.0)  # d (1 - h^2)
        elif self.activation == "relu":
            d.mul_(keep[k] > 0)
        else:
            z = keep[2 * k]
            s = torch.sigmoid(z)
            d.mul_(s.mul_(1.0 + z * (1.0 - s)))  # silu'(z) = s (1 + z (1 - s))

    def gradients(self, x: torch.Tensor | sp.csr_matrix, y: torch.Tensor) -> torch.Tensor:
        """Fill :attr:`grad` with the gradient of every map's mean squared error on the batch
        and return the maps' summed squared errors (maps,), for the epoch's training loss."""
        keep = self.forward(x)
        residual = keep[-1].sub_(y)
        weighted = residual * self.weight
        sse = torch.sum(weighted * residual, dim=(1, 2))
        d = weighted.mul_(2.0 / y.shape[1])  # d loss / d output
        for k in range(len(self.layers) - 1, -1, -1):
            w, _ = self.layers[k]
            gw, gb = self.grads[k]
            if k == 0 and isinstance(x, sp.csr_matrix):
                assert self.sparse is not None
                self.sparse.weight_gradient(x, d, gw, gb)
                continue
            below = self._broadcast(x) if k == 0 else self._hidden(keep, k - 1)  # type: ignore[arg-type]
            torch.bmm(below.transpose(1, 2), d, out=gw)
            torch.sum(d, dim=1, keepdim=True, out=gb)
            if k:
                d = torch.bmm(d, w.transpose(1, 2))
                self._through_activation(d, keep, k - 1)
        return sse

    def losses(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Each map's mean squared error over its own outputs, shape (maps,)."""
        err = self.forward(x)[-1] - y
        return torch.sum(err * err * self.weight, dim=(1, 2)) / x.shape[1]

    def train(self, on_epoch: JointEpochCallback | None) -> None:
        first = self.maps[0]
        n_maps, max_epochs = len(self.maps), int(first.max_epochs)
        patience = None if first.patience is None else int(first.patience)
        stall = 20 if patience is None else max(5, patience // 4)
        cosine = str(first.schedule) == "cosine"
        if cosine:
            patience = None  # a fixed budget (see SensorimotorMap's ``schedule``)
        rates = [_Plateau(float(m.learning_rate), stall) for m in self.maps]
        moments = torch.zeros_like(self.flat)
        squares = torch.zeros_like(self.flat)
        names = ("train_loss", "val_loss", "val_rmse", "lr")
        histories: list[dict[str, list[float]]] = [
            {name: [] for name in (names if e is None else (*names, "eval_rmse"))}
            for e in self.eval_targets
        ]
        best_loss = [math.inf] * n_maps
        best_epoch = [0] * n_maps
        best_state = [self.flat[i].clone() for i in range(n_maps)]
        stopped_at: list[int | None] = [None] * n_maps
        generator = torch.Generator().manual_seed(self.seed)
        n_train, batch = len(self.train_idx), int(first.batch_size)
        step = 0
        epoch = -1
        for epoch in range(max_epochs):
            live = [s is None for s in stopped_at]
            if cosine:
                for r, m in zip(rates, self.maps, strict=True):
                    r.rate = cosine_rate(float(m.learning_rate), epoch, max_epochs)
            lr = torch.tensor(
                [r.rate if ok else 0.0 for r, ok in zip(rates, live, strict=True)],
                device=self.device,
            ).view(-1, 1)
            # Shuffled once per epoch, so that every batch is a slice, not a gather.
            perm = torch.randperm(n_train, generator=generator).to(self.device)
            y_epoch = torch.index_select(self.y_tr, 1, perm)
            if self.sparse is not None:
                rows_epoch = self.sparse.shuffled(perm.numpy())
            else:
                x_epoch = torch.index_select(self.x_tr, 1, perm)  # type: ignore[arg-type]
            sse = torch.zeros(n_maps, device=self.device)
            for start in range(0, n_train, batch):
                rows = slice(start, start + batch)
                x_batch = rows_epoch[rows] if self.sparse is not None else x_epoch[:, rows]
                sse += self.gradients(x_batch, y_epoch[:, rows])
                step += 1
                self._adam(moments, squares, lr, step, live, rates)
            with torch.no_grad():
                train_loss = (sse / n_train).tolist()
                err = (self.forward(self.x_va)[-1] - self.y_va) * self.weight.sqrt()
                val_loss = (torch.sum(err * err, dim=(1, 2)) / err.shape[1]).tolist()
                scaled = err * self.y_scale
                val_rmse = torch.sqrt(
                    torch.sum(scaled * scaled, dim=(1, 2)) / err.shape[1]
                ).tolist()
                eval_rmse = self._eval_rmse()
            for i in range(n_maps):
                if not live[i]:
                    continue
                h = histories[i]
                h["train_loss"].append(train_loss[i])
                h["val_loss"].append(val_loss[i])
                h["val_rmse"].append(val_rmse[i])
                h["lr"].append(rates[i].rate)
                if "eval_rmse" in h:
                    h["eval_rmse"].append(eval_rmse[i])
                if on_epoch is not None:
                    on_epoch(i, epoch, max_epochs, val_rmse[i])
                if not cosine:
                    rates[i].step(val_loss[i])
                if val_loss[i] < best_loss[i]:
                    best_loss[i], best_epoch[i] = val_loss[i], epoch
                    best_state[i] = self.flat[i].clone()
                elif patience is not None and epoch - best_epoch[i] >= patience:
                    stopped_at[i] = epoch
            if all(s is not None for s in stopped_at):
                break
        for i, m in enumerate(self.maps):
            self.flat[i] = best_state[i]
            self._finish(i, m, histories[i], best_epoch[i], stopped_at[i], epoch)

    def _eval_rmse(self) -> list[float]:
        """Each map's RMS error on its eval set, in output units (NaN without one)."""
        if not hasattr(self, "eval_x"):
            return [math.nan] * len(self.maps)
        out = self.forward(self.eval_x)[-1].cpu().numpy().astype(np.float64)
        rmse = []
        for i, (m, target) in enumerate(zip(self.maps, self.eval_targets, strict=True)):
            if target is None:
                rmse.append(math.nan)
                continue
            pred = out[i, : len(target), : m.n_outputs_] * m.y_scale_ + m.y_mean_
            rmse.append(float(np.sqrt(np.mean((pred - target) ** 2))))
        return rmse

    def _adam(
        self,
        moments: torch.Tensor,
        squares: torch.Tensor,
        lr: torch.Tensor,
        step: int,
        live: list[bool],
        rates: list[_Plateau],
    ) -> None:
        """One Adam step on the flat weights with a learning rate per map (``lr`` of shape
        (maps, 1); 0 freezes a map that stopped).

        torch's fused Adam kernel, one map at a time, where this torch has it: one pass over
        the weights instead of six, which an image learner's 800 000 weights need (1.9
        against 9.2 ms a step)."""
        if _fused_adam():
            if not hasattr(self, "_step_count"):
                self._step_count = torch.zeros((), device=self.device)
            self._step_count.fill_(float(step))
            for i, ok in enumerate(live):
                if ok:
                    torch._fused_adam_(  # type: ignore[attr-defined]
                        [self.flat[i]],
                        [self.grad[i]],
                        [moments[i]],
                        [squares[i]],
                        [],
                        [self._step_count],
                        lr=rates[i].rate,
                        beta1=_BETAS[0],
                        beta2=_BETAS[1],
                        weight_decay=0.0,
                        eps=_EPS,
                        amsgrad=False,
                        maximize=False,
                    )
            return
        b1, b2 = _BETAS
        moments.lerp_(self.grad, 1 - b1)
        squares.mul_(b2).addcmul_(self.grad, self.grad, value=1 - b2)
        # Into buffers kept between steps: an image learner's weights are megabytes, and
        # fresh tensors each step cost page faults.
        if not hasattr(self, "_denom"):
            self._denom, self._update = torch.empty_like(squares), torch.empty_like(moments)
        denom = torch.sqrt(squares, out=self._denom).div_(math.sqrt(1 - b2**step)).add_(_EPS)
        update = torch.mul(moments, lr / (1 - b1**step), out=self._update)
        self.flat.addcdiv_(update, denom, value=-1.0)

    def _finish(
        self,
        i: int,
        m: SensorimotorMap,
        history: dict[str, list[float]],
        best_epoch: int,
        stopped_at: int | None,
        last_epoch: int,
    ) -> None:
        """Copy map ``i``'s (restored best) weights into its own MLP and set its fitted
        attributes."""
        model = self.models[i].to(self.device)
        with torch.no_grad():
            for (w, b), lin in zip(self.layers, _linear_layers(model), strict=True):
                lin.weight.copy_(w[i, : lin.in_features, : lin.out_features].T)
                lin.bias.copy_(b[i, 0, : lin.out_features])
        model.eval()
        m.model_ = model
        m.device_ = str(self.device)
        m.history_ = copy.deepcopy(history)
        m.best_epoch_ = int(best_epoch)
        m.n_epochs_ = int((last_epoch if stopped_at is None else stopped_at) + 1)
        held_out = m.predict(self.xs[i][self.val_idx]) - self.ys[i][self.val_idx]
        m.validation_rmse_ = np.sqrt(np.mean(held_out**2, axis=0))


def _fused_adam() -> bool:
    """Whether this torch has the fused Adam kernel on the CPU (torch 2.4 on)."""
    return hasattr(torch, "_fused_adam_")


class _Plateau:
    """One map's step size under torch's ``ReduceLROnPlateau`` rule as
    :meth:`SensorimotorMap.fit` uses it: halved once the loss has failed to improve on its
    best by a relative 1e-4 for more than ``patience`` epochs, down to ``_MIN_RATE`` of the
    start. Written out because building torch's scheduler needs an optimiser, and the first
    optimiser built in a process imports torch's compiler (1.8 s, a quarter of the maps'
    training)."""

    def __init__(self, rate: float, patience: int) -> None:
        self.rate = rate
        self.floor = _MIN_RATE * rate
        self.patience = patience
        self.best = math.inf
        self.bad_epochs = 0

    def step(self, loss: float) -> None:
        if loss < self.best * (1.0 - 1e-4):
            self.best, self.bad_epochs = loss, 0
            return
        self.bad_epochs += 1
        if self.bad_epochs > self.patience:
            self.rate = max(0.5 * self.rate, self.floor)
            self.bad_epochs = 0


def _tanh_(z: torch.Tensor) -> torch.Tensor:
    """``tanh(z)`` in place. On the CPU as ``2 sigmoid(2 z) - 1``: this torch evaluates the
    sigmoid vectorised and tanh not, and the three operations take half the time of one
    tanh (45 against 97 us on a 2 x 128 x 64 batch; tanh was a quarter of a training step)."""
    if z.device.type != "cpu":
        return z.tanh_()
    return z.mul_(2.0).sigmoid_().mul_(2.0).sub_(1.0)


def _pad(a: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """``a`` with zero columns appended up to ``width``."""
    if a.shape[1] == width:
        return a
    return np.concatenate([a, np.zeros((len(a), width - a.shape[1]))], axis=1)
