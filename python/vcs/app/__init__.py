"""The application: the command line, the demo of the paper's case studies, the report and
its plots. The only part of vcs that drives the simulator (:mod:`vcs.world`)."""
