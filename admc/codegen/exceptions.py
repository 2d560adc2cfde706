"""The generator's error: a configuration it cannot export (a :class:`admc.ProblemError`)."""

from __future__ import annotations

from ..exceptions import ProblemError


class ExportError(ProblemError):
    """The controller's configuration has no C path (a backend, a setting, a size above the
    generator's limits); the message names the setting. Raised before anything is written."""
