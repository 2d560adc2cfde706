"""A bounded per-sample record (a ring buffer) for controllers that run for hours.

A controller appends a few numbers each sample; a list would grow by hundreds of bytes a step
(about 58 MB an hour at 40 Hz for :class:`admc.AdaptiveDMC`). :class:`History` preallocates
``length`` rows per field and overwrites the oldest, so memory is flat however long the flight;
reading gives the last ``min(n, length)`` samples in time order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import ProblemError

#: Default number of samples kept: 10 minutes at 40 Hz.
DEFAULT_HISTORY_LENGTH = 24_000


def history_length(value: object) -> int:
    """Validate a history length (an integer >= 1)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ProblemError(f"history_length: must be an integer >= 1, got {value!r}")
    if not 1 <= int(value) <= 10**9:
        raise ProblemError(f"history_length: must lie in 1 .. 1e9, got {value!r}")
    return int(value)


class History:
    """The last ``length`` samples of a few named fields, a ring of row tuples.

    Parameters
    ----------
    length
        Samples kept (the ring's size).
    fields
        ``name -> dtype`` of each column, in the order of the rows written; a column whose
        entries are sequences (a parameter vector, a list of poles) becomes a 2-d array.

    Notes
    -----
    :meth:`record` stores one row (a tuple, in ``fields`` order) in a preallocated list: one
    item assignment, the cheapest record a Python loop can make. Values must not be mutated
    afterwards (controllers hand over fresh lists). Reading converts: ``history[name]`` is an
    array of the held samples, oldest first; :meth:`last` the latest value; ``len(history)``
    the samples held; :attr:`n_total` the samples ever written.
    """

    __slots__ = ("_dtypes", "_index", "_rows", "length", "n_total", "row")

    def __init__(self, length: int, fields: dict[str, Any]) -> None:
        self.length = history_length(length)
        self._dtypes = dict(fields)
        self._index = {name: i for i, name in enumerate(fields)}
        self._rows: list[tuple[Any, ...] | None] = [None] * self.length
        self.row = -1
        self.n_total = 0

    def record(self, values: tuple[Any, ...]) -> None:
        """Store one sample (a tuple in ``fields`` order), overwriting the oldest when full."""
        row = self.row + 1
        if row == self.length:
            row = 0
        self._rows[row] = values
        self.row = row
        self.n_total += 1

    def last(self, name: str) -> Any:
        """The latest value of ``name`` (``IndexError`` before the first sample)."""
        if self.n_total == 0:
            raise IndexError(f"history: no sample of {name!r} yet")
        row = self._rows[self.row]
        assert row is not None
        return row[self._index[name]]

    def __len__(self) -> int:
        return min(self.n_total, self.length)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def keys(self) -> tuple[str, ...]:
        """The field names."""
        return tuple(self._index)

    def _held(self) -> list[tuple[Any, ...]]:
        rows = self._rows
        if self.n_total <= self.length:
            held = rows[: self.n_total]
        else:
            held = rows[self.row + 1 :] + rows[: self.row + 1]
        return held  # type: ignore[return-value]

    def __getitem__(self, name: str) -> np.ndarray:
        i = self._index[name]
        return np.array([r[i] for r in self._held()], dtype=self._dtypes[name])

    def to_pandas(self) -> Any:
        """The held samples as a DataFrame (vector fields become ``name[i]`` columns), indexed
        by sample number."""
        import pandas as pd

        n = len(self)
        index = np.arange(self.n_total - n, self.n_total)
        cols: dict[str, Any] = {}
        for name in self._index:
            values = self[name]
            if values.ndim == 1:
                cols[name] = values
            else:
                for j in range(values.shape[1]):
                    cols[f"{name}[{j}]"] = values[:, j]
        return pd.DataFrame(cols, index=pd.Index(index, name="sample"))

    def __repr__(self) -> str:
        return f"History(length={self.length}, held={len(self)}, fields={list(self._index)})"
