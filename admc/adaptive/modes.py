"""The two modes of a supervised ADMC (Fig. 6) and what the supervisors and the adaptive
controllers share: the confirm-and-dwell switch and the wrapped DMC's status."""

from __future__ import annotations

from typing import Any

from ..dmc.controller import DMC

NOMINAL = "nominal"
DISTURBANCE = "disturbance"


class _ModeSwitch:
    """The counting both supervisors share: a switch needs ``confirm`` consecutive samples that
    ask for it and ``dwell`` samples in the current mode; each switch is recorded."""

    mode: str
    k: int
    _in_mode: int
    _streak: int
    switches: list[tuple[int, str]]

    def _reset_counters(self) -> None:
        self.mode = NOMINAL
        self.k = 0
        self._in_mode = 0
        self._streak = 0
        self.switches = []

    def _confirm(self, leaving: bool, confirm: int, dwell: int) -> str:
        self._streak = self._streak + 1 if leaving else 0
        if self._streak >= confirm and self._in_mode >= dwell:
            self.mode = DISTURBANCE if self.mode == NOMINAL else NOMINAL
            self.switches.append((self.k - 1, self.mode))
            self._in_mode = 0
            self._streak = 0
        return self.mode


class _SupervisedDMC:
    """What an adaptive controller wrapping a :class:`admc.DMC` and a supervisor exposes."""

    dmc: DMC
    supervisor: Any

    @property
    def last_status(self) -> Any:
        """The DMC's last status."""
        return self.dmc.last_status

    @property
    def last_fast_path(self) -> bool:
        """Whether the DMC took the fast path."""
        return self.dmc.last_fast_path

    @property
    def last_fallback(self) -> str | None:
        """The DMC's last fallback."""
        return self.dmc.last_fallback

    @property
    def switch_times(self) -> list[tuple[int, str]]:
        """Sample indices and the mode entered at each switch."""
        return list(self.supervisor.switches)
