"""``python -m admc.apps.cli``: the command line, as ``admc`` (usually ``python -m admc``)."""

from . import main

raise SystemExit(main())
