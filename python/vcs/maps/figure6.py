"""Figure 6 of the paper: learning q from the images directly versus from the VCS coordinates.

The paper trains a multi-layer perceptron to map to the motor parameters ``q`` once from the
raw images and once from the manifold coordinates ``v``, and reports that the error from ``v``
is two orders of magnitude lower and converges faster (section V-C). :func:`figure6` repeats
the experiment with two :class:`~vcs.SensorimotorMap` learners of the same size, the same
training budget and the same seeds, differing only in their input, and returns both held-out
error curves in the units of ``q``.

Each learner gets the input scaling its input calls for. ``v`` is scaled per axis, as the
maps of :func:`vcs.discover` are. The pixels share one scale: scaled each by its own spread,
the pixels a robot seldom covers become outliers, and the learner on images is then 1.7x
(2-link arm) to 7x (disk) less accurate, which would credit the VCS with the difference.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.neighbors import NearestNeighbors

from vcs._names import plot_text
from vcs._progress import progress_bar
from vcs._validation import check_choice, check_number
from vcs.errors import InputError
from vcs.maps.joint_training import fit_jointly
from vcs.maps.sensorimotor import InputScale, SensorimotorMap, _torch_threads, pick_device

__all__ = ["Figure6Result", "figure6", "local_linear_rmse", "plot_figure6"]


@dataclass(frozen=True)
class Figure6Result:
    """Both learners' held-out errors.

    Attributes
    ----------
    image_curve, vcs_curve : ndarray of shape (epochs,)
        RMS error over the test sightings and all joints after each epoch, in q units, for
        the learner on images and the learner on ``v``.
    image_rmse, vcs_rmse : float
        Final test RMS error (at each learner's best validation epoch), in q units.
    image_rmse_per_joint, vcs_rmse_per_joint : ndarray of shape (n_joints,)
    joint_range : ndarray of shape (n_joints,)
        Range of each joint over the sightings, to read the errors as fractions.
    n_train, n_test : int
        Sightings used for training (validation included) and for the test.
    hidden : tuple of int
        Hidden layers of both learners.
    image_learning_rate, vcs_learning_rate : float
        The Adam step size each learner trained with: with its batch size, the pair of
        ``learning_rates`` and ``batch_sizes`` with the lowest validation error.
    image_batch_size, vcs_batch_size : int
        The batch size each learner trained with, chosen with its step size.
    vcs_local_rmse : float
        Test RMS error of ``q`` predicted from ``v`` by a linear fit on each test sighting's
        nearest training sightings in ``v`` (:func:`local_linear_rmse`): how precisely ``v``
        determines ``q``, whatever a learner makes of it.
    train_index, test_index : ndarray of shape (n_train,) and (n_test,)
        Which sightings trained the learners (in the order they were given) and which were
        held out, so that other learners can be trained and judged on the same ones.
    image_input_scale : {"shared", "per_input"}
        How the learner on images scaled its pixels (:class:`~vcs.SensorimotorMap`'s
        ``input_scale``).
    """

    image_curve: NDArray[np.float64]
    vcs_curve: NDArray[np.float64]
    image_rmse: float
    vcs_rmse: float
    image_rmse_per_joint: NDArray[np.float64]
    vcs_rmse_per_joint: NDArray[np.float64]
    joint_range: NDArray[np.float64]
    n_train: int
    n_test: int
    hidden: tuple[int, ...]
    image_learning_rate: float
    vcs_learning_rate: float
    vcs_local_rmse: float
    train_index: NDArray[np.int64]
    test_index: NDArray[np.int64]
    image_input_scale: InputScale
    image_batch_size: int
    vcs_batch_size: int

    @property
    def ratio(self) -> float:
        """``image_rmse / vcs_rmse``: how many times lower the error from ``v`` is."""
        return float(self.image_rmse / self.vcs_rmse) if self.vcs_rmse > 0 else float("inf")


def figure6(
    images: ArrayLike,
    q: ArrayLike,
    v: ArrayLike,
    *,
    hidden: Sequence[int] = (64, 64),
    epochs: int = 200,
    learning_rates: Sequence[float] | Mapping[str, Sequence[float]] = (3e-4, 3e-2),
    batch_sizes: Sequence[int] = (32, 128),
    test_fraction: float = 0.2,
    random_state: int = 0,
    image_input_scale: InputScale = "shared",
    device: str | None = None,
    progress: bool = False,
) -> Figure6Result:
    """Train an MLP on images and one on ``v`` to predict ``q``; compare held-out errors.

    Parameters
    ----------
    images : array-like of shape (N, H, W[, C])
        The sightings; each is flattened and scaled to [0, 1] (uint8) before the learner's
        own standardisation (``image_input_scale``).
    q : array-like of shape (N, n_joints)
        Their commands, the target of both learners.
    v : array-like of shape (N, dof)
        Their VCS coordinates (e.g. ``IRepresentation.v``; the embedding never sees ``q``).
    hidden : sequence of int, default=(64, 64)
        Hidden layers of both learners.
    epochs : int, default=200
        Training budget of both learners (no early stopping: the same number of epochs, the
        weights of the best validation epoch kept).
    learning_rates : sequence of float, default=(3e-4, 3e-2)
        Adam step sizes to try, each with every one of ``batch_sizes``; each learner keeps
        the pair with the lowest validation error (on its own validation split, never the
        test sightings). The two inputs want
        different steps (a 2-D ``v`` takes far larger ones than 12288 pixels), so a single
        shared step size favours whichever input it suits. The default holds the steps the
        pixels and ``v`` chose on the disk robot and the 2-link arm from 1e-4 … 1e-1
        (``benches/figure6.py``); at the single step 3e-3 the learner on the disk's images
        was 4.0x less accurate (0.0146 m against 0.0037). A mapping ``{"image": ...,
        "vcs": ...}`` gives each learner its own steps to try (``vcs demo`` gives each the
        one it chose in every case study, which halves the training).
    batch_sizes : sequence of int, default=(32, 128)
        Batch sizes to try with each step size; each learner keeps the pair with the lowest
        validation error. Within the same epochs a smaller batch takes more steps: a 2-D
        ``v`` uses them (on the disk robot 0.00041 m at 32 against 0.00057 m at 128, both
        at step 3e-2). The learner on images, whose held-out error bottoms out within
        about 80 epochs, is worse at 32 at its own step 3e-4 (0.0053 m against 0.0037).
    test_fraction : float, default=0.2
        Share of the sightings held out for the curves and the final errors.
    random_state : int, default=0
        Seed of the test split and of both learners (the same for both).
    image_input_scale : {"shared", "per_input"}, default="shared"
        Input scaling of the learner on images. ``"per_input"`` scales each pixel by its own
        spread, which handicaps that learner (see the module's notes); it is here to
        measure that. The learner on ``v`` always scales per axis.
    device : str, optional
        Torch device; default CUDA when available.
    progress : bool, default=False
        A progress bar over the two trainings.

    Returns
    -------
    Figure6Result
    """
    imgs = np.asarray(images)
    if imgs.ndim < 2:
        raise InputError(f"images must be a stack (N, ...), got shape {imgs.shape}")
    X_img = imgs.reshape(len(imgs), -1).astype(np.float32)
    if imgs.dtype == np.uint8:
        X_img /= 255.0
    Q = np.asarray(q, dtype=np.float64)
    Q = Q[:, None] if Q.ndim == 1 else Q
    V = np.asarray(v, dtype=np.float64)
    V = V[:, None] if V.ndim == 1 else V
    n = len(X_img)
    if len(Q) != n or len(V) != n:
        raise InputError(f"images ({n}), q ({len(Q)}) and v ({len(V)}) must have one row each")
    if not 0 < test_fraction < 1:
        raise InputError(f"test_fraction must be in (0, 1), got {test_fraction}")
    check_choice("image_input_scale", image_input_scale, get_args(InputScale))
    rates = _rates_per_learner(learning_rates)
    batches = [_check_batch_size(b) for b in batch_sizes]
    if not batches:
        raise InputError("batch_sizes must name at least one batch size")
    settings = {
        name: [(rate, batch) for rate in rates[name] for batch in batches] for name in rates
    }
    order = np.random.default_rng(random_state).permutation(n)
    n_test = max(1, int(round(test_fraction * n)))
    test, train = order[:n_test], order[n_test:]

    def learner(rate: float, batch: int, input_scale: InputScale) -> SensorimotorMap:
        return SensorimotorMap(
            hidden=tuple(hidden),
            max_epochs=int(epochs),
            patience=None,
            batch_size=batch,
            learning_rate=rate,
            input_scale=input_scale,
            random_state=random_state,
            device=device,
        )

    input_scales: dict[str, InputScale] = {"image": image_input_scale, "vcs": "per_input"}

    results = {}
    n_learners = len(settings["image"]) + len(settings["vcs"])
    bar = progress_bar(total=n_learners * int(epochs), desc="figure 6", enabled=progress)
    inputs: dict[str, NDArray[np.floating]] = {"image": X_img, "vcs": V}
    # The image learners one per job (a big first layer each); the v learners of one batch
    # size stacked in one job (their steps are too small to fill a core alone).
    jobs = [("image", [setting]) for setting in settings["image"]] + [
        ("vcs", [(rate, batch) for rate in rates["vcs"]]) for batch in batches
    ]

    def train_job(name: str, group: list[tuple[float, int]]) -> list[SensorimotorMap]:
        X = inputs[name]
        x_train = X[train]
        return fit_jointly(
            [learner(rate, batch, input_scales[name]) for rate, batch in group],
            [x_train] * len(group),
            [Q[train]] * len(group),
            eval_sets=[(X[test], Q[test])] * len(group),
            on_epoch=lambda *_: bar.update(),
        )

    fitted_by: dict[tuple[str, float, int], SensorimotorMap] = {}
    on_cpu = pick_device(device).type == "cpu"
    for (name, group), maps in zip(jobs, _in_parallel(train_job, jobs, on_cpu), strict=True):
        for setting, m in zip(group, maps, strict=True):
            fitted_by[(name, *setting)] = m
    for name in ("image", "vcs"):
        X = inputs[name]
        fitted = [fitted_by[(name, rate, batch)] for rate, batch in settings[name]]
        # Chosen on the learner's own validation split: the test sightings stay unseen.
        best = int(np.argmin([np.mean(m.validation_rmse_**2) for m in fitted]))
        m = fitted[best]
        err = m.predict(X[test]) - Q[test]
        results[name] = (
            np.asarray(m.history_["eval_rmse"]),
            float(np.sqrt(np.mean(err**2))),
            np.sqrt(np.mean(err**2, axis=0)),
            settings[name][best],
        )
    bar.close()
    return Figure6Result(
        image_curve=results["image"][0],
        vcs_curve=results["vcs"][0],
        image_rmse=results["image"][1],
        vcs_rmse=results["vcs"][1],
        image_rmse_per_joint=results["image"][2],
        vcs_rmse_per_joint=results["vcs"][2],
        joint_range=Q.max(axis=0) - Q.min(axis=0),
        n_train=len(train),
        n_test=n_test,
        hidden=tuple(int(h) for h in hidden),
        image_learning_rate=results["image"][3][0],
        vcs_learning_rate=results["vcs"][3][0],
        vcs_local_rmse=local_linear_rmse(V[train], Q[train], V[test], Q[test]),
        train_index=train,
        test_index=test,
        image_input_scale=image_input_scale,
        image_batch_size=results["image"][3][1],
        vcs_batch_size=results["vcs"][3][1],
    )


def _rates_per_learner(
    learning_rates: Sequence[float] | Mapping[str, Sequence[float]],
) -> dict[str, list[float]]:
    """The step sizes each learner tries: the same for both, or each its own."""
    if isinstance(learning_rates, Mapping):
        if set(learning_rates) != {"image", "vcs"}:
            raise InputError(
                f"learning_rates as a mapping needs the keys 'image' and 'vcs', got "
                f"{sorted(learning_rates)}"
            )
        per = {name: learning_rates[name] for name in ("image", "vcs")}
    else:
        per = {"image": learning_rates, "vcs": learning_rates}
    out = {}
    for name, rates in per.items():
        checked = [check_number("learning_rates", r, minimum=0.0, inclusive=False) for r in rates]
        if not checked:
            raise InputError(f"learning_rates must name at least one step size ({name})")
        out[name] = checked
    return out


def _in_parallel(
    train_job: Callable[[str, list[tuple[float, int]]], list[SensorimotorMap]],
    jobs: list[tuple[str, list[tuple[float, int]]]],
    on_cpu: bool,
) -> list[list[SensorimotorMap]]:
    """Each job's learners, the jobs on as many threads as the CPU has cores, torch on one
    thread within each.

    Torch's own threads share each product out and wait for each other after it: when
    another process holds a core they wait for it, and figure 6 on the disk ran 3.6x slower
    on two threads than on one (10 epochs: 19.2 against 5.3 s, one core busy). Whole learners
    on separate threads need no such waiting, and torch releases the GIL inside its products.
    On a GPU the jobs run one after another, as torch's queue orders them anyway.
    """
    workers = max(1, min(len(jobs), os.cpu_count() or 1))
    if workers == 1 or not on_cpu:
        return [train_job(*job) for job in jobs]
    with _torch_threads(1), ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda job: train_job(*job), jobs))


def _check_batch_size(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InputError(f"batch_sizes must hold positive integers, got {value!r}")
    return int(value)


def local_linear_rmse(
    v_train: ArrayLike,
    q_train: ArrayLike,
    v_test: ArrayLike,
    q_test: ArrayLike,
    n_neighbors: int = 15,
) -> float:
    """RMS error of ``q`` at the test points predicted by an affine fit of ``q`` on ``v`` over
    each one's ``n_neighbors`` nearest training points in ``v``.

    A yardstick for a VCS independent of any learner: if ``q`` is a smooth function of
    ``v``, this error is the noise of ``v`` in the units of ``q`` (plus the curvature of the
    map over a neighbourhood), which no learner on ``v`` can be expected to beat by much.
    """
    vt, qt = np.asarray(v_train, float), np.asarray(q_train, float)
    vs, qs = np.asarray(v_test, float), np.asarray(q_test, float)
    vt, vs = (vt[:, None], vs[:, None]) if vt.ndim == 1 else (vt, vs)
    qt, qs = (qt[:, None], qs[:, None]) if qt.ndim == 1 else (qt, qs)
    k = min(int(n_neighbors), len(vt))
    _, idx = NearestNeighbors(n_neighbors=k).fit(vt).kneighbors(vs)
    pred = np.empty_like(qs)
    for i, nb in enumerate(idx):
        design = np.column_stack([np.ones(k), vt[nb] - vs[i]])
        pred[i] = np.linalg.lstsq(design, qt[nb], rcond=None)[0][0]
    return float(np.sqrt(np.mean((pred - qs) ** 2)))


def plot_figure6(
    results: Mapping[str, Figure6Result],
    path: str | Path,
    *,
    units: Mapping[str, str] | None = None,
) -> Path:
    """Convergence curves of both learners, one panel per robot, as the paper's figure 6.

    Parameters
    ----------
    results : mapping of str to Figure6Result
        Robot name to its result; the names (and units) are drawn as given, never as
        mathtext.
    path : str or Path
        PNG to write (atomically).
    units : mapping of str to str, optional
        Unit of q per robot, for the axis label.
    """
    from vcs.io.figures import plt, save_figure

    fig, axes = plt.subplots(
        1, len(results), figsize=(4.8 * len(results), 3.6), squeeze=False, layout="constrained"
    )
    for ax, (name, r) in zip(axes[0], results.items(), strict=True):
        epochs = np.arange(1, len(r.image_curve) + 1)
        ax.semilogy(
            epochs, r.image_curve, color="tab:red", label=f"from images: {r.image_rmse:.3g}"
        )
        ax.semilogy(epochs, r.vcs_curve, color="tab:blue", label=f"from VCS v: {r.vcs_rmse:.3g}")
        ax.set_title(f"{plot_text(name)}: {r.ratio:.1f}x lower error from v")
        ax.set_xlabel("epoch")
        unit = (units or {}).get(name, "q units")
        ax.set_ylabel(f"held-out RMS error of q ({plot_text(unit)})")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(
        f"MLP {list(next(iter(results.values())).hidden)} learning q (paper, fig. 6)", fontsize=9
    )
    return save_figure(fig, path)
