"""``python -m admc``: the command line."""

from .cli import main

raise SystemExit(main())
