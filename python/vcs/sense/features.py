"""The image features that algorithm 1 compares, and the camera's noise.

Raw pixel distance between two renders of a thin link saturates once they stop overlapping;
blurred, downsampled images keep distance growing with pose distance
(:func:`preprocess_images`). The same features serve the neighbourhood graph, the DOF estimate
and visual querying. :func:`estimate_noise_std` measures the sensor noise on the images, which
the DOF estimate discounts.
"""

from __future__ import annotations

import math
import statistics

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError

__all__ = [
    "estimate_noise_std",
    "feature_noise_energy",
    "feature_width",
    "preprocess_images",
    "robust_std",
]


def _downsampled(h: int, w: int, blur: float, downsample: bool) -> tuple[float, int, int, int]:
    """Gaussian sigma, downsampling factor and output height and width for ``h x w`` images."""
    sigma = float(blur) * max(h, w)
    factor = max(1, int(np.floor(sigma))) if downsample else 1
    return sigma, factor, max(1, h // factor), max(1, w // factor)


def feature_width(image_shape: tuple[int, ...], blur: float, *, downsample: bool = True) -> int:
    """Number of features :func:`preprocess_images` makes of one image of ``image_shape``
    (``(H, W)`` or ``(H, W, C)``): what a stored feature matrix must be as wide as.

    Raises
    ------
    InputError
        A negative ``blur`` or an image shape that is not ``(H, W[, C])`` of positive sizes.
    """
    if len(image_shape) not in (2, 3) or min(image_shape) < 1:
        raise InputError(f"image_shape must be (H, W[, C]) of positive sizes, got {image_shape}")
    if not blur >= 0:
        raise InputError(f"blur: must be >= 0, got {blur}")
    _, _, h, w = _downsampled(int(image_shape[0]), int(image_shape[1]), blur, downsample)
    return h * w * (int(image_shape[2]) if len(image_shape) == 3 else 1)


def preprocess_images(
    X: ArrayLike,
    blur: float = 0.09,
    *,
    downsample: bool = True,
    mask: ArrayLike | None = None,
) -> NDArray[np.float32]:
    """Blur, downsample and flatten images so that pixel distance tracks pose distance.

    Parameters
    ----------
    X : array-like of shape (n_samples, height, width) or (n_samples, height, width, channels)
        Images, any real or uint8 dtype; uint8 is scaled to [0, 1].
    blur : float, default=0.09
        Gaussian sigma as a fraction of the larger image side; 0 disables it.
    downsample : bool, default=True
        Reduce by the integer factor ``floor(sigma)`` after blurring: the blur has removed what
        those pixels would carry, and the k-NN search gets that factor squared faster.
    mask : array-like of bool, shape (height, width) or (n_samples, height, width), optional
        Foreground mask; pixels outside it are zeroed before blurring, so static clutter and
        parts that are not the robot do not count in the distance.

    Returns
    -------
    ndarray of shape (n_samples, n_features), float32

    Notes
    -----
    Two renders of a sharp thin link stop growing apart once they no longer overlap, so raw
    pixel distance saturates and geodesics shortcut. Blurring with sigma a few pixels spreads
    each edge so the distance keeps growing with the displacement over a range of a few sigma.
    """
    imgs = np.asarray(X)
    if imgs.ndim not in (3, 4):
        raise InputError(f"X: images must have 3 or 4 dimensions, got shape {imgs.shape}")
    if blur < 0:
        raise InputError(f"blur: must be >= 0, got {blur}")
    n, h, w = imgs.shape[:3]
    channels = imgs.shape[3] if imgs.ndim == 4 else 1
    m = None
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape not in ((h, w), (n, h, w)):
            raise InputError(f"mask: shape {m.shape} does not match images {(n, h, w)}")
        m = np.broadcast_to(m, (n, h, w))
    sigma, factor, out_h, out_w = _downsampled(h, w, blur, downsample)
    down_rows = _axis_operator(h, out_h, sigma, factor)
    down_cols = _axis_operator(w, out_w, sigma, factor)
    scale = np.float32(1.0 / 255.0 if imgs.dtype == np.uint8 else 1.0)
    out = np.empty((n, out_h, out_w, channels), np.float32)
    # A few hundred small images at a time, or as many large ones as fill _CHUNK_BYTES: the
    # float copy of the whole stack is never made (50 frames of 1000 x 1000 were 600 MB).
    chunk = max(1, min(_CHUNK, _CHUNK_BYTES // (4 * h * w * channels)))
    for start in range(0, n, chunk):
        x = imgs[start : start + chunk].astype(np.float32).reshape(-1, h, w, channels)
        if m is not None:
            x *= m[start : start + chunk, :, :, None]
        rows = np.matmul(down_rows, x.reshape(len(x), h, w * channels))
        both = np.matmul(down_cols, rows.reshape(len(x) * out_h, w, channels))
        out[start : start + len(x)] = both.reshape(len(x), out_h, out_w, channels)
    if scale != 1:
        out *= scale
    return out.reshape(n, -1)


#: Images blurred and downsampled per pair of matrix products, at most, and the most bytes
#: their float copy may take.
_CHUNK = 256
_CHUNK_BYTES = 64 << 20


def feature_noise_energy(
    image_shape: tuple[int, ...], blur: float, *, downsample: bool = True, quantile: float = 0.5
) -> float:
    """The squared norm that pixel noise of one grey level's standard deviation adds to the
    features of one ``image_shape`` picture (:func:`preprocess_images`): on average
    (``quantile=0.5``), or at most in all but ``1 - quantile`` of the pictures.

    The features are linear in the pixels, ``L_rows @ image @ L_cols.T`` per channel, so
    i.i.d. noise of variance ``s^2`` adds ``s^2 |L_rows|_F^2 |L_cols|_F^2`` per channel on
    average (in the features' units, grey levels / 255): what a noisier picture's
    reconstruction residual grows by, and what its acceptance discounts. The blur leaves the
    noise few effective dimensions ``nu`` (those of the operator's spectrum), so the norm
    varies from picture to picture: a quantile ``p`` adds ``z_p sqrt(2 / nu)`` of the mean
    (the normal approximation of a chi-square with ``nu`` degrees of freedom).
    """
    feature_width(image_shape, blur, downsample=downsample)  # checks the arguments
    if not 0.0 < quantile < 1.0:
        raise InputError(f"quantile must be in (0, 1), got {quantile}")
    h, w = int(image_shape[0]), int(image_shape[1])
    channels = int(image_shape[2]) if len(image_shape) == 3 else 1
    sigma, factor, out_h, out_w = _downsampled(h, w, blur, downsample)
    rows = _axis_operator(h, out_h, sigma, factor).astype(np.float64)
    cols = _axis_operator(w, out_w, sigma, factor).astype(np.float64)
    gram_r, gram_c = rows @ rows.T, cols @ cols.T
    mean = channels * np.trace(gram_r) * np.trace(gram_c)
    square = channels * np.sum(gram_r * gram_r) * np.sum(gram_c * gram_c)
    dims = mean**2 / square
    z = statistics.NormalDist().inv_cdf(quantile)
    return float(mean * max(1.0 + z * math.sqrt(2.0 / dims), 0.0)) / 255.0**2


def _axis_operator(n: int, n_out: int, sigma: float, factor: int) -> NDArray[np.float32]:
    """The blur and downsampling of :func:`preprocess_images` along one image axis of ``n``
    pixels, as an ``(n_out, n)`` matrix.

    Both are linear and separable (a Gaussian with replicated borders, then an area
    average), so an image's features are ``L_rows @ image @ L_cols.T`` per channel: two
    matrix products for a whole stack of images, against one OpenCV blur and resize call
    per image (9x faster on 4000 64 x 64 sightings). The matrix is read off OpenCV itself,
    by pushing each unit pixel of a one-pixel-wide image through the same calls, so its
    kernel size, borders and area weights are OpenCV's.
    """
    columns = np.empty((n_out, n), np.float32)
    for a in range(n):
        unit: NDArray[np.float32] = np.zeros((n, 1), np.float32)
        unit[a] = 1.0
        if sigma > 0:
            unit = np.asarray(
                cv2.GaussianBlur(unit, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE), np.float32
            )
        if factor > 1:
            unit = np.asarray(
                cv2.resize(unit, (1, n_out), interpolation=cv2.INTER_AREA), np.float32
            )
        columns[:, a] = unit.reshape(-1)
    return columns


# Immerkaer's mask: the outer product of two second differences [1, -2, 1]. It annihilates
# images that are locally constant or linear, and |M|_F = 6.
_NOISE_MASK = np.outer([1.0, -2.0, 1.0], [1.0, -2.0, 1.0]).astype(np.float32)
_TRUNCATE = 3.0  # responses beyond 3 standard deviations are edges, not noise
# variance of a unit normal truncated to +-3: 1 - 2 c phi(c) / (2 Phi(c) - 1)
_TRUNCATED_VARIANCE = 1.0 - 2.0 * _TRUNCATE * math.exp(-0.5 * _TRUNCATE**2) / math.sqrt(
    2.0 * math.pi
) / math.erf(_TRUNCATE / math.sqrt(2.0))


def estimate_noise_std(images: ArrayLike, max_images: int = 64) -> float:
    """Standard deviation of i.i.d. pixel noise, measured on the images themselves.

    Parameters
    ----------
    images : array-like of shape (n_samples, height, width) or (n_samples, height, width, channels)
        Sightings, any real or uint8 dtype; at least 3 x 3 pixels.
    max_images : int, default=64
        Images looked at, evenly spaced through the set.

    Returns
    -------
    float
        ``sigma`` in the units of ``images`` (grey levels for uint8); 0 when most filter
        responses are exactly zero, as on noise-free renders of an untextured scene.

    Notes
    -----
    Immerkaer (1996, "Fast noise variance estimation", CVIU 64): the mask
    ``M = [1, -2, 1]^T [1, -2, 1]`` cancels the image wherever it is locally constant or
    linear and maps i.i.d. noise of standard deviation ``sigma`` to responses of standard
    deviation ``|M|_F sigma = 6 sigma``. Edges give large responses at few pixels, so the
    spread is read robustly: ``1.4826 median |r|`` to start, then the standard deviation of
    the responses within 3 of it, corrected for the truncation, to a fixed point (the median
    alone is off by ~10% on uint8 images, whose responses are integers). A textured
    background counts as noise: the estimate is then an upper bound.
    """
    imgs = np.asarray(images)
    if imgs.ndim not in (3, 4) or imgs.shape[1] < 3 or imgs.shape[2] < 3:
        raise InputError(f"images: need (n, height >= 3, width >= 3[, c]), got {imgs.shape}")
    step = max(1, len(imgs) // max(1, int(max_images)))
    chosen = imgs[::step]
    # Every response of 64 frames of 4000 x 4000 would be 3 billion float64s (24 GB); an
    # evenly strided share of them reads the same spread to a fraction of a percent.
    channels = imgs.shape[3] if imgs.ndim == 4 else 1
    per_image = (imgs.shape[1] - 2) * (imgs.shape[2] - 2) * channels
    stride = max(1, -(-len(chosen) * per_image // _NOISE_RESPONSES))
    # Each frame's share copied out, so that its whole response is freed at once.
    resp = [_responses(im)[(i * 7919) % stride :: stride].copy() for i, im in enumerate(chosen)]
    r = np.concatenate(resp).astype(np.float64)
    return robust_std(r) / 6.0


def _responses(image: NDArray) -> NDArray[np.float32]:
    """The noise filter's responses over one frame's interior, flattened."""
    whole = cv2.filter2D(np.ascontiguousarray(image, dtype=np.float32), -1, _NOISE_MASK)
    return np.asarray(whole[1:-1, 1:-1], dtype=np.float32).ravel()


#: The most filter responses :func:`estimate_noise_std` reads the noise from.
_NOISE_RESPONSES = 4_000_000


def robust_std(values: ArrayLike) -> float:
    """The standard deviation of the Gaussian bulk of zero-centred ``values``, ignoring
    outliers: ``1.4826 median |r|`` to start, then the standard deviation of the values within
    3 of it, corrected for the truncation, to a fixed point (the median alone is off by ~10%
    on integer values, such as differences of uint8 pictures). 0 when most values are 0."""
    r = np.abs(np.asarray(values, dtype=np.float64).ravel())
    if r.size == 0:
        return 0.0
    spread = 1.4826 * float(np.median(r))
    if spread <= 0.0:
        return 0.0
    for _ in range(50):
        inside = r[r <= _TRUNCATE * spread]
        if inside.size == 0:
            break
        new = math.sqrt(float(inside @ inside) / inside.size / _TRUNCATED_VARIANCE)
        if abs(new - spread) <= 1e-6 * spread:
            spread = new
            break
        spread = new
    return spread
