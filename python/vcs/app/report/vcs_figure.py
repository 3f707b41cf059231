"""The Visual Roadmap in the VCS: the sightings coloured by each joint, the nodes the obstacle
deleted in black and the planned route drawn through it (paper, figures 1d, 7 row 3 and 8)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._names import plot_text
from vcs.errors import InputError
from vcs.io.figures import plt, save_figure

if TYPE_CHECKING:
    from vcs.irep.representation import IRepresentation
    from vcs.plan.roadmap import VisualRoadmap

__all__ = ["vcs_path_figure", "roadmap_figure"]

_MAX_PANELS = 4


def _as_2d(x: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a real array") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or 0 in arr.shape:
        raise InputError(f"{name} must have shape (N, d) with N, d >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def _as_point(x: ArrayLike, dof: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.shape != (dof,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be {dof} finite VCS coordinates, got {np.shape(x)}")
    return arr


def vcs_path_figure(
    v: ArrayLike,
    q: ArrayLike,
    path: str | os.PathLike[str],
    *,
    joint_names: Sequence[str],
    node_free: ArrayLike | None = None,
    route_v: ArrayLike | None = None,
    start_v: ArrayLike | None = None,
    goal_v: ArrayLike | None = None,
    routes_v: Sequence[ArrayLike] = (),
    route_labels: Sequence[str] = (),
    title: str = "",
) -> Path:
    """The Visual Roadmap in the VCS: one panel per joint, obstacle nodes black, the route red.

    Each panel scatters the first two VCS coordinates of every sighting coloured by one joint
    (viridis, with a colourbar), so the panels side by side show how each motor parameter lies
    across the space the robot discovered (paper, figures 1d, 7 row 3 and 8).

    Parameters
    ----------
    v : array-like of shape (N, dof)
        VCS coordinates of the sightings (roadmap nodes); ``(N,)`` is read as dof 1.
    q : array-like of shape (N, n_joints)
        Their motor commands; the first four joints get a panel each.
    path : str or path-like
        Image file to write (PNG unless the suffix says otherwise), atomically.
    joint_names : sequence of str
        One name per column of ``q``; drawn as given, never as mathtext (as are
        ``route_labels`` and ``title``).
    node_free : array-like of bool, shape (N,), optional
        :attr:`vcs.plan.roadmap.VisualRoadmap.node_free`; the ``False`` nodes, deleted by the
        obstacle, are drawn in black over the others.
    route_v : array-like of shape (m, dof), optional
        VCS coordinates along the planned route, drawn as a red line.
    start_v, goal_v : array-like of shape (dof,), optional
        Start (green circle) and goal (red star); default the ends of ``route_v``.
    routes_v : sequence of array-like of shape (m_k, dof), optional
        Many routes (``vcs plan --pairs``), instead of ``route_v``: each a thinner red line
        with its start and goal marked small.
    route_labels : sequence of str, optional
        One label per route of ``routes_v``, written at its goal (the pair's row).
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        Shapes that do not agree, non-finite values, ``node_free`` not boolean.

    Notes
    -----
    With dof >= 3 only ``v_1, v_2`` are drawn. With dof 1 the vertical axis is the first joint
    ``q_1``, in every panel: plotting ``v_1`` against zeros would pile every sighting, black
    ones included, onto one line where they hide each other, while ``(v_1, q_1)`` spreads them
    out and shows at a glance whether ``v_1`` parametrises the joint (a clean curve) or folds.
    Using the same joint in every panel keeps one point layout across the panels, as for
    dof >= 2, so only the colouring changes from panel to panel. The route's height is then
    the first joint of the sighting nearest to each route point in ``v_1``.
    """
    v_arr = _as_2d(v, "v")
    q_arr = _as_2d(q, "q")
    n, dof = v_arr.shape
    if len(q_arr) != n:
        raise InputError(f"q has {len(q_arr)} rows for {n} rows of v")
    if isinstance(joint_names, str):
        raise InputError("joint_names must be a sequence of str, not one str")
    names = [str(j) for j in joint_names]
    if len(names) != q_arr.shape[1]:
        raise InputError(f"{len(names)} joint_names for {q_arr.shape[1]} columns of q")
    # As matplotlib must draw them: a header such as "$\foo$" is a name, not mathtext.
    shown = [plot_text(j) for j in names]
    deleted = np.zeros(n, dtype=bool)
    if node_free is not None:
        free = np.asarray(node_free)
        # Only booleans: an index array of free nodes passed here by mistake would otherwise be
        # read as a mask and draw the wrong nodes black without complaint.
        if free.dtype != np.bool_ or free.shape != (n,):
            raise InputError(
                f"node_free must be a bool array of shape ({n},), "
                f"got dtype {free.dtype} shape {free.shape}"
            )
        deleted = ~free
    route = None
    if route_v is not None:
        route = _as_2d(route_v, "route_v") if dof > 1 else _as_2d(np.ravel(route_v), "route_v")
        if route.shape[1] != dof:
            raise InputError(f"route_v must have {dof} columns like v, got {route.shape}")
    if len(routes_v) and route_v is not None:
        raise InputError("give route_v or routes_v, not both")
    many = [
        _as_2d(r, f"routes_v[{k}]") if dof > 1 else _as_2d(np.ravel(r), f"routes_v[{k}]")
        for k, r in enumerate(routes_v)
    ]
    if any(r.shape[1] != dof for r in many):
        raise InputError(f"every route of routes_v must have {dof} columns like v")
    if route_labels and len(route_labels) != len(many):
        raise InputError(f"{len(route_labels)} route_labels for {len(many)} routes")
    start = _as_point(start_v, dof, "start_v") if start_v is not None else None
    goal = _as_point(goal_v, dof, "goal_v") if goal_v is not None else None
    if route is not None:
        start = route[0] if start is None else start
        goal = route[-1] if goal is None else goal

    if dof >= 2:

        def xy(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            return points[:, 0], points[:, 1]

        y_label = "$v_2$"
    else:
        order = np.argsort(v_arr[:, 0], kind="stable")
        sorted_v = v_arr[order, 0]

        def xy(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            # The nearest sighting in v_1, found by bisection on the sorted coordinates: of the
            # two neighbours of each insertion point, the closer one.
            x = points[:, 0]
            right = np.clip(np.searchsorted(sorted_v, x), 0, n - 1)
            left = np.clip(right - 1, 0, n - 1)
            take_left = np.abs(x - sorted_v[left]) <= np.abs(sorted_v[right] - x)
            nearest = order[np.where(take_left, left, right)]
            return x, q_arr[nearest, 0]

        y_label = f"{shown[0]} (first joint; dof 1)"

    n_panels = min(len(names), _MAX_PANELS)
    n_cols = n_panels if n_panels <= 2 else 2
    n_rows = 1 if n_panels <= 2 else 2
    fig, axes = plt.subplots(
        n_rows,
        n_cols,
        figsize=(4.4 * n_cols, 3.8 * n_rows),
        squeeze=False,
        layout="constrained",
    )
    flat = axes.ravel()
    for ax in flat[n_panels:]:
        ax.remove()
    x_all, y_all = xy(v_arr)
    for j, ax in enumerate(flat[:n_panels]):
        # Rasterised: thousands of dots would make a vector file (pdf, svg) slow to open.
        sc = ax.scatter(x_all, y_all, c=q_arr[:, j], s=4, cmap="viridis", rasterized=True)
        fig.colorbar(sc, ax=ax, label=shown[j])
        if deleted.any():
            ax.scatter(
                x_all[deleted],
                y_all[deleted],
                c="black",
                s=5,
                rasterized=True,
                label=f"deleted by the obstacle ({int(deleted.sum())})",
            )
        if route is not None:
            rx, ry = xy(route)
            ax.plot(rx, ry, "-", color="red", lw=1.6, label="planned route")
        for k, r in enumerate(many):
            rx, ry = xy(r)
            label = f"planned routes ({len(many)})" if k == 0 else None
            ax.plot(rx, ry, "-", color="red", lw=0.9, alpha=0.8, label=label)
            ax.plot(rx[:1], ry[:1], "o", color="limegreen", mec="black", ms=4, mew=0.5)
            ax.plot(rx[-1:], ry[-1:], "*", color="red", mec="black", ms=7, mew=0.5)
            if route_labels:
                ax.annotate(
                    plot_text(route_labels[k]),
                    (rx[-1], ry[-1]),
                    xytext=(3, 3),
                    textcoords="offset points",
                    fontsize=6,
                )
        if start is not None:
            sx, sy = xy(start[None])
            ax.plot(sx, sy, "o", color="limegreen", mec="black", ms=8, label="start")
        if goal is not None:
            gx, gy = xy(goal[None])
            ax.plot(gx, gy, "*", color="red", mec="black", ms=13, label="goal")
        ax.set_xlabel("$v_1$")
        ax.set_ylabel(y_label)
        ax.set_title(f"coloured by {shown[j]}", fontsize=9)
        if dof >= 2:
            # Distances in the VCS mean something (geodesics); do not stretch one axis.
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.2)
    # One legend is enough, since every panel draws the same layers, and below the panels so
    # that it hides no node. Only with labelled layers: an empty legend warns.
    handles, labels = flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=len(handles), fontsize=8)
    extra = f" (first 4 of {len(names)} joints)" if len(names) > _MAX_PANELS else ""
    head = plot_text(title) if title else "Visual Roadmap in the VCS"
    fig.suptitle(f"{head}{extra}" + (f", dof {dof}: $v_1, v_2$ shown" if dof > 2 else ""))
    return save_figure(fig, Path(path))


def roadmap_figure(
    irep: IRepresentation,
    roadmap: VisualRoadmap,
    route_q: ArrayLike,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> Path:
    """:func:`vcs_path_figure` of a planned route on an i-representation's roadmap: the VCS
    coloured by each joint, the nodes the obstacles deleted in black, and the route mapped
    into the VCS by ``f`` (paper, figures 1, 7 and 8)."""
    route_v = irep.forward(np.asarray(route_q, dtype=np.float64))
    return vcs_path_figure(
        irep.v,
        irep.q,
        path,
        joint_names=irep.joint_names,
        node_free=roadmap.node_free[: roadmap.n_sightings],
        route_v=route_v,
        start_v=route_v[0],
        goal_v=route_v[-1],
        title=title,
    )
