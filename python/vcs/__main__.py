"""``python -m vcs``: the command line."""

from vcs.cli import main

raise SystemExit(main())
