"""Figures a person would rather look at than numbers: the scree plot of the residual
variance (paper, figures 1c and 2) and the VCS scatter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from vcs._names import plot_text
from vcs.io.figures import plt, save_figure

__all__ = ["save_figure", "scree_plot", "vcs_scatter"]


def scree_plot(
    residual_variance: ArrayLike, dof: int | None, path: str | Path, *, title: str = ""
) -> Path:
    """Residual variance against target dimension, the chosen DOF marked.

    Parameters
    ----------
    residual_variance : array-like of shape (max_dim,)
        ``1 - R^2`` for dimensions ``1..max_dim``.
    dof : int or None
        The estimated degrees of freedom, drawn as a vertical marker.
    path : str or Path
        PNG file to write.
    title : str, optional
        Drawn as given (a file name in it is not read as mathtext); default "Residual
        variance (scree plot)".
    """
    rv = np.asarray(residual_variance, dtype=float)
    dims = np.arange(1, len(rv) + 1)
    # A DOF that was given instead of estimated comes with no curve (all NaN).
    top = float(np.max(rv[np.isfinite(rv)])) if np.isfinite(rv).any() else 1.0
    fig, ax = plt.subplots(figsize=(4.2, 3.2))
    ax.plot(dims, rv, "o-", color="tab:blue")
    if dof is not None:
        ax.axvline(dof, color="tab:red", ls="--", lw=1)
        ax.annotate(
            f"DOF = {dof}",
            (dof, top),
            color="tab:red",
            xytext=(4, -10),
            textcoords="offset points",
        )
    ax.set_xlabel("embedding dimension")
    ax.set_ylabel("residual variance")
    ax.set_xticks(dims)
    ax.set_title(plot_text(title) if title else "Residual variance (scree plot)")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def vcs_scatter(
    embedding: ArrayLike,
    colour: ArrayLike,
    path: str | Path,
    *,
    label: str = "q",
    title: str = "Visual Configuration Space",
) -> Path:
    """The first two VCS coordinates, coloured by a joint value; ``label`` (the joint's name)
    and ``title`` are drawn as given, never as mathtext."""
    emb = np.asarray(embedding, dtype=float)
    fig, ax = plt.subplots(figsize=(4.2, 3.6))
    second = emb[:, 1] if emb.shape[1] > 1 else np.zeros(len(emb))
    sc = ax.scatter(emb[:, 0], second, c=np.asarray(colour), s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax, label=plot_text(label))
    ax.set_xlabel("$v_1$")
    ax.set_ylabel("$v_2$")
    ax.set_title(plot_text(title))
    ax.set_aspect("equal", adjustable="datalim")
    return save_figure(fig, path)
