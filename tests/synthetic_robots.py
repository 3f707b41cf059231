"""Small deterministic renderers of test robots, for the DOF tests and the sweep bench.

Each function returns ``(images, q)``: ``images`` of shape ``(n, res, res, 3)`` float32 in
[0, 1] and the configurations ``q`` of shape ``(n, dof)`` that produced them. Shapes are drawn
with OpenCV at ``SUPERSAMPLE`` times the resolution and reduced with area averaging, so edges
are anti-aliased and pixel values change smoothly with sub-pixel motion (an aliased renderer
adds a staircase of quantisation noise that local dimension estimators read as extra
dimensions). Geometry is in units of the image side, origin top-left.

These stand in for ``vcs.world`` until it exists; they are deliberately independent of it so
the estimator is also checked on robots it was not written against.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

SUPERSAMPLE = 4
_SHIFT = 8  # OpenCV fixed-point bits: sub-pixel vertex positions (1/256 px)
BACKGROUND = (0.85, 0.85, 0.8)
DEFAULT_COLOURS = ((0.8, 0.1, 0.1), (0.1, 0.6, 0.1), (0.1, 0.2, 0.8), (0.8, 0.6, 0.1))


def _canvas(res: int, background: Sequence[float], supersample: int = SUPERSAMPLE) -> np.ndarray:
    s = res * supersample
    img = np.empty((s, s, 3), np.float32)
    img[:] = background
    return img


def _finish(img: np.ndarray, res: int) -> np.ndarray:
    return cv2.resize(img, (res, res), interpolation=cv2.INTER_AREA)


def _poly(img: np.ndarray, pts: np.ndarray, colour: Sequence[float]) -> None:
    """Fill a convex polygon given in image-side units."""
    s = img.shape[0]
    fixed = np.round(np.asarray(pts) * s * (1 << _SHIFT)).astype(np.int32)
    cv2.fillConvexPoly(img, fixed, tuple(float(c) for c in colour), cv2.LINE_AA, _SHIFT)


def _circle(img: np.ndarray, centre: Sequence[float], radius: float, colour) -> None:
    s = img.shape[0]
    c = tuple(int(round(v * s * (1 << _SHIFT))) for v in centre)
    r = int(round(radius * s * (1 << _SHIFT)))
    cv2.circle(img, c, r, tuple(float(v) for v in colour), -1, cv2.LINE_AA, _SHIFT)


def _bar(img, p0, p1, width, colour) -> None:
    """A rectangle of the given width from ``p0`` to ``p1``."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    n = np.array([-d[1], d[0]]) / max(np.hypot(*d), 1e-12) * (width / 2)
    _poly(img, np.array([p0 + n, p1 + n, p1 - n, p0 - n]), colour)


def _rng(seed: int | np.random.Generator) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def disk_robot(
    n: int,
    res: int = 32,
    *,
    radius: float = 0.1,
    colour: Sequence[float] = (0.1, 0.2, 0.8),
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """A disk translating in a walled room with a table (figure 1 of the paper): 2 DOF."""
    rng = _rng(seed)
    margin = 0.05 + radius
    q = rng.uniform(margin, 1 - margin, size=(n, 2))
    out = np.empty((n, res, res, 3), np.float32)
    for i, (x, y) in enumerate(q):
        img = _canvas(res, BACKGROUND)
        for wall in ([0, 0, 1, 0.05], [0, 0.95, 1, 1], [0, 0, 0.05, 1], [0.95, 0, 1, 1]):
            x0, y0, x1, y1 = wall
            _poly(img, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), (0.3, 0.3, 0.3))
        _circle(img, (x, y), radius, colour)
        out[i] = _finish(img, res)
    return out, q


def _draw_arm(img, base, angles, lengths, widths, colours) -> np.ndarray:
    p = np.asarray(base, float)
    heading = 0.0
    for a, length, w, c in zip(angles, lengths, widths, colours, strict=True):
        heading += a
        nxt = p + length * np.array([np.cos(heading), np.sin(heading)])
        _bar(img, p, nxt, w, c)
        _circle(img, p, w * 0.6, (0.2, 0.2, 0.2))
        p = nxt
    return p


def planar_arm(
    n: int,
    n_links: int = 2,
    res: int = 32,
    *,
    lengths: Sequence[float] | None = None,
    widths: Sequence[float] | float = 0.06,
    colours: Sequence[Sequence[float]] | None = None,
    joint_range: float | Sequence[float] = 135.0,
    base: Sequence[float] = (0.5, 0.5),
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """An n-link planar arm with a fixed base, joints uniform in +-joint_range degrees (one
    for all, or one per joint): n DOF."""
    rng = _rng(seed)
    lengths = list(lengths) if lengths is not None else [0.44 / n_links] * n_links
    widths = [widths] * n_links if np.isscalar(widths) else list(widths)
    colours = list(colours) if colours is not None else list(DEFAULT_COLOURS[:n_links])
    lim = np.deg2rad(np.broadcast_to(np.asarray(joint_range, dtype=float), (n_links,)))
    q = rng.uniform(-lim, lim, size=(n, n_links))
    out = np.empty((n, res, res, 3), np.float32)
    for i in range(n):
        img = _canvas(res, BACKGROUND)
        _draw_arm(img, base, q[i], lengths, widths, colours)
        out[i] = _finish(img, res)
    return out, q


def trajectory_arm(
    n: int, res: int = 32, *, seed: int = 0, supersample: int = 8, **arm: object
) -> tuple[np.ndarray, np.ndarray]:
    """A 2-link arm whose joints follow one smooth curve (the paper's Nao arm): 1 DOF.

    Drawn at 8x: 1200 poses on one curve move the tip ~0.04 px apart at 32 px, where 4x
    antialiasing leaves a staircase (whole repeated images) that reads as a second dimension.
    """
    rng = _rng(seed)
    t = np.sort(rng.uniform(0.0, 1.0, size=n))
    q = np.stack([np.deg2rad(-100 + 200 * t), np.deg2rad(60 * np.sin(3 * t) - 20)], axis=1)
    lengths = arm.get("lengths", [0.22, 0.2])
    widths = arm.get("widths", [0.06, 0.05])
    colours = arm.get("colours", DEFAULT_COLOURS[:2])
    out = np.empty((n, res, res, 3), np.float32)
    for i in range(n):
        img = _canvas(res, BACKGROUND, supersample)
        _draw_arm(img, (0.5, 0.5), q[i], lengths, widths, colours)
        out[i] = _finish(img, res)
    return out, t[:, None]


def telescoping_arm(
    n: int, res: int = 64, *, seed: int = 0, reach: tuple[float, float] = (0.15, 0.42)
) -> tuple[np.ndarray, np.ndarray]:
    """A revolute base (+-137 degrees) carrying a telescoping (prismatic) link whose length
    is the second joint, in ``reach``: 2 DOF, one of them a slide."""
    rng = _rng(seed)
    q = np.column_stack([rng.uniform(-2.4, 2.4, n), rng.uniform(*reach, n)])
    out = np.empty((n, res, res, 3), np.float32)
    for i, (angle, length) in enumerate(q):
        img = _canvas(res, BACKGROUND)
        tip = (0.5 + length * np.cos(angle), 0.5 + length * np.sin(angle))
        _bar(img, (0.5, 0.5), tip, 0.05, DEFAULT_COLOURS[0])
        _circle(img, (0.5, 0.5), 0.04, DEFAULT_COLOURS[1])
        out[i] = _finish(img, res)
    return out, q


def rigid_body(
    n: int,
    res: int = 32,
    *,
    size: float = 0.22,
    rotation_range: float = 180.0,
    colours: Sequence[Sequence[float]] = ((0.8, 0.1, 0.1), (0.1, 0.2, 0.8)),
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """An asymmetric two-coloured L translating in x, y and rotating +-rotation_range deg: 3 DOF."""
    rng = _rng(seed)
    m = 0.5 * size * np.sqrt(2) + 0.02
    xy = rng.uniform(m, 1 - m, size=(n, 2))
    th = rng.uniform(-np.deg2rad(rotation_range), np.deg2rad(rotation_range), size=n)
    # the L: a long arm and a short, differently coloured foot, centred near its centroid
    long_arm = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, -0.2], [-0.5, -0.2]]) * size
    foot = np.array([[-0.5, -0.2], [-0.2, -0.2], [-0.2, 0.5], [-0.5, 0.5]]) * size
    out = np.empty((n, res, res, 3), np.float32)
    for i in range(n):
        img = _canvas(res, BACKGROUND)
        c, s = np.cos(th[i]), np.sin(th[i])
        rot = np.array([[c, -s], [s, c]])
        for part, col in zip((long_arm, foot), colours, strict=True):
            _poly(img, part @ rot.T + xy[i], col)
        out[i] = _finish(img, res)
    return out, np.column_stack([xy, th])


def scara(
    n: int,
    res: int = 32,
    *,
    lengths: Sequence[float] = (0.24, 0.18),
    widths: Sequence[float] = (0.07, 0.06),
    joint_range: float = 135.0,
    scale_range: tuple[float, float] = (0.7, 1.3),
    tool_size: float = 0.14,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """A SCARA seen from above: two revolute joints, a vertical axis seen as the scale of the
    tool, and a rotating asymmetric tool: 4 DOF."""
    rng = _rng(seed)
    lim = np.deg2rad(joint_range)
    q = np.column_stack(
        [
            rng.uniform(-lim, lim, size=(n, 2)),
            rng.uniform(*scale_range, size=n),
            rng.uniform(-np.pi, np.pi, size=n),
        ]
    )
    out = np.empty((n, res, res, 3), np.float32)
    colours = DEFAULT_COLOURS[:2]
    for i in range(n):
        img = _canvas(res, BACKGROUND)
        tip = _draw_arm(img, (0.5, 0.5), q[i, :2], lengths, widths, colours)
        s, a = q[i, 2] * tool_size, q[i, 3]
        d = np.array([np.cos(a), np.sin(a)])
        nrm = np.array([-d[1], d[0]])
        # a T-shaped tool: a stem and a crossbar with a coloured end, so no rotation repeats
        _bar(img, tip, tip + d * s, 0.25 * s, (0.1, 0.1, 0.1))
        _bar(img, tip + d * s - nrm * 0.4 * s, tip + d * s, 0.3 * s, (0.9, 0.8, 0.1))
        _bar(img, tip + d * s, tip + d * s + nrm * 0.4 * s, 0.3 * s, (0.9, 0.3, 0.7))
        out[i] = _finish(img, res)
    return out, q


def sensor_noise(images: np.ndarray, noise_std: float, seed: int = 0) -> np.ndarray:
    """What a camera would deliver: ``images`` in [0, 1] as uint8, with i.i.d. Gaussian noise
    of ``noise_std`` grey levels on every pixel and channel, rounded and clipped as
    ``vcs.world.Scene.observe`` does."""
    rng = _rng(seed)
    out = np.asarray(images, np.float32) * np.float32(255.0)
    if noise_std > 0:
        out += rng.standard_normal(out.shape, dtype=np.float32) * np.float32(noise_std)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def soft_disk_images(n: int = 700, side: int = 32, seed: int = 1) -> np.ndarray:
    """A soft (Gaussian) disk at uniform positions in a square: 2-DOF ``(n, side, side)``
    uint8 images from numpy alone, the estimators' smallest real manifold test."""
    q = _rng(seed).uniform(0.2, 0.8, size=(n, 2))
    yy, xx = np.mgrid[0:side, 0:side] / (side - 1.0)
    img = np.exp(
        -((xx[None] - q[:, 0, None, None]) ** 2 + (yy[None] - q[:, 1, None, None]) ** 2)
        / (2 * 0.08**2)
    )
    return (255 * img).astype(np.uint8)
