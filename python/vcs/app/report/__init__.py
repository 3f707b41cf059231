"""The report of a run of the pipeline: what a person would rather look at than numbers.

A run leaves a folder that opens in a browser with no server: ``index.html`` (written by
:func:`write_index`) shows the summary, the tables and every figure; ``summary.json`` (written by
:func:`write_summary`) keeps the same numbers for programs. The figures are

- :func:`filmstrip`: the robot along a planned path, a few frames side by side (the paper's
  figure 7, row 4, "path being executed");
- :func:`animation`: the same path as an animated GIF;
- :func:`vcs_path_figure`: the VCS coloured by each joint, the nodes the obstacle deleted in
  black and the planned route drawn through it (figures 1d, 7 row 3 and 8);
- the scree plot and the VCS scatter of :mod:`vcs.app.plots`, and the convergence curves of
  the two learners of figure 6, which :func:`~vcs.maps.figure6.plot_figure6` already draws
  (so this module has no function of its own for them).

Every file is written through :func:`vcs.io.atomic.atomic_write`, so a report folder never holds a
half-written picture or page, even if the run is killed while writing it.
"""

from vcs.app.report.frames import animation, filmstrip
from vcs.app.report.page import write_index
from vcs.app.report.summary import write_summary
from vcs.app.report.vcs_figure import roadmap_figure, vcs_path_figure

__all__ = [
    "filmstrip",
    "animation",
    "vcs_path_figure",
    "roadmap_figure",
    "write_index",
    "write_summary",
]
