"""The report of a run of the pipeline: what a person would rather look at than numbers.

A run leaves a folder that opens in a browser with no server. ``index.html`` is one section
per stage of the paper, each a few sentences and its pictures (:mod:`.story` writes the page,
:mod:`.irep_sections`, :mod:`.plan_sections` and :mod:`.plan_ends` make the sections,
:mod:`.runs` puts together ``vcs demo``'s and :mod:`.plan_runs` ``vcs plan --report``'s, of one
plan, a refused one, or ``--pairs``, :mod:`.words` says the codes and numbers in words);
``summary.json`` (:func:`write_summary`) keeps the numbers for programs. :func:`write_index` is
the plain page of a list of figures and tables. The figures are

- :func:`filmstrip`: the robot along a planned path, a few frames side by side, captioned (the
  paper's figure 7, row 4, "path being executed");
- :func:`animation`: the same path as an animated GIF;
- :func:`vcs_path_figure`: the VCS coloured by each joint, the nodes the obstacle deleted in
  black and the planned route drawn through it (figures 1d, 7 row 3 and 8);
- :mod:`.pictures`: the sightings as a grid, the obstacle pictures beside the segmented
  obstacle, the distinguishability check's closest pairs, the planning trials' outcomes;
- the scree plot and the VCS scatter of :mod:`vcs.app.plots`, and the convergence curves of
  the two learners of figure 6, which :func:`~vcs.maps.figure6.plot_figure6` draws.

Every file is written through :func:`vcs.io.atomic.atomic_write`, so a report folder never holds a
half-written picture or page, even if the run is killed while writing it.
"""

from typing import TYPE_CHECKING

from vcs._lazy import lazy_names

if TYPE_CHECKING:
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

# Loaded on first use: the figures need matplotlib (half a second), which the command line's
# words (:mod:`.words`) do not.
__getattr__, __dir__ = lazy_names(
    "vcs.app.report",
    {
        "animation": "vcs.app.report.frames",
        "filmstrip": "vcs.app.report.frames",
        "write_index": "vcs.app.report.page",
        "write_summary": "vcs.app.report.summary",
        "roadmap_figure": "vcs.app.report.vcs_figure",
        "vcs_path_figure": "vcs.app.report.vcs_figure",
    },
    globals(),
)
