"""Judging a JPEG picture's query residual: the sightings compressed as it was.

A JPEG's blocks and ringing add to a picture's difference from every sighting, which was not
compressed, and on a floor without texture that difference is all the query's acceptance
has to go by: at quality 70 on the built-in 2-link arm, 99% of the pictures were called
unfamiliar. Compressing the picture's neighbours alike puts the artefacts on both sides; what
is left (the artefacts of one pose against another's) is measured once per quality on the
sightings themselves, left out one at a time as the query threshold is, and taken out of
the residual as sensor noise is (their squares add).

Where the still pixels show no texture, a camera nudged by a pixel shows only in this
residual, and a JPEG may hide it: on the built-in 2-link arm at 64 x 64, a 1-px nudge leaves
13.6 in the median (10.8 in the 5th percentile), JPEG 70 alone 4.3 (7.9 in the 99th
percentile), and JPEG 75 over noise 4 about 20, which hides it. Such pictures are refused
with a line that says why (:meth:`CompressedQuery.judged`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vcs.maps.query import VisualQuery, reconstruction_weights
from vcs.sense.camera_model import REMEDY, CameraModel, Compression

__all__ = ["CompressedQuery"]


class Sighted(Protocol):
    """What :class:`CompressedQuery` reads of an i-representation: its sightings, their
    query and their camera (an :class:`~vcs.irep.representation.IRepresentation` is one)."""

    @property
    def images(self) -> NDArray[np.uint8]: ...
    @property
    def image_shape(self) -> tuple[int, ...]: ...
    @property
    def n_fitted(self) -> int: ...
    @property
    def querier(self) -> VisualQuery: ...
    @property
    def camera(self) -> CameraModel: ...


#: Sightings the floor of a quality is measured on (fewer for larger pictures, down to a
#: sixth of this: each costs a dozen JPEG round trips), and its quantile (the threshold's).
#: 128 sightings read the share of nudges passing at quality 70 to 72 as 1.6% to 7% from key
#: to key; 384 read 1.3% to 3.1%.
_CALIBRATION_SIGHTINGS = 384
_CALIBRATION_PIXELS = 384 * 64 * 64
_FLOOR_QUANTILE = 0.99
#: Grey levels of sensor noise a floor is measured for at a time.
_NOISE_BIN = 1.0
#: The nudge, in pixels, a JPEG picture must leave visible where the camera model cannot
#: register one, and the share of sightings so nudged that may pass the query threshold.
_NUDGE = 1.0
_NUDGE_SHARE = 0.05


class CompressedQuery:
    """The query residuals of JPEG pictures of one i-representation, judged against its
    sightings compressed alike; what the JPEG alone leaves is measured once per quality."""

    def __init__(self, irep: Sighted) -> None:
        self.irep = irep
        self._floors: dict[tuple[int, int], tuple[float, bool]] = {}

    def residuals(
        self,
        features: NDArray[np.floating],
        neighbours: NDArray[np.int64],
        compressions: list[Compression],
    ) -> NDArray[np.float64]:
        """Normalised residuals of JPEG pictures (their ``features``, one row each)
        reconstructed from their ``neighbours``' sightings taken as each picture was
        (:meth:`Compression.imitate`), with weights solved afresh for those."""
        querier = self.irep.querier
        n, k = neighbours.shape
        if all(c is compressions[0] for c in compressions):
            # One camera for every row (the calibration's): each sighting taken once.
            used, where = np.unique(neighbours, return_inverse=True)
            taken = querier.preprocess(compressions[0].imitate(self.irep.images[used]))
            nb_features = np.asarray(taken, dtype=np.float64)[where.reshape(n, k)]
        else:
            pairs = zip(compressions, neighbours, strict=True)
            alike = np.concatenate([c.imitate(self.irep.images[nb]) for c, nb in pairs])
            nb_features = np.asarray(querier.preprocess(alike), dtype=np.float64)
            nb_features = nb_features.reshape(n, k, -1)
        x = np.asarray(features, dtype=np.float64)
        ones = np.asarray(querier.preprocess(np.full((1, *self.irep.image_shape), 255, np.uint8)))
        for _ in range(2):
            w = reconstruction_weights(x, nb_features, querier.reg)
            rec = np.einsum("nk,nkd->nd", w, nb_features)
            x = _relight(x, rec, ones[0].astype(np.float64))
        return np.asarray(np.linalg.norm(x - rec, axis=1) / querier.residual_scale_)

    def floor(self, quality: int, noise_std: float = 0.0) -> float:
        """What compression at ``quality`` of pictures with ``noise_std`` grey levels of
        sensor noise (beyond the sightings') alone leaves in a residual (:meth:`residuals`):
        the 99th percentile over sightings so noised and compressed, each left out of its own
        neighbours. A JPEG quantises noise into blocks, so the two are measured together;
        the noise is binned to :data:`_NOISE_BIN` grey levels, each bin measured once."""
        return self._calibration(quality, noise_std)[0]

    def hides_nudge(self, quality: int, noise_std: float = 0.0) -> bool:
        """Whether pictures so compressed and noised (:meth:`floor`) would hide a nudge of
        the camera by :data:`_NUDGE` pixel: more than :data:`_NUDGE_SHARE` of the
        sightings, nudged down and right and so taken, would pass the query threshold."""
        return self._calibration(quality, noise_std)[1]

    def _calibration(self, quality: int, noise_std: float) -> tuple[float, bool]:
        extra = max(float(noise_std) ** 2 - self.irep.camera.noise_std**2, 0.0) ** 0.5
        key = (int(quality), round(extra / _NOISE_BIN))
        if key not in self._floors:
            irep, querier = self.irep, self.irep.querier
            h, w = irep.image_shape[:2]
            count = int(
                np.clip(
                    _CALIBRATION_PIXELS // (h * w),
                    _CALIBRATION_SIGHTINGS // 6,
                    _CALIBRATION_SIGHTINGS,
                )
            )
            step = max(1, irep.n_fitted // count)
            rows = np.arange(0, irep.n_fitted, step)[:count]
            rng = np.random.default_rng(key[1])
            as_taken = Compression(int(quality), np.ones(3), np.zeros(3))

            def left_out(pictures: NDArray[np.uint8]) -> NDArray[np.float64]:
                noisy = pictures.astype(np.float32)
                noisy += rng.normal(0.0, key[1] * _NOISE_BIN, noisy.shape).astype(np.float32)
                taken = as_taken.imitate(np.clip(np.rint(noisy), 0, 255).astype(np.uint8))
                features = querier.preprocess(taken)
                _, _, neighbours, _ = querier.locate_features(features, exclude=rows)
                return self.residuals(features, neighbours, [as_taken] * len(rows))

            images = irep.images[rows]
            floor = float(np.quantile(left_out(images), _FLOOR_QUANTILE))
            n = int(_NUDGE)
            passed = []
            for axis in (1, 2):  # down, right
                nudged = np.concatenate(
                    [np.take(images, [0] * n, axis=axis), np.delete(images, np.s_[-n:], axis)],
                    axis=axis,
                )
                judged = np.sqrt(np.maximum(left_out(nudged) ** 2 - floor**2, 0.0))
                passed.append(float(np.mean(judged <= querier.threshold_)))
            self._floors[key] = (floor, float(np.mean(passed)) > _NUDGE_SHARE)
        return self._floors[key]

    def judged(
        self,
        features: NDArray[np.floating],
        neighbours: NDArray[np.int64],
        compressions: list[Compression | None],
        noise_std: NDArray[np.float64] | None,
        judged: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], list[str | None]]:
        """The residuals to judge, and what makes a row unknown whatever its residual.

        A JPEG picture's residual is taken against its neighbours taken alike, less what
        its quality and its noise alone leave (squares subtracted); the other rows keep
        ``judged``. Where the camera model cannot register a nudge (a plain floor) and what
        the JPEG and noise leave would hide a nudge of :data:`_NUDGE` pixel
        (:meth:`hides_nudge`), the row is refused with a line that says so.
        """
        out = np.array(judged, dtype=np.float64)
        problems: list[str | None] = [None] * len(out)
        rows = np.flatnonzero([c is not None for c in compressions])
        if not rows.size:
            return out, problems
        taken = [c for c in compressions if c is not None]
        r = self.residuals(np.asarray(features)[rows], neighbours[rows], taken)
        noise = np.zeros(len(rows)) if noise_std is None else np.asarray(noise_std)[rows]
        floors = np.array([self.floor(c.quality, n) for c, n in zip(taken, noise, strict=True)])
        out[rows] = np.sqrt(np.maximum(r * r - floors**2, 0.0))
        if not self.irep.camera.registrable:
            for i, row in enumerate(rows):
                if self.hides_nudge(taken[i].quality, noise[i]):
                    problems[row] = (
                        f"the picture is JPEG-compressed (quality {taken[i].quality}) over "
                        f"{noise[i]:.1f} grey levels of noise, which hides a nudge of the "
                        f"camera by {_NUDGE:g} pixel where the floor shows no texture to see "
                        "one by: send the frames less compressed (a higher quality, or raw), "
                        f"put texture where the robot never goes, or if the camera moved, "
                        f"{REMEDY}"
                    )
        return out, problems


def _relight(
    x: NDArray[np.float64], target: NDArray[np.float64], ones: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Features ``x`` (one picture a row) under the per-channel gain and offset that bring
    them nearest ``target``, least squares; ``ones`` are a white picture's features.

    A JPEG quantises a flat floor's colour, so the light :meth:`CameraModel.correct` reads
    off it is only good to a grey level or so (a gain 0.6% off on blue at quality 75 over
    noise 4), and the residual unit of noise-free sightings is a small part of one grey
    level over the picture. The features are linear in the pixels, so the light is refit
    here against the whole reconstruction; six numbers cannot take up a pose or a nudge.
    """
    out = np.empty_like(x)
    for c in range(3):
        xc, tc, oc = x[:, c::3], target[:, c::3], ones[c::3]
        for row in range(len(x)):
            design = np.stack([xc[row], oc], axis=1)
            (gain, offset), *_ = np.linalg.lstsq(design, tc[row], rcond=None)
            out[row, c::3] = gain * xc[row] + offset * oc
    return out
