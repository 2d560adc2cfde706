"""``admc report``: the PID / DMC / ADMC comparison as one self-contained HTML report."""

from .build import write_report

__all__ = ["write_report"]
