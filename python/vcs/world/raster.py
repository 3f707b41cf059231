"""Turning parts into pixels: antialiased colour images and exact silhouettes.

Two rasterisations of the same projected polygons live here, for two different jobs:

- :func:`paint` makes the picture the robot "sees": OpenCV fills with ``LINE_AA`` and a
  sub-pixel ``shift``, on a canvas ``supersample`` times finer, box-filtered down with
  ``INTER_AREA``. OpenCV's antialiased fill spreads an edge over about one canvas pixel;
  drawing finer and averaging makes each pixel's colour close to the true area-weighted mix,
  so a background-subtracted silhouette lands within a fraction of a pixel of the real one.
- :func:`silhouette` is the ground truth for tests and evaluation. With ``conservative=True`` a
  pixel belongs to it when the shape touches any part of the pixel's square: the polygon is
  grown by the square (a Minkowski sum, exact for convex polygons) and pixel centres are tested
  against it. Geometric overlap of two shapes then always implies a shared pixel, which is
  what the Visual Collision Theorem test needs (paper, section IV, theorem 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from vcs.world.camera import Camera
from vcs.world.parts import Part

__all__ = ["Projected", "project_parts", "paint", "silhouette"]

_SHIFT = 4  # OpenCV fixed-point bits: vertices placed to 1/16 of a canvas pixel
_EPS = 1e-6  # slack (pixels) so that shapes that merely touch share a pixel, like pymunk's test


@dataclass(frozen=True, eq=False)
class Projected:
    """A part as one camera sees it.

    Attributes
    ----------
    outline : ndarray of shape (k, 2)
        Convex outline of the projected prism in image coordinates ``(u, v)``.
    cap : ndarray of shape (m, 2) or None
        The prism face nearer the camera, drawn in full colour over a darker ``outline``
        (perspective cameras only: it lets the viewer tell height from the shading of the sides).
    depth : float
        Distance of the part from the camera, for the painter's algorithm.
    colour : tuple of int
        RGB.
    """

    outline: NDArray[np.float64]
    cap: NDArray[np.float64] | None
    depth: float
    colour: tuple[int, int, int]


def _hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    # cv2.convexHull works on float32; asking for indices keeps the float64 vertices exact.
    idx = cv2.convexHull(points.astype(np.float32), returnPoints=False)
    return points[np.asarray(idx, dtype=np.intp).ravel()]


def project_parts(parts: list[Part], camera: Camera) -> list[Projected]:
    """Project parts through ``camera``, sorted far to near (stable, so that parts at the same
    depth keep the order the robot lists them in)."""
    if not parts:
        return []
    sizes = np.array([len(p.footprint) for p in parts])
    if camera.orthographic:
        # Parallel rays along z: each outline is the footprint itself, seen at its top.
        top = np.empty((int(sizes.sum()), 3))
        top[:, :2] = np.concatenate([p.footprint for p in parts])
        top[:, 2] = np.repeat([p.z[1] for p in parts], sizes)
        uv = camera.project(top)
        ends = np.cumsum(sizes)
        out = [
            Projected(uv[e - k : e], None, -p.z[1], p.colour)
            for p, k, e in zip(parts, sizes, ends, strict=True)
        ]
    else:
        # One projection call for every vertex of every prism: the per-call numpy overhead,
        # not the arithmetic, is what costs at 64x64.
        prisms = np.concatenate([p.prism() for p in parts])
        uv = camera.project(prisms)
        d = camera.depth(prisms)
        starts = np.concatenate([[0], np.cumsum(2 * sizes)[:-1]])
        mean_depth = np.add.reduceat(d, starts) / (2 * sizes)
        out = []
        for p, k, a, md in zip(parts, sizes, starts, mean_depth, strict=True):
            lower, upper = slice(a, a + k), slice(a + k, a + 2 * k)
            near = upper if d[upper].sum() <= d[lower].sum() else lower
            out.append(Projected(_hull(uv[a : a + 2 * k]), uv[near], float(md), p.colour))
    out.sort(key=lambda pr: -pr.depth)
    return out


def _fixed(poly: NDArray[np.float64], scale: float) -> NDArray[np.int32]:
    # Image coordinates put pixel centres on integers; on a canvas `scale` times finer the
    # centre of fine pixel 0 sits at -1/2 + 1/(2 scale) of the coarse grid.
    fine = (poly + 0.5) * scale - 0.5
    return np.round(fine * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)


def _shade(colour: tuple[int, int, int], factor: float) -> tuple[int, int, int]:
    return (int(colour[0] * factor), int(colour[1] * factor), int(colour[2] * factor))


def paint(
    canvas: NDArray[np.uint8], projected: list[Projected], supersample: int = 4
) -> NDArray[np.uint8]:
    """Draw projected parts over a copy of ``canvas`` and box-filter it to the output size.

    Parameters
    ----------
    canvas : ndarray of shape (H * supersample, W * supersample, 3), uint8
        What lies behind the parts (the empty workspace), already at the fine resolution (the
        scene keeps it so, to avoid upsampling the floor for every picture).
    projected : list of Projected
        Far to near, as :func:`project_parts` returns them.
    supersample : int
        Canvas refinement factor; 1 draws directly at the output resolution.

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
    """
    s = int(supersample)
    h, w = canvas.shape[0] // s, canvas.shape[1] // s
    img = canvas.copy()
    for pr in projected:
        if pr.cap is None:
            cv2.fillPoly(img, [_fixed(pr.outline, s)], pr.colour, cv2.LINE_AA, _SHIFT)
        else:
            cv2.fillPoly(img, [_fixed(pr.outline, s)], _shade(pr.colour, 0.6), cv2.LINE_AA, _SHIFT)
            cv2.fillPoly(img, [_fixed(pr.cap, s)], pr.colour, cv2.LINE_AA, _SHIFT)
    if s == 1:
        return img
    return np.asarray(cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA), dtype=np.uint8)


def _fill_convex(mask: NDArray[np.bool_], poly: NDArray[np.float64], pad: float) -> None:
    h, w = mask.shape
    lo = poly.min(axis=0) - pad - _EPS
    hi = poly.max(axis=0) + pad + _EPS
    j0, i0 = max(int(np.ceil(lo[0])), 0), max(int(np.ceil(lo[1])), 0)
    j1, i1 = min(int(np.floor(hi[0])), w - 1), min(int(np.floor(hi[1])), h - 1)
    if j0 > j1 or i0 > i1:
        return
    # Outward normals n_k of the edges: the polygon is {x : n_k . (x - p_k) <= 0}. Growing it
    # by the square [-pad, pad]^2 moves each edge out by the square's support pad (|n_x|+|n_y|);
    # the bounding-box test above supplies the square's own four normals.
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    if area2 < 0:
        normals = -normals
    slack = pad * np.abs(normals).sum(axis=1) + _EPS * np.hypot(normals[:, 0], normals[:, 1])
    uu, vv = np.meshgrid(np.arange(j0, j1 + 1), np.arange(i0, i1 + 1))
    dots = (uu[..., None] - poly[:, 0]) * normals[:, 0] + (vv[..., None] - poly[:, 1]) * normals[
        :, 1
    ]
    mask[i0 : i1 + 1, j0 : j1 + 1] |= np.all(dots <= slack, axis=-1)


def silhouette(
    projected: list[Projected], resolution: tuple[int, int], conservative: bool = True
) -> NDArray[np.bool_]:
    """Ground-truth silhouette of projected parts, bool of shape ``resolution``.

    Parameters
    ----------
    projected : list of Projected
    resolution : tuple of int
        ``(height, width)``.
    conservative : bool
        True: every pixel whose square the shapes touch. False: pixels whose centre lies inside
        a shape (the usual rasterisation, closer to what segmentation recovers).
    """
    mask = np.zeros(resolution, dtype=bool)
    pad = 0.5 if conservative else 0.0
    for pr in projected:
        _fill_convex(mask, pr.outline, pad)
    return mask
