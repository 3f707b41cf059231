"""Figures written to disk: matplotlib without a display, PNGs written atomically.

A name a user gave (a joint, a camera, a file) goes into a figure's text through
:func:`vcs._names.plot_text`, so that matplotlib draws it as given: unescaped, ``$\\foo$`` is
mathtext that fails when the figure is drawn, and a lone surrogate cannot be drawn at all.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: never needs a display
import matplotlib.pyplot as plt  # noqa: E402

from vcs.io.atomic import atomic_write  # noqa: E402

__all__ = ["plt", "save_figure"]


def save_figure(fig: plt.Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (PNG unless the suffix says otherwise) atomically, creating
    the folder, and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".") or "png"
    try:
        return atomic_write(
            path, lambda fh: fig.savefig(fh, dpi=120, bbox_inches="tight", format=fmt)
        )
    finally:
        plt.close(fig)
