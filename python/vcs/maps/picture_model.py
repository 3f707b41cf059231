"""The robot's picture of itself: what the camera should see at each command, and the command
whose expected picture is nearest a given one.

Visual querying (:mod:`vcs.maps.query`) places a new picture by averaging its nearest
sightings. It cannot be more precise than the sightings are dense where the picture differs
from them only a little: on a 3-link arm seen through 3000 sightings, the sightings nearest a
picture in image distance lie about 11% of the last joint's range away from it, and their
weighted average 5% (``benches/fidelity.py``). Between sightings the pictures change
non-linearly (edges move by pixels), so no local linear or quadratic fit of the pictures on
the commands does better (both measured: 4.8% and 3.8%).

A :class:`PictureModel` learns the pictures as one smooth function of the commands, an MLP
``g: q -> features`` trained on all the sightings (the forward model of developmental
robotics: what moving will look like). A picture is then located by analysis by synthesis:
from the query's estimate, Levenberg-Marquardt finds the command whose expected picture is
nearest the picture (:meth:`PictureModel.locate`). On the 3-link arm this takes the last
joint from 5% to about 1% of its range.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import JointPeriods
from vcs._lazy import LazyModule
from vcs._validation import check_number
from vcs.errors import InputError, NotFittedError
from vcs.maps.joint_training import fit_jointly
from vcs.maps.sensorimotor import EpochCallback, Schedule, SensorimotorMap

if TYPE_CHECKING:
    import torch
else:
    torch = LazyModule("torch")

__all__ = ["PictureModel"]

#: Levenberg-Marquardt iterations of :meth:`PictureModel.locate`: it starts within a few
#: sighting spacings of the answer, where a handful of steps converge.
_LOCATE_ITERATIONS = 15
#: A search that ends this many times farther (in squared distance) from its picture than the
#: model's held-out error is taken to have missed, and retried from the other starts.
_RETRY_FACTOR = 4.0
#: Where :meth:`PictureModel.misfit` passes this, no command the model knows draws the picture.
MISFIT = _RETRY_FACTOR
#: Central-difference step of the Jacobians, in standardised command units (each joint's
#: spread is 1): small beside the distance between sightings, large beside float32 rounding.
_JACOBIAN_STEP = 1e-2
#: How far outside the sighted commands a located command may go, as a share of each
#: joint's range: the model is an extrapolation beyond them.
_OUTSIDE_SHARE = 0.02


class PictureModel:
    """An MLP from motor commands to image features, and pictures located through it.

    Parameters
    ----------
    hidden : sequence of int, default=(256, 256, 256)
        Hidden layers: a picture is hundreds of features, far more than a VCS. From 3000
        sightings, three of 256 locate the 3-link arm's joints within 0.23, 0.45 and 0.76% of
        their ranges (three of 128: 0.33, 0.67, 1.08%), and the SCARA's wrist within 1.7-1.9%
        over three seeds of sightings (2.3% with 128), in about twice the training (both
        measured at 200 epochs of the plateau schedule).
    max_epochs : int, default=300
        Training budget: the net is fitted for this many epochs under a cosine schedule, and
        its best held-out epoch kept (on a seeded validation split). The pictures keep
        improving long after a stalling schedule stops: on a 3-link arm vcs was not tuned on
        (80 px, last link 6 px long) the last joint was located within 2.86% of its range
        after 200 epochs of the plateau schedule at 3e-3, 1.64% after 600, and 1.61% after
        these 300 at 1e-2 (``benches/fidelity.py``).
    patience : int, default=20
        Early-stopping patience under ``schedule="plateau"``.
    learning_rate : float, default=1e-2
        Adam's first step size.
    schedule : {"cosine", "plateau"}, default="cosine"
        How the step size falls (:class:`~vcs.maps.sensorimotor.SensorimotorMap`).
    batch_size : int, default=256
    random_state : int, default=0
    device : str or torch.device, optional
        Where to train (default: CUDA when available).

    Attributes
    ----------
    map_ : SensorimotorMap
        The trained net (SiLU units, outputs on one shared scale so that the loss is the
        pictures' own squared distance).
    joint_low_, joint_high_ : ndarray of shape (n_joints,)
        The sighted range of each joint.
    periods_ : JointPeriods
        The joints that turn full circles: the net sees their cosine and sine, so that the
        pictures it expects close up around the turn, and a search may cross the seam.
    """

    def __init__(
        self,
        *,
        hidden: Sequence[int] = (256, 256, 256),
        max_epochs: int = 300,
        patience: int = 20,
        learning_rate: float = 1e-2,
        schedule: Schedule = "cosine",
        batch_size: int = 256,
        random_state: int = 0,
        device: str | torch.device | None = None,
    ) -> None:
        self.hidden = hidden
        self.max_epochs = max_epochs
        self.patience = patience
        self.learning_rate = learning_rate
        self.schedule = schedule
        self.batch_size = batch_size
        self.random_state = random_state
        self.device = device

    def _new_map(self) -> SensorimotorMap:
        return SensorimotorMap(
            hidden=tuple(self.hidden),
            activation="silu",
            max_epochs=self.max_epochs,
            patience=self.patience,
            learning_rate=self.learning_rate,
            schedule=self.schedule,
            batch_size=self.batch_size,
            output_scale="shared",
            random_state=self.random_state,
            device=self.device,
        )

    def fit(
        self,
        q: ArrayLike,
        features: ArrayLike,
        *,
        periods: JointPeriods | None = None,
        on_epoch: EpochCallback | None = None,
    ) -> PictureModel:
        """Learn the features of the sightings as a function of their commands.

        ``periods`` names the joints that turn full circles (default: none does).

        Raises
        ------
        InputError
            ``q`` and ``features`` not 2-D of one length, NaN or infinite, or too few samples.
        """
        qa = np.asarray(q, dtype=np.float64)
        if qa.ndim != 2:
            raise InputError(f"q must have shape (n_samples, n_joints), got {qa.shape}")
        turns = JointPeriods.none(qa.shape[1]) if periods is None else periods
        if len(turns.periods) != qa.shape[1]:
            raise InputError(f"periods are for {len(turns.periods)} joints, q has {qa.shape[1]}")
        # Through the stacked trainer, whose written-out gradients and flat Adam step take
        # about a third of autograd's time for a net this size (docs/benchmarks.md).
        (self.map_,) = fit_jointly(
            [self._new_map()],
            [turns.encode(qa)],
            [features],
            on_epoch=None if on_epoch is None else lambda _, *args: on_epoch(*args),
        )
        self.joint_low_, self.joint_high_ = qa.min(axis=0), qa.max(axis=0)
        self.periods_ = turns
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "map_"):
            raise NotFittedError("this PictureModel is not fitted yet; call fit(q, features)")

    @property
    def validation_rmse_(self) -> NDArray[np.float64]:
        """Held-out RMS error of each feature, in feature units."""
        self._check_fitted()
        return self.map_.validation_rmse_

    def validation_rows(self, n: int) -> NDArray[np.int64]:
        """The rows of an ``n``-sample training set that the net never trained on (its
        validation split): where its pictures can be judged honestly."""
        n_val = max(1, int(round(float(self.map_.validation_fraction) * n)))
        return np.random.default_rng(int(self.map_.random_state)).permutation(n)[:n_val]

    def predict(self, q: ArrayLike) -> NDArray[np.float64]:
        """The features expected at commands ``q`` of shape (n, n_joints)."""
        self._check_fitted()
        return self.map_.predict(self.periods_.encode(np.asarray(q, dtype=np.float64)))

    def locate(
        self,
        features: ArrayLike,
        start: ArrayLike,
        *,
        alternatives: ArrayLike | None = None,
        iterations: int = _LOCATE_ITERATIONS,
        fixed: Mapping[int, float] | None = None,
    ) -> NDArray[np.float64]:
        """The commands whose expected pictures are nearest ``features``, from ``start``.

        Levenberg-Marquardt on ``|g(q) - x|^2`` for every row at once, each with its own
        damping; a step that does not lower a row's distance is refused and that row's
        damping raised. Commands stay within the sighted range, widened by 2% of each
        joint's range.

        Parameters
        ----------
        features : array-like of shape (n, n_features)
            Pictures' features, as the model was trained on.
        start : array-like of shape (n, n_joints)
            Where to start each (the visual query's estimate).
        alternatives : array-like of shape (n, m, n_joints), optional
            Other starts (the query's neighbours' commands), tried for the rows whose search
            from ``start`` ends farther from its picture than the model's own held-out error
            allows: a start beyond the basin of the right command ends in a look-alike's
            (on the 3-link arm 3 pictures in 600, each off by over 10% of a joint's range).
            The nearest end is kept.
        iterations : int, default=15
        fixed : mapping of int to float, optional
            Joints known as commands (index to value, the same for every row): held there
            while the others are searched, so that they do not make up for a joint the
            picture misplaced.

        Returns
        -------
        ndarray of shape (n, n_joints)
        """
        self._check_fitted()
        m = self.map_
        x = np.asarray(features, dtype=np.float64)
        q0 = np.asarray(start, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != m.n_outputs_:
            raise InputError(f"features must have shape (n, {m.n_outputs_}), got {x.shape}")
        n_joints = len(self.joint_low_)
        if q0.shape != (len(x), n_joints):
            raise InputError(f"start must have shape ({len(x)}, {n_joints}), got {q0.shape}")
        others = None if alternatives is None else np.asarray(alternatives, dtype=np.float64)
        if others is not None:
            self._check_alternatives(others, q0)
        steps = int(check_number("iterations", iterations, minimum=0))
        if len(x) == 0:
            return q0.copy()
        held = {int(j): float(v) for j, v in (fixed or {}).items()}
        if held:
            q0 = q0.copy()
            for j, value in held.items():
                q0[:, j] = value
            if others is not None:
                others = others.copy()
                for j, value in held.items():
                    others[:, :, j] = value
        q, cost = self._search(x, q0, steps, held)
        for j, value in held.items():
            q[:, j] = value  # exactly: the search runs in float32
        if others is None or others.shape[1] == 0:
            return q
        # A search ending well beyond the held-out distance missed.
        retry = np.flatnonzero(cost > _RETRY_FACTOR * self._typical_distance())
        if retry.size:
            k = others.shape[1]
            tries, costs = self._search(
                np.repeat(x[retry], k, axis=0),
                others[retry].reshape(-1, q0.shape[1]),
                steps,
                held,
            )
            tries, costs = tries.reshape(len(retry), k, -1), costs.reshape(len(retry), k)
            best = np.argmin(costs, axis=1)
            better = costs[np.arange(len(retry)), best] < cost[retry]
            q[retry[better]] = tries[np.arange(len(retry)), best][better]
            for j, value in held.items():
                q[:, j] = value
        return q

    def ambiguity(
        self,
        features: ArrayLike,
        located: ArrayLike,
        alternatives: ArrayLike,
        *,
        iterations: int = _LOCATE_ITERATIONS,
    ) -> NDArray[np.float64]:
        """Per picture and joint, how far from ``located`` another command lies whose
        expected picture fits the picture about as well: 0 where every search from
        ``alternatives`` that fits comes back to ``located``.

        A search from each alternative start (the query's neighbours' commands) counts as
        fitting when it ends within :data:`_RETRY_FACTOR` times the model's held-out
        distance, or within twice the located command's own. A picture two poses draw alike
        (a folded arm and its mirror, to the camera) is fitted by both: the answer is then
        as uncertain as they are apart, which no held-out average says (on the 3-link arm
        beside its box, 1 picture in 200 located 93% of the last joint's range away, its
        look-alike fitting as well).

        Parameters
        ----------
        features : array-like of shape (n, n_features)
        located : array-like of shape (n, n_joints)
            The commands :meth:`locate` returned.
        alternatives : array-like of shape (n, m, n_joints)
            The other starts.

        Returns
        -------
        ndarray of shape (n, n_joints), in the joints' units
        """
        self._check_fitted()
        x = np.asarray(features, dtype=np.float64)
        q = np.asarray(located, dtype=np.float64)
        others = np.asarray(alternatives, dtype=np.float64)
        if x.ndim != 2 or q.shape != (len(x), len(self.joint_low_)):
            raise InputError(
                f"features ({x.shape}) and located ({q.shape}) must be one row per picture"
            )
        self._check_alternatives(others, q)
        n, k = others.shape[:2]
        if n == 0 or k == 0:
            return np.zeros_like(q)
        steps = int(check_number("iterations", iterations, minimum=0))
        own = np.sum((self.predict(q) - x) ** 2, axis=1)
        ends, costs = self._search(np.repeat(x, k, axis=0), others.reshape(-1, q.shape[1]), steps)
        ends, costs = ends.reshape(n, k, -1), costs.reshape(n, k)
        fits = costs <= np.maximum(_RETRY_FACTOR * self._typical_distance(), 2.0 * own)[:, None]
        apart = np.abs(self.periods_.difference(ends, q[:, None, :])) * fits[:, :, None]
        return np.asarray(apart.max(axis=1), dtype=np.float64)

    def misfit(self, features: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
        """How far pictures lie from the model's expected pictures at commands ``q``, in
        units of the held-out sightings' typical squared distance (about 1 for a picture
        the model draws as well as it draws its own sightings); rows of ``(n,
        n_features)`` and ``(n, n_joints)``."""
        self._check_fitted()
        x = np.asarray(features, dtype=np.float64)
        qq = np.asarray(q, dtype=np.float64)
        if x.ndim != 2 or qq.shape != (len(x), len(self.joint_low_)):
            raise InputError(f"features ({x.shape}) and q ({qq.shape}) must be one row each")
        return np.sum((self.predict(qq) - x) ** 2, axis=1) / self._typical_distance()

    def _typical_distance(self) -> float:
        """The squared distance a picture lies from its expected one at its own command, on
        the held-out sightings."""
        return float(np.sum(self.map_.validation_rmse_**2))

    def _check_alternatives(self, others: NDArray[np.float64], q: NDArray[np.float64]) -> None:
        if others.ndim != 3 or others.shape[::2] != q.shape:
            raise InputError(
                f"alternatives must have shape ({len(q)}, m, {len(self.joint_low_)}), "
                f"got {others.shape}"
            )

    def _search(
        self,
        x: NDArray[np.float64],
        q0: NDArray[np.float64],
        steps: int,
        held: Mapping[int, float] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Levenberg-Marquardt from ``q0``: the commands and their squared distances from
        ``x`` in feature units; the ``held`` joints (index to command) stay where they are."""
        m = self.map_
        centre, scale = self._search_units()
        span = self.joint_high_ - self.joint_low_
        # A joint that turns full circles has no end to stop at.
        turns = self.periods_.periodic
        low = np.where(turns, -np.inf, (self.joint_low_ - _OUTSIDE_SHARE * span - centre) / scale)
        high = np.where(turns, np.inf, (self.joint_high_ + _OUTSIDE_SHARE * span - centre) / scale)
        free = np.ones(len(centre), dtype=bool)
        for j, value in (held or {}).items():
            low[j] = high[j] = (value - centre[j]) / scale[j]
            free[j] = False
        with torch.no_grad():
            dev = next(m.model_.parameters()).device
            as_t = _tensor_maker(dev)
            net = self._net_of_units(as_t, centre, scale)
            target = as_t((x - m.y_mean_) / m.y_scale_)
            lo_t, hi_t = as_t(low), as_t(high)
            z = torch.clamp(as_t((q0 - centre) / scale), lo_t, hi_t)
            residual = net(z) - target
            cost = (residual**2).sum(dim=1)
            damping = torch.full_like(cost, 1e-3)
            eye = torch.eye(z.shape[1], dtype=z.dtype, device=dev)
            moves, stay = as_t(free.astype(np.float64)), as_t((~free).astype(np.float64))
            for _ in range(steps):
                jac = _jacobians(net, z) * moves  # (n, n_features, n_joints); held: no pull
                normal = jac.transpose(1, 2) @ jac
                grad = (jac.transpose(1, 2) @ residual[:, :, None])[:, :, 0]
                diag = torch.diagonal(normal, dim1=1, dim2=2)
                lhs = normal + damping[:, None, None] * (
                    torch.diag_embed(diag) + 1e-9 * eye * diag.mean(dim=1)[:, None, None]
                )
                if held:
                    # A held joint's row is the identity: its step is its zero gradient.
                    lhs = lhs + torch.diag_embed(stay.expand_as(diag))
                step = torch.linalg.solve(lhs, -grad[:, :, None])[:, :, 0]
                trial = torch.clamp(z + step, lo_t, hi_t)
                trial_residual = net(trial) - target
                trial_cost = (trial_residual**2).sum(dim=1)
                better = trial_cost < cost
                z = torch.where(better[:, None], trial, z)
                residual = torch.where(better[:, None], trial_residual, residual)
                cost = torch.where(better, trial_cost, cost)
                damping = torch.where(better, damping / 3.0, damping * 4.0).clamp(1e-9, 1e9)
        q = self.periods_.wrap(z.cpu().numpy().astype(np.float64) * scale + centre)
        out_scale = float(np.mean(m.y_scale_)) ** 2  # one shared output scale
        return q, cost.cpu().numpy().astype(np.float64) * out_scale

    def _search_units(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The centre and scale of each joint in the search: the net's own input
        standardisation where it reads the command itself, the sighted turn's middle and
        the spread of a uniform turn where it reads a cosine and sine."""
        m = self.map_
        turns = self.periods_
        if not turns.any:
            return m.x_mean_, m.x_scale_
        plain = ~turns.periodic
        n_plain = int(np.count_nonzero(plain))
        centre = (self.joint_low_ + self.joint_high_) / 2
        scale = np.where(turns.periodic, turns.periods / np.sqrt(12.0), 1.0)
        # JointPeriods.encode puts the plain joints' commands first.
        centre[plain], scale[plain] = m.x_mean_[:n_plain], m.x_scale_[:n_plain]
        return centre, scale

    def _net_of_units(
        self, as_t: Any, centre: NDArray[np.float64], scale: NDArray[np.float64]
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """The net as a function of the search's units (standardised features out)."""
        m = self.map_
        turns = self.periods_
        if not turns.any:
            return m.model_  # the search's units are the net's own inputs
        plain, periodic = ~turns.periodic, turns.periodic
        c_t, s_t = as_t(centre), as_t(scale)
        radius = as_t(turns.periods[periodic] / (2 * np.pi))
        mean_t, in_scale_t = as_t(m.x_mean_), as_t(m.x_scale_)
        plain_t, periodic_t = torch.as_tensor(plain), torch.as_tensor(periodic)

        def net(z: torch.Tensor) -> torch.Tensor:
            q = z * s_t + c_t
            angle = q[:, periodic_t] / radius
            # JointPeriods.encode's columns, in torch: plain commands, cosines, sines.
            encoded = torch.cat(
                [q[:, plain_t], radius * torch.cos(angle), radius * torch.sin(angle)], dim=1
            )
            return m.model_((encoded - mean_t) / in_scale_t)

        return net

    # -- plain-array state ----------------------------------------------------------------

    def to_arrays(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """The trained model as JSON-able settings and plain arrays (no pickle)."""
        self._check_fitted()
        config, arrays = self.map_.to_arrays()
        config = {**config, "joint_periods": [float(p) for p in self.periods_.periods]}
        arrays = dict(arrays)
        arrays["joint_low"] = np.asarray(self.joint_low_, dtype=np.float64)
        arrays["joint_high"] = np.asarray(self.joint_high_, dtype=np.float64)
        return config, arrays

    @staticmethod
    def array_shapes(config: dict[str, Any]) -> dict[str, tuple[int, ...]]:
        """The shape of every array of :meth:`to_arrays` for ``config``."""
        shapes = SensorimotorMap.array_shapes(config)
        n_joints = len(picture_periods(config))
        return {**shapes, "joint_low": (n_joints,), "joint_high": (n_joints,)}

    @classmethod
    def from_arrays(
        cls,
        config: dict[str, Any],
        arrays: dict[str, NDArray[Any]],
        *,
        device: str | torch.device | None = "cpu",
    ) -> PictureModel:
        """Rebuild a trained model from :meth:`to_arrays` output.

        Raises
        ------
        InputError
            Missing arrays or arrays whose shapes do not match ``config``.
        """
        for name in ("joint_low", "joint_high"):
            if name not in arrays:
                raise InputError(f"picture model arrays lack {name!r}")
        net = SensorimotorMap.from_arrays(config, arrays, device=device)
        model = cls(hidden=net.hidden, random_state=int(net.random_state), device=device)
        model.map_ = net
        model.joint_low_ = np.asarray(arrays["joint_low"], dtype=np.float64)
        model.joint_high_ = np.asarray(arrays["joint_high"], dtype=np.float64)
        periods = picture_periods(config)
        n_joints = len(periods)
        if model.joint_low_.shape != (n_joints,) or model.joint_high_.shape != (n_joints,):
            raise InputError("picture model joint ranges do not match its inputs")
        model.periods_ = JointPeriods(periods, np.where(periods > 0, model.joint_low_, 0.0))
        if model.periods_.n_encoded != net.n_features_in_:
            raise InputError(
                f"the picture model's net reads {net.n_features_in_} inputs, its "
                f"{n_joints} joints ({int(np.count_nonzero(periods))} turning) give "
                f"{model.periods_.n_encoded}"
            )
        return model


def picture_periods(config: dict[str, Any]) -> NDArray[np.float64]:
    """The joints' periods in a picture model's settings; none wraps in files written
    before periods were stored (the net then reads each joint's command).

    Raises
    ------
    InputError
        Periods that are not non-negative finite numbers.
    """
    given = config.get("joint_periods")
    if given is None:
        return np.zeros(int(config["n_features_in"]))
    if not isinstance(given, list) or not all(
        isinstance(p, int | float) and not isinstance(p, bool) and np.isfinite(p) and p >= 0
        for p in given
    ):
        raise InputError(f"picture model joint_periods is {given!r}, not periods")
    return np.asarray(given, dtype=np.float64)


def _tensor_maker(device: torch.device) -> Any:
    def as_t(a: NDArray[np.float64]) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32), device=device)

    return as_t


def _jacobians(model: Callable[[torch.Tensor], torch.Tensor], z: torch.Tensor) -> torch.Tensor:
    """``d model(z) / d z`` for every row, by central differences: one batched pass for all
    rows and inputs, for the few joints of a robot beside hundreds of features. Exact
    derivatives are not needed: a step is kept only if it lowers the true distance."""
    n, d = z.shape
    offsets = _JACOBIAN_STEP * torch.eye(d, dtype=z.dtype, device=z.device)
    probes = torch.cat([z[:, None, :] + offsets, z[:, None, :] - offsets], dim=1)
    out = model(probes.reshape(2 * n * d, d)).reshape(n, 2, d, -1)
    return ((out[:, 0] - out[:, 1]) / (2 * _JACOBIAN_STEP)).transpose(1, 2)
