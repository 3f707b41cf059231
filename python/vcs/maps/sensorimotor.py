"""The sensorimotor maps: ``f: q -> v`` and ``f^-1: v -> q`` (paper, algorithm 1, step 4).

Both are small multi-layer perceptrons trained with torch, one :class:`SensorimotorMap`
instance per direction. The paper learns them with an MLP and finds them "easy to learn and
quite accurate" (section V-C), because the VCS coordinates ``v`` already capture the
regularities of the images; :mod:`vcs.maps.figure6` measures that claim.

A map is a scikit-learn regressor: ``fit(X, y)`` then ``predict(X)``. Inputs and outputs are
standardised inside it (Isomap's embedding has the scale of pixel distances, joints mix radians
and metres), a seeded validation split drives early stopping and the best weights are
restored, and the trained state is plain float arrays (:meth:`SensorimotorMap.to_arrays`) that
:mod:`vcs.irep.representation` stores without pickling.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, RegressorMixin

from vcs._lazy import LazyModule
from vcs._validation import check_choice, check_number, check_seed
from vcs.errors import InputError, NotFittedError

if TYPE_CHECKING:
    import torch
else:
    torch = LazyModule("torch")

__all__ = ["SensorimotorMap", "pick_device"]

Activation = Literal["tanh", "relu", "silu"]
InputScale = Literal["per_input", "shared"]
OutputScale = Literal["per_output", "shared"]
Schedule = Literal["plateau", "cosine"]
#: The activations, as numpy functions (how a trained map predicts, torch not needed) and by
#: the name of torch's module (how it trains).
_ACTIVATIONS: dict[str, tuple[Callable[[NDArray[np.float32]], NDArray[np.float32]], str]] = {
    "tanh": (np.tanh, "Tanh"),
    "relu": (lambda h: np.maximum(h, np.float32(0)), "ReLU"),
    "silu": (lambda h: (h / (np.float32(1) + np.exp(-h))).astype(np.float32), "SiLU"),
}
# A standard deviation below this (relative to the mean magnitude) is a constant column: an
# image pixel no pose ever changes. Dividing by it would turn rounding noise into signal.
_CONSTANT_SCALE = 1e-12
#: Multiply-adds of one batch through the first layer below which a CPU map trains on one
#: thread. A step on a q -> v net is a few dozen tiny tensor operations with nothing to
#: share out: on an idle 2-core machine both maps at N = 4000 (2-link arm, fitted apart)
#: took 33.4 s on two threads and 36.5 s on one, but on a loaded machine the threads'
#: waiting for each other took them from 54 s to 830 s. An image-input learner (figure 6)
#: has real products to share out and keeps torch's threads.
_ONE_THREAD_BELOW = 1 << 22

#: The learning rate's floor, as a share of its start, under either schedule.
_MIN_RATE = 1e-3


def cosine_rate(learning_rate: float, epoch: int, max_epochs: int) -> float:
    """The step size of ``epoch`` under the cosine schedule: half a cosine from
    ``learning_rate`` down to ``_MIN_RATE`` of it at the last epoch (Loshchilov and Hutter,
    2017, without restarts)."""
    fall = 0.5 * (1.0 + math.cos(math.pi * epoch / max(1, max_epochs - 1)))
    return learning_rate * (_MIN_RATE + (1.0 - _MIN_RATE) * fall)


#: Called after every epoch with ``(epoch, max_epochs, val_rmse)``: progress for the caller.
EpochCallback = Callable[[int, int, float], None]


@contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with torch's intra-op threads set to ``n`` (None: leave them)."""
    before = torch.get_num_threads()
    if n is not None and n != before:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


def pick_device(device: str | torch.device | None = None) -> torch.device:
    """The torch device a map trains on: ``device`` if given, else CUDA when present, else CPU."""
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise InputError(f"device: {device!r} is not a torch device ({exc})") from exc


def _as_matrix(X: ArrayLike, name: str, n_columns: int | None = None) -> NDArray[np.float64]:
    """``X`` as a finite float64 ``(n, d)`` array; a 1-D array is one column per sample."""
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: cannot be read as a real array ({exc})") from exc
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InputError(
            f"{name}: expected a non-empty 2-D array (n_samples, n_features), got shape {arr.shape}"
        )
    if n_columns is not None and arr.shape[1] != n_columns:
        raise InputError(f"{name}: has {arr.shape[1]} columns, the map was fitted with {n_columns}")
    if not np.isfinite(arr).all():
        row = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise InputError(f"{name}: contains NaN or infinity (first in row {row})")
    return arr


def _standardiser(
    arr: NDArray[np.float64], *, shared: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each column's mean, and its scale: its own standard deviation, or with ``shared`` the
    root mean variance of all columns for every one of them."""
    mean = arr.mean(axis=0)
    scale = arr.std(axis=0)
    if shared:
        scale = np.full_like(scale, math.sqrt(float(np.mean(scale**2))))
    tiny = _CONSTANT_SCALE * max(1.0, float(np.abs(mean).max()))
    return mean, np.where(scale > tiny, scale, 1.0)


def _build_mlp(
    n_in: int, hidden: Sequence[int], n_out: int, activation: str, generator: torch.Generator | None
) -> torch.nn.Sequential:
    """An MLP with weights and biases uniform in ``±1 / sqrt(fan_in)`` (LeCun's scale,
    torch's default for ``Linear``), drawn from ``generator``; without one (a map about to
    be loaded) the biases are zero and the weights left unset.

    The scale keeps every unit's input at a standard deviation of about 0.6 whatever the
    number of inputs, inside tanh's linear range. Xavier's tanh gain (5/3, averaged with
    fan-out) puts it near 2.3 on a 12288-pixel image: the units start saturated, and the
    figure-6 learner on images comes out less accurate. On 2 to 6 inputs the two are alike.

    The biases are drawn too: zero biases put every first-layer unit's boundary through the
    centre of the standardised inputs, which costs the learner on a 2-D ``v`` precision.
    Both choices are measured in docs/design-notes.md.

    The layers are built under a forked random state, so fitting a map neither depends on nor
    disturbs what the caller seeded (torch's own ``skip_init`` would, too, but its first call
    imports torch's symbolic-shape machinery: half a second).
    """
    sizes = [n_in, *hidden, n_out]
    layers: list[torch.nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        with torch.random.fork_rng(devices=[]):
            lin = torch.nn.Linear(a, b)
        last = i == len(sizes) - 2
        with torch.no_grad():
            if generator is not None:
                bound = 1.0 / math.sqrt(a)
                torch.nn.init.uniform_(lin.weight, -bound, bound, generator=generator)
                torch.nn.init.uniform_(lin.bias, -bound, bound, generator=generator)
            else:
                lin.bias.zero_()
        layers.append(lin)
        if not last:
            layers.append(getattr(torch.nn, _ACTIVATIONS[activation][1])())
    return torch.nn.Sequential(*layers)


def _linear_layers(model: torch.nn.Sequential) -> list[torch.nn.Linear]:
    return [m for m in model if isinstance(m, torch.nn.Linear)]


class SensorimotorMap(RegressorMixin, BaseEstimator):
    """A small MLP regressor for the forward map ``q -> v`` or the inverse map ``v -> q``.

    Parameters
    ----------
    hidden : sequence of int, default=(64, 64)
        Width of each hidden layer.
    activation : {"tanh", "relu", "silu"}, default="tanh"
        Hidden non-linearity; tanh gives the smooth maps that joint-to-VCS maps are.
    max_epochs : int, default=600
        Most passes over the training split.
    patience : int or None, default=60
        Stop when the validation loss has not improved for this many epochs; the weights of
        the best epoch are restored in any case. None trains all ``max_epochs`` (a fixed
        budget, as :mod:`vcs.maps.figure6` compares two learners).
    batch_size : int, default=128
        Samples per Adam step.
    learning_rate : float, default=3e-3
        Initial Adam step size.
    schedule : {"plateau", "cosine"}, default="plateau"
        How the step size falls. ``"plateau"``: halved whenever the validation loss stalls
        for ``max(5, patience // 4)`` epochs (20 without early stopping), down to 1e-3 of
        it. ``"cosine"``: half a cosine from ``learning_rate`` to 1e-3 of it over
        ``max_epochs``, whatever the loss does: a fixed budget, so ``patience`` does not
        stop it early (its early epochs at the full rate are noisy on purpose), and the
        best held-out epoch is restored as ever. On the maps of :func:`vcs.discover` it
        reaches in 300 epochs the held-out error the plateau schedule reaches in 600
        (docs/benchmarks.md).
    weight_decay : float, default=0.0
        Adam's L2 penalty.
    input_scale : {"per_input", "shared"}, default="per_input"
        How the inputs are standardised. ``"per_input"``: each to zero mean and unit
        variance, for inputs in different units (joints, VCS axes). ``"shared"``: each to zero
        mean, then all divided by one scale, the root mean variance of the inputs; for inputs
        in one unit, such as pixels. Scaling each pixel by its own spread inflates the pixels
        a robot seldom covers into outliers: a pixel lit in one sighting of ``n`` stands
        about ``sqrt(n)`` deviations out, and figure 6's learner on images was 1.7x (2-link
        arm) to 7x (disk) less accurate for it.
    output_scale : {"per_output", "shared"}, default="per_output"
        The same for the outputs, which the loss weighs in standardised units: ``"shared"``
        for outputs in one unit, such as the pixels a picture model predicts
        (:class:`vcs.maps.PictureModel`), so that the loss is the picture's own distance.
    validation_fraction : float, default=0.2
        Share of the samples held out (a seeded random split) for early stopping and for
        :attr:`validation_rmse_`; 0 trains on everything, without early stopping.
    random_state : int, default=0
        Seed of the split, the initial weights and the batch order. On CPU the same seed
        gives the same map, bit for bit.
    device : str or torch.device, optional
        Where to train; default CUDA when available, else CPU. Predictions always come back
        as numpy arrays.

    Attributes
    ----------
    n_features_in_ : int
        Inputs per sample.
    n_outputs_ : int
        Outputs per sample.
    x_mean_, x_scale_ : ndarray of shape (n_features_in_,)
        Input standardisation (a constant input column has scale 1; with
        ``input_scale="shared"`` every column has the same scale).
    y_mean_, y_scale_ : ndarray of shape (n_outputs_,)
        Output standardisation (with ``output_scale="shared"`` one scale for all).
    history_ : dict of str to list of float
        Per epoch: ``"train_loss"`` and ``"val_loss"`` (mean squared error in standardised
        units), ``"val_rmse"`` (RMS error over the validation split and all outputs, in
        output units), ``"lr"``, and ``"eval_rmse"`` on ``eval_set`` when one is given.
    best_epoch_ : int
        Epoch (0-based) whose weights were kept.
    n_epochs_ : int
        Epochs actually run.
    validation_rmse_ : ndarray of shape (n_outputs_,)
        Held-out RMS error of each output at the best epoch, in output units (the units of q
        for the inverse map); NaN without a validation split.
    device_ : str
        The device used for training.

    Notes
    -----
    Loss: mean squared error on standardised outputs, so that every output counts alike
    whatever its units. Early stopping follows Prechelt (1998): train while the held-out loss
    improves, then keep the weights of the best held-out epoch.
    """

    #: Per linear layer, its weight ``(in, out)`` and bias ``(out,)``, float32: what
    #: :meth:`predict` runs on.
    layers_: list[tuple[NDArray[np.float32], NDArray[np.float32]]]
    _model: torch.nn.Sequential | None

    def __init__(
        self,
        *,
        hidden: Sequence[int] = (64, 64),
        activation: Activation = "tanh",
        max_epochs: int = 600,
        patience: int | None = 60,
        batch_size: int = 128,
        learning_rate: float = 3e-3,
        schedule: Schedule = "plateau",
        weight_decay: float = 0.0,
        input_scale: InputScale = "per_input",
        output_scale: OutputScale = "per_output",
        validation_fraction: float = 0.2,
        random_state: int = 0,
        device: str | torch.device | None = None,
    ) -> None:
        self.hidden = hidden
        self.activation = activation
        self.max_epochs = max_epochs
        self.patience = patience
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.schedule = schedule
        self.weight_decay = weight_decay
        self.input_scale = input_scale
        self.output_scale = output_scale
        self.validation_fraction = validation_fraction
        self.random_state = random_state
        self.device = device

    # -- checks ---------------------------------------------------------------------------

    def _check_params(self) -> None:
        def positive_int(name: str, value: Any) -> None:
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")

        hidden = tuple(self.hidden)
        for width in hidden:
            positive_int("hidden", width)
        positive_int("max_epochs", self.max_epochs)
        positive_int("batch_size", self.batch_size)
        if self.patience is not None:
            positive_int("patience", self.patience)
        if self.activation not in _ACTIVATIONS:
            raise InputError(
                f"activation must be one of {sorted(_ACTIVATIONS)}, got {self.activation!r}"
            )
        if not 0.0 <= float(self.validation_fraction) < 1.0:
            raise InputError(
                f"validation_fraction must be in [0, 1), got {self.validation_fraction!r}"
            )
        check_seed("random_state", self.random_state)
        check_number("learning_rate", self.learning_rate, minimum=0.0, inclusive=False)
        check_number("weight_decay", self.weight_decay, minimum=0.0)
        check_choice("input_scale", self.input_scale, get_args(InputScale))
        check_choice("output_scale", self.output_scale, get_args(OutputScale))
        check_choice("schedule", self.schedule, get_args(Schedule))

    def _check_fitted(self) -> None:
        if not hasattr(self, "layers_"):
            raise NotFittedError(
                "this SensorimotorMap is not trained yet; call fit (or discover) before predict"
            )

    @property
    def model_(self) -> torch.nn.Sequential:
        """The trained net as torch's module, on :attr:`device_` (built from
        :attr:`layers_` on first use after a load: predicting needs no torch)."""
        self._check_fitted()
        model = getattr(self, "_model", None)
        if model is None:
            model = _build_mlp(
                self.n_features_in_, self.hidden, self.n_outputs_, self.activation, None
            )
            with torch.no_grad():
                for (w, b), lin in zip(self.layers_, _linear_layers(model), strict=True):
                    lin.weight.copy_(torch.from_numpy(np.ascontiguousarray(w.T)))
                    lin.bias.copy_(torch.from_numpy(b))
            model = self._model = model.to(self.device_).eval()
        return model

    @model_.setter
    def model_(self, model: torch.nn.Sequential) -> None:
        # The numpy copy of the weights is what predict runs on.
        self._model = model
        self.layers_ = [
            (
                lin.weight.detach().cpu().numpy().astype(np.float32).T.copy(),
                lin.bias.detach().cpu().numpy().astype(np.float32).copy(),
            )
            for lin in _linear_layers(model)
        ]

    # -- training -------------------------------------------------------------------------

    def fit(
        self,
        X: ArrayLike,
        y: ArrayLike,
        *,
        eval_set: tuple[ArrayLike, ArrayLike] | None = None,
        on_epoch: EpochCallback | None = None,
    ) -> SensorimotorMap:
        """Train the MLP on ``(X, y)``.

        A small net on the CPU trains on one torch thread (restored afterwards): its steps
        are too small for threads to share (see ``_ONE_THREAD_BELOW``).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Inputs (``q`` for the forward map, ``v`` for the inverse map).
        y : array-like of shape (n_samples, n_outputs) or (n_samples,)
            Targets.
        eval_set : (X_eval, y_eval), optional
            Extra held-out data, never used for training or early stopping, whose RMS error
            in output units is recorded every epoch in ``history_["eval_rmse"]`` (the
            convergence curves of figure 6).
        on_epoch : callable, optional
            Called after every epoch as ``on_epoch(epoch, max_epochs, val_rmse)`` (a progress
            bar; ``val_rmse`` is the held-out RMS error over all outputs, NaN without a split).

        Returns
        -------
        self : SensorimotorMap

        Raises
        ------
        InputError
            Bad parameters; ``X`` or ``y`` not 2-D, of different lengths, NaN or infinite;
            too few samples for the validation split.
        """
        self._check_params()
        Xa = _as_matrix(X, "X")
        with _torch_threads(self._threads(Xa.shape[1])):
            return self._fit(Xa, y, eval_set, on_epoch)

    def _threads(self, n_in: int) -> int | None:
        """Torch threads to train on: one for a small net on the CPU, else torch's own."""
        first_layer = n_in * int(tuple(self.hidden)[0] if len(self.hidden) else 1)
        small = first_layer * int(self.batch_size) < _ONE_THREAD_BELOW
        return 1 if small and pick_device(self.device).type == "cpu" else None

    def _fit(
        self,
        Xa: NDArray[np.float64],
        y: ArrayLike,
        eval_set: tuple[ArrayLike, ArrayLike] | None,
        on_epoch: EpochCallback | None,
    ) -> SensorimotorMap:
        ya = _as_matrix(y, "y")
        n = Xa.shape[0]
        if ya.shape[0] != n:
            raise InputError(f"X has {n} samples but y has {ya.shape[0]}")
        n_val = int(round(float(self.validation_fraction) * n))
        if self.validation_fraction > 0:
            n_val = max(1, n_val)
        if n - n_val < 2:
            raise InputError(
                f"{n} samples leave {n - n_val} for training (validation_fraction = "
                f"{self.validation_fraction}); at least 2 are needed"
            )
        eval_xy = None
        if eval_set is not None:
            ex = _as_matrix(eval_set[0], "eval_set X", Xa.shape[1])
            ey = _as_matrix(eval_set[1], "eval_set y", ya.shape[1])
            if len(ex) != len(ey):
                raise InputError(f"eval_set: {len(ex)} inputs but {len(ey)} targets")
            eval_xy = (ex, ey)

        device = pick_device(self.device)
        seed = int(self.random_state)
        split_rng = np.random.default_rng(seed)
        order = split_rng.permutation(n)
        val_idx, train_idx = order[:n_val], order[n_val:]
        # Standardise with the training split only: the held-out error must not have seen it.
        self.x_mean_, self.x_scale_ = _standardiser(
            Xa[train_idx], shared=self.input_scale == "shared"
        )
        self.y_mean_, self.y_scale_ = _standardiser(
            ya[train_idx], shared=self.output_scale == "shared"
        )
        self.n_features_in_ = Xa.shape[1]
        self.n_outputs_ = ya.shape[1]

        def tensor(a: NDArray[np.float64]) -> torch.Tensor:
            return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32), device=device)

        xs, ys = self._scale_x(Xa), (ya - self.y_mean_) / self.y_scale_
        x_tr, y_tr = tensor(xs[train_idx]), tensor(ys[train_idx])
        x_va, y_va = tensor(xs[val_idx]), tensor(ys[val_idx])
        generator = torch.Generator().manual_seed(seed)
        model = _build_mlp(
            self.n_features_in_,
            tuple(int(h) for h in self.hidden),
            self.n_outputs_,
            str(self.activation),
            generator,
        ).to(device)
        optimiser = torch.optim.Adam(
            model.parameters(), lr=float(self.learning_rate), weight_decay=float(self.weight_decay)
        )
        stall = 20 if self.patience is None else max(5, int(self.patience) // 4)
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimiser, factor=0.5, patience=stall, min_lr=_MIN_RATE * float(self.learning_rate)
        )
        y_scale_t = torch.as_tensor(self.y_scale_, dtype=torch.float32, device=device)
        x_ev = tensor(self._scale_x(eval_xy[0])) if eval_xy is not None else None
        y_ev = tensor(eval_xy[1]) if eval_xy is not None else None
        y_mean_t = torch.as_tensor(self.y_mean_, dtype=torch.float32, device=device)

        history: dict[str, list[float]] = {
            "train_loss": [],
            "val_loss": [],
            "val_rmse": [],
            "lr": [],
        }
        if eval_xy is not None:
            history["eval_rmse"] = []
        best_loss, best_epoch, best_state = math.inf, 0, copy.deepcopy(model.state_dict())
        n_train, batch = len(train_idx), int(self.batch_size)
        epoch = -1
        cosine = self.schedule == "cosine"
        for epoch in range(int(self.max_epochs)):
            if cosine:
                rate = cosine_rate(float(self.learning_rate), epoch, int(self.max_epochs))
                for group in optimiser.param_groups:
                    group["lr"] = rate
            model.train()
            perm = torch.randperm(n_train, generator=generator).to(device)
            for start in range(0, n_train, batch):
                rows = perm[start : start + batch]
                loss = torch.mean((model(x_tr[rows]) - y_tr[rows]) ** 2)
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                optimiser.step()
            model.eval()
            with torch.no_grad():
                train_loss = float(torch.mean((model(x_tr) - y_tr) ** 2))
                if n_val:
                    err = model(x_va) - y_va
                    val_loss = float(torch.mean(err**2))
                    val_rmse = float(torch.sqrt(torch.mean((err * y_scale_t) ** 2)))
                else:
                    val_loss, val_rmse = train_loss, math.nan
                if x_ev is not None and y_ev is not None:
                    pred = model(x_ev) * y_scale_t + y_mean_t
                    history["eval_rmse"].append(float(torch.sqrt(torch.mean((pred - y_ev) ** 2))))
            history["train_loss"].append(train_loss)
            history["val_loss"].append(val_loss)
            history["val_rmse"].append(val_rmse)
            history["lr"].append(float(optimiser.param_groups[0]["lr"]))
            if on_epoch is not None:
                on_epoch(epoch, int(self.max_epochs), val_rmse)
            if not cosine:
                scheduler.step(val_loss)
            if not n_val:
                best_epoch = epoch
                continue
            if val_loss < best_loss:
                best_loss, best_epoch = val_loss, epoch
                best_state = copy.deepcopy(model.state_dict())
            elif (
                not cosine
                and self.patience is not None
                and epoch - best_epoch >= int(self.patience)
            ):
                break
        if n_val:
            model.load_state_dict(best_state)
        else:
            best_state = model.state_dict()
        model.eval()
        self.model_ = model
        self.device_ = str(device)
        self.history_ = history
        self.best_epoch_ = int(best_epoch)
        self.n_epochs_ = int(epoch + 1)
        if n_val:
            held_out = self.predict(Xa[val_idx]) - ya[val_idx]
            self.validation_rmse_ = np.sqrt(np.mean(held_out**2, axis=0))
        else:
            self.validation_rmse_ = np.full(self.n_outputs_, np.nan)
        return self

    # -- prediction -----------------------------------------------------------------------

    def _scale_x(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        return (X - self.x_mean_) / self.x_scale_

    def predict(self, X: ArrayLike) -> NDArray[np.float64]:
        """Map inputs to outputs.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features_in_)

        Returns
        -------
        ndarray of shape (n_samples, n_outputs_)

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        InputError
            ``X`` of the wrong width, NaN or infinite.
        """
        self._check_fitted()
        Xa = _as_matrix(X, "X", self.n_features_in_)
        # In numpy, in float32 as trained: a loaded map predicts without importing torch.
        h = self._scale_x(Xa).astype(np.float32)
        activation = _ACTIVATIONS[self.activation][0]
        last = len(self.layers_) - 1
        for k, (w, b) in enumerate(self.layers_):
            h = h @ w + b
            if k < last:
                h = activation(h)
        return h.astype(np.float64) * self.y_scale_ + self.y_mean_

    # -- plain-array state, for files that must not be pickled ----------------------------

    def to_arrays(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """The trained map as JSON-able settings and plain numpy arrays.

        Returns
        -------
        config : dict
            Hyper-parameters, sizes, ``best_epoch``, ``n_epochs`` and ``validation_rmse``.
        arrays : dict of str to ndarray
            ``x_mean``, ``x_scale``, ``y_mean``, ``y_scale`` (float64) and, for every linear
            layer ``i``, ``layer{i}.weight`` of shape (out, in) and ``layer{i}.bias``
            (float32, as trained).
        """
        self._check_fitted()
        config = {
            "hidden": [int(h) for h in self.hidden],
            "activation": str(self.activation),
            "n_features_in": int(self.n_features_in_),
            "n_outputs": int(self.n_outputs_),
            "best_epoch": int(self.best_epoch_),
            "n_epochs": int(self.n_epochs_),
            "validation_rmse": [float(x) for x in self.validation_rmse_],
            "params": {
                "max_epochs": int(self.max_epochs),
                "patience": None if self.patience is None else int(self.patience),
                "batch_size": int(self.batch_size),
                "learning_rate": float(self.learning_rate),
                "schedule": str(self.schedule),
                "weight_decay": float(self.weight_decay),
                "input_scale": str(self.input_scale),
                "output_scale": str(self.output_scale),
                "validation_fraction": float(self.validation_fraction),
                "random_state": int(self.random_state),
            },
        }
        arrays: dict[str, NDArray[Any]] = {
            "x_mean": np.asarray(self.x_mean_, dtype=np.float64),
            "x_scale": np.asarray(self.x_scale_, dtype=np.float64),
            "y_mean": np.asarray(self.y_mean_, dtype=np.float64),
            "y_scale": np.asarray(self.y_scale_, dtype=np.float64),
        }
        for i, (w, b) in enumerate(self.layers_):
            arrays[f"layer{i}.weight"] = np.ascontiguousarray(w.T)
            arrays[f"layer{i}.bias"] = b.copy()
        return config, arrays

    @staticmethod
    def array_shapes(config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        """The shape every array of :meth:`to_arrays` must have for ``config``, so a file can
        be checked before any array is read."""
        n_in, n_out = int(config["n_features_in"]), int(config["n_outputs"])
        sizes = [n_in, *(int(h) for h in config["hidden"]), n_out]
        shapes: dict[str, tuple[int, ...]] = {
            "x_mean": (n_in,),
            "x_scale": (n_in,),
            "y_mean": (n_out,),
            "y_scale": (n_out,),
        }
        for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            shapes[f"layer{i}.weight"] = (b, a)
            shapes[f"layer{i}.bias"] = (b,)
        return shapes

    @classmethod
    def from_arrays(
        cls,
        config: dict[str, Any],
        arrays: dict[str, NDArray[Any]],
        *,
        device: str | torch.device | None = "cpu",
    ) -> SensorimotorMap:
        """Rebuild a trained map from :meth:`to_arrays` output (no training, no pickle).

        Raises
        ------
        InputError
            Missing arrays or arrays whose shapes do not match ``config``.
        """
        try:
            shapes = cls.array_shapes(config)
            params = dict(config.get("params", {}))
            m = cls(
                hidden=tuple(int(h) for h in config["hidden"]),
                activation=config["activation"],
                device=device,
                **params,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"map config is incomplete or malformed ({exc!r})") from exc
        for name, shape in shapes.items():
            if name not in arrays:
                raise InputError(f"map arrays lack {name!r}")
            if tuple(arrays[name].shape) != shape:
                raise InputError(
                    f"map array {name!r} has shape {tuple(arrays[name].shape)}, expected {shape}"
                )
        m._check_params()
        n_layers = len(m.hidden) + 1
        m.layers_ = [
            (
                np.asarray(arrays[f"layer{i}.weight"], dtype=np.float32).T.copy(),
                np.asarray(arrays[f"layer{i}.bias"], dtype=np.float32).copy(),
            )
            for i in range(n_layers)
        ]
        m._model = None  # torch's module is built on first use (model_)
        # The CPU without asking torch (not imported to predict); None picks CUDA when there.
        m.device_ = "cpu" if device == "cpu" else str(pick_device(device))
        m.x_mean_ = np.asarray(arrays["x_mean"], dtype=np.float64)
        m.x_scale_ = np.asarray(arrays["x_scale"], dtype=np.float64)
        m.y_mean_ = np.asarray(arrays["y_mean"], dtype=np.float64)
        m.y_scale_ = np.asarray(arrays["y_scale"], dtype=np.float64)
        m.n_features_in_ = int(config["n_features_in"])
        m.n_outputs_ = int(config["n_outputs"])
        m.best_epoch_ = int(config.get("best_epoch", 0))
        m.n_epochs_ = int(config.get("n_epochs", 0))
        m.validation_rmse_ = np.asarray(
            config.get("validation_rmse", [math.nan] * m.n_outputs_), dtype=np.float64
        )
        m.history_ = {}
        return m
