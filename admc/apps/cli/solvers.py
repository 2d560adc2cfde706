"""``admc solvers``: the solver names that work here."""

from __future__ import annotations

import argparse
from typing import Any

from .common import _sub


def _solvers(args: argparse.Namespace) -> int:
    from ... import available_solvers

    print("\n".join(available_solvers()))
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``solvers`` subcommand to the ``admc`` parser."""
    _sub(sub, "solvers", "list the solver names that work here", "admc solvers", _solvers)
