"""The part of a :class:`admc.DMC`'s free response due to the inputs it applied (eq. 19).

The controller keeps the applied input changes in a ring buffer; :func:`input_part` predicts
their effect with any step-response model, so that a new model
(:meth:`admc.DMC.set_step_response`) can predict every past move again.
"""

from __future__ import annotations

import numpy as np


def input_part(s_ext: np.ndarray, hist: np.ndarray, pos: int, hist_old: float) -> np.ndarray:
    r"""The free response's part due to the applied inputs, predicted with ``s_ext``.

    :math:`\sum_{j=0}^{n-1} s_{ext}(\min(i + j, M - 1))\,\Delta u(k-1-j)` plus the settled
    sum of older moves: one correlation of the padded model with the history.

    Parameters
    ----------
    s_ext
        The step response extended to the free response's length :math:`M`.
    hist
        The ring of applied input changes; ``hist[pos]`` is the change applied at :math:`k-1`.
    pos
        Where the latest change is.
    hist_old
        The sum of the changes older than the ring.
    """
    m = s_ext.size
    n = hist.size
    newest_first = np.concatenate((hist[pos::-1], hist[:pos:-1]))
    padded = np.empty(m + n - 1)
    padded[:m] = s_ext
    padded[m:] = s_ext[-1]
    out = np.correlate(padded, newest_first, "valid")
    out += s_ext[-1] * hist_old
    return out
