"""``python -m admc``: the command line.

``import admc`` and ``admc.cli`` are light (every heavy module is imported by the command
that needs it, inside :func:`admc.cli.main`, which turns Ctrl-C into one line and exit 130);
the guard below covers the few milliseconds before ``main`` runs.
"""

import sys

try:
    from .cli import main
except KeyboardInterrupt:
    print("admc: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

raise SystemExit(main())
