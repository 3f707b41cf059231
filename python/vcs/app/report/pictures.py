"""The report's figures of what the cameras saw: a grid of sightings, the obstacle pictures
with the obstacle segmented from them, the closest calls of the distinguishability check, and
the planning trials' outcomes. Matplotlib PNGs, written atomically."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike, NDArray

from vcs._names import plot_text
from vcs._validation import check_images
from vcs.app.report.words import q_text
from vcs.errors import InputError
from vcs.io.figures import plt, save_figure

__all__ = [
    "sightings_grid",
    "obstacle_figure",
    "pictures_figure",
    "lookalike_figure",
    "outcomes_figure",
]

#: Most obstacle pictures shown per camera: more add little, as they differ by the robot only.
_MAX_OBSTACLE_PICTURES = 4
#: The segmented obstacle is drawn white over the empty workspace dimmed to this share: white
#: is no robot's or obstacle's colour in the scenes, and the dimmed workspace still shows
#: where the obstacle stands (a tint would be mistaken for a red link or base).
_DIM = 0.35


def _panel(ax: plt.Axes, image: NDArray[np.uint8], title: str) -> None:
    # Nearest neighbour: the sensor's pixels stay square, as the pipeline saw them.
    ax.imshow(image, interpolation="nearest")
    ax.set_title(title, fontsize=7.5)
    ax.set_axis_off()


def _title(i: int, q: NDArray[np.float64]) -> str:
    """A sighting's number over its command, three joints a line: a panel is narrow."""
    lines = [q_text(q[k : k + 3]) for k in range(0, len(q), 3)]
    return "\n".join([f"#{i}", *lines])


def sightings_grid(
    images: ArrayLike,
    q: ArrayLike,
    path: str | os.PathLike[str],
    *,
    n_shown: int = 24,
    columns: int = 8,
    seed: int = 0,
) -> Path:
    """A grid of sightings, each titled with its command (algorithm 1's input).

    Parameters
    ----------
    images : ndarray of uint8, shape (N, H, W, 3)
    q : array-like of shape (N, n_joints)
    path : str or path-like
        PNG to write.
    n_shown : int, default 24
        Sightings drawn, at random (seeded) without replacement; all when fewer.
    columns : int, default 8
    seed : int, default 0

    Raises
    ------
    InputError
        Images not ``(N, H, W, 3)`` uint8, or not one row of ``q`` per image.
    """
    imgs = check_images(images, "images")
    qs = np.asarray(q, dtype=np.float64).reshape(len(imgs), -1) if np.size(q) else None
    if qs is None or len(qs) != len(imgs):
        raise InputError(f"q must have one row per image ({len(imgs)})")
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(imgs), size=min(n_shown, len(imgs)), replace=False))
    cols = min(columns, len(pick))
    rows = -(-len(pick) // cols)
    title_lines = 1 + -(-qs.shape[1] // 3)
    fig, axes = plt.subplots(
        rows, cols, figsize=(1.5 * cols, (1.45 + 0.15 * title_lines) * rows), squeeze=False
    )
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, i in zip(axes.ravel(), pick, strict=False):
        _panel(ax, imgs[i], _title(int(i), qs[i]))
    return save_figure(fig, Path(path))


def obstacle_figure(
    pictures: Sequence[ArrayLike],
    masks: ArrayLike,
    empty: Sequence[ArrayLike],
    path: str | os.PathLike[str],
) -> Path:
    """Per camera, one row: the obstacle pictures, then the segmented obstacle in white over
    the empty workspace, dimmed (algorithm 2, step 1).

    Parameters
    ----------
    pictures : sequence of array-like
        Per camera, the picture ``(H, W, 3)`` or pictures ``(M, H, W, 3)`` the obstacle was
        segmented from (:attr:`vcs.plan.pictures.PicturedObstacle.pictures`).
    masks : array-like of bool, shape (n_cameras, H, W)
        The obstacle's silhouette in each camera.
    empty : sequence of array-like
        Per camera, the empty workspace ``(H, W, 3)``.
    path : str or path-like
        PNG to write.
    """
    m = np.asarray(masks, dtype=bool)
    if m.ndim != 3 or len(m) != len(pictures) or len(empty) != len(pictures):
        raise InputError(
            f"one mask and one empty workspace per camera: {len(pictures)} cameras, masks "
            f"{m.shape}, {len(empty)} empty pictures"
        )
    stacks = [np.asarray(p, dtype=np.uint8) for p in pictures]
    stacks = [s[None] if s.ndim == 3 else s[:_MAX_OBSTACLE_PICTURES] for s in stacks]
    cols = max(len(s) for s in stacks) + 1
    fig, axes = plt.subplots(
        len(stacks), cols, figsize=(2.0 * cols, 2.2 * len(stacks)), squeeze=False
    )
    for c, (stack, background) in enumerate(zip(stacks, empty, strict=True)):
        for ax in axes[c]:
            ax.set_axis_off()
        for k, picture in enumerate(stack):
            _panel(axes[c, k], picture, f"camera {c}: picture {k + 1}")
        painted = _DIM * np.asarray(background, dtype=np.float64)
        painted[m[c]] = 255.0
        share = m[c].mean()
        _panel(
            axes[c, -1],
            painted.astype(np.uint8),
            f"segmented: {int(m[c].sum())} px ({100 * share:.1f}%)",
        )
    return save_figure(fig, Path(path))


def _literal_lines(text: str) -> str:
    """A caller's title drawn as given, its ``"\\n"`` still breaking lines: it may hold a
    picture's file name, which must not be read as mathtext."""
    return "\n".join(plot_text(line) for line in str(text).split("\n"))


def pictures_figure(panels: Sequence[tuple[ArrayLike, str]], path: str | os.PathLike[str]) -> Path:
    """Pictures side by side, each titled (a start or goal as given beside the sighting
    nearest to it); ``panels`` are ``(picture (H, W, 3) uint8, title)``, each title drawn as
    given (``"\\n"`` breaks a line; ``$`` is no mathtext)."""
    if not panels:
        raise InputError("no pictures to draw")
    fig, axes = plt.subplots(1, len(panels), figsize=(2.4 * len(panels), 2.9), squeeze=False)
    for ax, (picture, title) in zip(axes[0], panels, strict=True):
        _panel(ax, np.asarray(picture, dtype=np.uint8), _literal_lines(title))
    return save_figure(fig, Path(path))


def lookalike_figure(
    images: ArrayLike,
    q: ArrayLike,
    pairs: ArrayLike,
    q_distance: ArrayLike,
    threshold: float,
    path: str | os.PathLike[str],
) -> Path:
    """The image-space neighbour pairs whose commands differ most, side by side (figure 3 of
    the paper): look-alikes when their difference passes ``threshold``, else the closest
    calls of a robot that passes the check.

    Parameters
    ----------
    images : ndarray of uint8, shape (N, H, W, 3)
    q : array-like of shape (N, n_joints)
    pairs : array-like of int, shape (n_pairs, 2)
        Sighting indices, most different first (at least one pair).
    q_distance : array-like of shape (n_pairs,)
        Their command difference, RMS over joints as a share of the ranges.
    threshold : float
        The check's threshold on ``q_distance``.
    path : str or path-like
        PNG to write.
    """
    imgs = check_images(images, "images")
    qs = np.asarray(q, dtype=np.float64).reshape(len(imgs), -1)
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    d = np.asarray(q_distance, dtype=np.float64).ravel()
    if len(p) == 0 or len(d) != len(p):
        raise InputError(f"give at least one pair and one q distance per pair, got {p.shape}")
    # A narrow empty column between pairs, so that the eye groups the pictures two by two.
    ratios = [1.0, 1.0]
    for _ in range(len(p) - 1):
        ratios += [0.35, 1.0, 1.0]
    fig, axes = plt.subplots(
        1, len(ratios), figsize=(1.9 * sum(ratios), 2.4), squeeze=False, width_ratios=ratios
    )
    for ax in axes[0]:
        ax.set_axis_off()
    for k, ((a, b), dist) in enumerate(zip(p, d, strict=True)):
        verdict = "look alike" if dist > threshold else "told apart"
        left, right = axes[0, 3 * k], axes[0, 3 * k + 1]
        _panel(left, imgs[a], _title(int(a), qs[a]))
        _panel(right, imgs[b], _title(int(b), qs[b]))
        left.text(
            1.04,
            -0.1,
            f"pair {k + 1}: q differs {100 * dist:.1f}% ({verdict})",
            transform=left.transAxes,
            fontsize=8,
            ha="center",
            va="top",
        )
    return save_figure(fig, Path(path))


def outcomes_figure(
    outcomes: Mapping[str, int],
    path: str | os.PathLike[str],
    *,
    good: Sequence[str] | None = None,
) -> Path:
    """A horizontal bar per outcome of the planning trials (``{"planned, collision-free":
    18, "refused: start_blocked": 2}``), the count at the end of each bar; the ``good``
    outcomes green (default: those that start with "planned, collision"), the others red.
    The outcomes are drawn as given, never as mathtext."""
    labels = [str(k) for k in outcomes]
    counts = [int(v) for v in outcomes.values()]
    if not labels:
        raise InputError("no outcomes to draw")
    if good is None:
        good = [lab for lab in labels if lab.startswith("planned, collision")]
    fig, ax = plt.subplots(figsize=(6.4, 0.45 * len(labels) + 0.9))
    y = np.arange(len(labels))[::-1]
    colours = ["tab:green" if lab in good else "tab:red" for lab in labels]
    ax.barh(y, counts, color=colours)
    for yi, n in zip(y, counts, strict=True):
        ax.text(n, yi, f" {n}", va="center", fontsize=9)
    ax.set_yticks(y, [plot_text(lab) for lab in labels], fontsize=9)
    ax.set_xlabel("start/goal pairs")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlim(0, max(counts) * 1.15 + 0.5)
    ax.spines[["top", "right"]].set_visible(False)
    return save_figure(fig, Path(path))
