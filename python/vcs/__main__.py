"""``python -m vcs``: the command line."""

from vcs.app.cli import main

raise SystemExit(main())
