"""``python -m admc``: the command line.

``import admc`` and ``admc.apps.cli`` are light (every heavy module is imported by the command
that needs it, inside :func:`admc.apps.cli.main`, which turns Ctrl-C into one line and exit 130);
the guard below covers the few milliseconds before ``main`` runs, and SIGINT is ignored once
``main`` has returned (a second Ctrl-C on the way out would print a traceback).
"""

import signal
import sys

try:
    from .apps.cli import main
except KeyboardInterrupt:
    print("admc: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

code = main()
signal.signal(signal.SIGINT, signal.SIG_IGN)
raise SystemExit(code)
