"""The report's figures of routes and refusals in the robot's own terms: routes in joint space
beside the sightings the obstacles deleted (a 3-joint robot's 2-D VCS can draw a route across
deleted nodes that it passes in fact), the overlap that got a start or goal refused, and the
start and goal of every planned pair as thumbnails with the commands they were located at.
Matplotlib PNGs, written atomically."""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._names import plot_text
from vcs.app.report.words import clearance_words, q_text
from vcs.errors import InputError
from vcs.io.figures import plt, save_figure

__all__ = ["joint_space_figure", "overlap_figure", "pair_ends_figure"]

#: Joint pairs drawn at most: six panels cover a 4-joint robot; more would be unreadable.
_MAX_PANELS = 6
#: Colours of an overlap: the robot's silhouette, the obstacle's and the pixels they share.
_ROBOT, _OBSTACLE, _SHARED = (60, 120, 230), (230, 60, 50), (255, 220, 0)


def joint_space_figure(
    q: ArrayLike,
    node_free: ArrayLike,
    routes: Sequence[NDArray[np.float64]],
    path: str | os.PathLike[str],
    *,
    joint_names: Sequence[str],
    labels: Sequence[str] = (),
    clearances: Sequence[Mapping[int, float]] = (),
) -> Path:
    """Routes in joint space, one panel per pair of joints: the sightings the obstacles left
    free in grey, those they deleted in black, each route in colour from its start (circle)
    to its goal (star), its clearance in the legend.

    Parameters
    ----------
    q : array-like of shape (n_sightings, n_joints)
    node_free : array-like of bool, shape (n_sightings,)
    routes : sequence of ndarray of shape (n_points, n_joints)
    joint_names : sequence of str
        One per column of ``q``, the axes' labels.
    labels, clearances : one per route, optional
        A route's name, and its :attr:`RoadmapPath.clearance`.

    The names and labels are drawn as given, never as mathtext.
    """
    qs = np.asarray(q, dtype=np.float64)
    free = np.asarray(node_free, dtype=bool)
    if qs.ndim != 2 or free.shape != (len(qs),) or len(joint_names) != qs.shape[1]:
        raise InputError("q, node_free and joint_names must describe the same sightings")
    pairs = list(itertools.combinations(range(qs.shape[1]), 2))[:_MAX_PANELS] or [(0, 0)]
    columns = min(3, len(pairs))
    rows = -(-len(pairs) // columns)
    fig, axes = plt.subplots(
        rows, columns, figsize=(3.6 * columns, 3.4 * rows + 0.5), squeeze=False
    )
    colours = plt.get_cmap("tab10")
    for ax, (a, b) in zip(axes.ravel(), pairs, strict=False):
        ax.scatter(qs[free, a], qs[free, b], s=3, c="0.8", linewidths=0)
        ax.scatter(qs[~free, a], qs[~free, b], s=3, c="k", linewidths=0)
        for k, route in enumerate(routes):
            r = np.asarray(route, dtype=np.float64)
            colour = colours(k % 10)
            name = plot_text(labels[k]) if k < len(labels) else f"route {k + 1}"
            if k < len(clearances):
                name += f": {clearance_words(clearances[k])}"
            ax.plot(r[:, a], r[:, b], "-", color=colour, lw=1.5, label=name)
            ax.plot(r[0, a], r[0, b], "o", color=colour, ms=5)
            ax.plot(r[-1, a], r[-1, b], "*", color=colour, ms=9)
        ax.set_xlabel(plot_text(joint_names[a]))
        ax.set_ylabel(plot_text(joint_names[b]))
    for ax in axes.ravel()[len(pairs) :]:
        ax.set_axis_off()
    if routes:
        handles, names = axes.ravel()[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", fontsize=7, ncol=min(2, len(names)))
    fig.suptitle("Routes in joint space; black: sightings the obstacles deleted", fontsize=9)
    fig.tight_layout(rect=(0, 0.04 + 0.025 * min(len(routes), 8) / 2, 1, 0.97))
    return save_figure(fig, Path(path))


def overlap_figure(
    scene: ArrayLike,
    robot: ArrayLike,
    obstacle: ArrayLike,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> Path:
    """What a refused pose looked like, per camera: the workspace dimmed, the robot's
    silhouette in blue, the obstacle's in red and the pixels they share in yellow.

    Parameters
    ----------
    scene : array-like of uint8, shape (n_cameras, H, W, 3)
    robot, obstacle : array-like of bool, shape (n_cameras, H, W)
    title : str, optional
        Drawn as given, never as mathtext.
    """
    pictures = np.asarray(scene, dtype=np.uint8)
    r, o = np.asarray(robot, dtype=bool), np.asarray(obstacle, dtype=bool)
    if pictures.ndim != 4 or r.shape != pictures.shape[:3] or o.shape != r.shape:
        raise InputError("scene, robot and obstacle must be one picture and two masks a camera")
    fig, axes = plt.subplots(1, len(pictures), figsize=(3.2 * len(pictures), 3.4), squeeze=False)
    for c, ax in enumerate(axes[0]):
        shown = (0.35 * pictures[c]).astype(np.uint8)
        shown[r[c]] = _ROBOT
        shown[o[c]] = _OBSTACLE
        shown[r[c] & o[c]] = _SHARED
        shared = int(np.count_nonzero(r[c] & o[c]))
        ax.imshow(shown, interpolation="nearest")
        ax.set_title(f"camera {c}: {shared} px shared", fontsize=8)
        ax.set_axis_off()
    if title:
        fig.suptitle(plot_text(title), fontsize=9)
    fig.tight_layout()
    return save_figure(fig, Path(path))


def pair_ends_figure(
    rows: Sequence[tuple[str, ArrayLike, ArrayLike, NDArray[np.float64], NDArray[np.float64]]],
    path: str | os.PathLike[str],
) -> Path:
    """The start and goal of each pair: a row per pair, ``(label, start picture, goal
    picture, start q, goal q)``, each picture titled with the commands it was given or
    located at; the labels are drawn as given, never as mathtext."""
    if not rows:
        raise InputError("no pairs to draw")
    fig, axes = plt.subplots(len(rows), 2, figsize=(4.4, 2.1 * len(rows)), squeeze=False)
    for (label, start, goal, qa, qb), (left, right) in zip(rows, axes, strict=True):
        for ax, picture, q, side in ((left, start, qa, "start"), (right, goal, qb, "goal")):
            ax.imshow(np.asarray(picture, dtype=np.uint8), interpolation="nearest")
            ax.set_title(f"{plot_text(label)} {side}\nq ({q_text(q)})", fontsize=7)
            ax.set_axis_off()
    fig.tight_layout()
    return save_figure(fig, Path(path))
