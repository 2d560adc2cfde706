"""What a :class:`admc.DMC` is told besides the output: a measured disturbance (eq. 17's
:math:`\\mathbf s^d\\Delta d`), input changes it did not choose, and the input the plant really
applied.

:class:`KnownInputs` is the part of :class:`admc.DMC` that folds them into the free response;
:func:`disturbance_vector` lays a disturbance response out on the free response's samples.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import MAX_MAGNITUDE, MAX_MODEL_LENGTH, vector
from .auxiliary import AuxiliaryOutput


def disturbance_vector(name: str, value: np.ndarray | None, m: int) -> np.ndarray | None:
    r""":math:`s^d(1) \dots` validated and laid out on a free response of length ``m`` (None
    stays None); beyond its length the response is settled."""
    if value is None:
        return None
    v = vector(name, value, min_length=1, max_abs=MAX_MAGNITUDE, max_length=MAX_MODEL_LENGTH)
    # sd(1..) lands on y0[1..]: y0[i] += sd(i) Δd; y0[0] (now) is not changed
    out = np.zeros(m)
    n = min(v.size, m - 1)
    out[1 : n + 1] = v[:n]
    out[n + 1 :] = v[n - 1] if n < v.size else v[-1]
    return out


class KnownInputs:
    """The known-input part of :class:`admc.DMC`: the free response :math:`y^0` (and the
    auxiliary output's) gets what the controller is told, not only the moves it chose."""

    u_prev: float
    _d: float
    _sd: np.ndarray | None
    _y0: np.ndarray
    _tmp: np.ndarray
    _s_ext: np.ndarray
    _hist: np.ndarray
    _hpos: int
    _aux: AuxiliaryOutput | None
    _started: bool

    @property
    def disturbance(self) -> float:
        """The disturbance level :math:`d` last given to :meth:`feed_forward` (0 at reset)."""
        return self._d

    def feed_forward(self, d: float) -> None:
        r"""Tell the controller the disturbance level :math:`d(k)` before this sample's
        :meth:`step` (eq. 17's present term).

        The prediction gets :math:`\mathbf s^d\,\Delta d(k)` with
        :math:`\Delta d(k) = d(k) - d(k-1)`: :math:`y^0(k+i) \mathrel{+}= s^d(i)\Delta d(k)`. Needs
        ``disturbance_response``; non-finite or huge values are ignored (nothing raises in
        the loop).
        """
        if self._sd is None:
            return
        d = float(d)
        if not abs(d) < MAX_MAGNITUDE:
            return
        delta = d - self._d
        if delta:
            self._y0 += self._sd * delta
            aux = self._aux
            if aux is not None and aux.sd is not None:
                aux.z0 += aux.sd * delta
            self._d = d

    def add_known_input(self, delta: float) -> None:
        r"""An input change the controller did not choose but the plant gets (e.g. a dither),
        applied from this sample on: the prediction gets :math:`\mathbf s\,\delta` (and the
        auxiliary output :math:`\mathbf g\,\delta`), as a move would, but :attr:`u_prev` (the
        controller's own input) is unchanged. Call it after :meth:`step`."""
        delta = float(delta)
        if not (abs(delta) < MAX_MAGNITUDE) or not delta:
            return
        tmp = self._tmp
        np.multiply(self._s_ext, delta, out=tmp)
        self._y0 += tmp
        aux = self._aux
        if aux is not None:
            ztmp = aux.tmp
            np.multiply(aux.g, delta, out=ztmp)
            aux.z0 += ztmp
        self._hist[self._hpos] += delta

    def shift_origin(self, delta: float) -> None:
        r"""The output's origin moved by ``delta`` (a re-referenced sensor) in a loop whose
        input is a command of the output itself (the cascade's altitude command): the free
        response and the input move with it, :math:`y^0 \mathrel{+}= \delta`,
        :math:`u(k-1) \mathrel{+}= \delta`, and nothing else (the move history, the plan, the
        disturbance and the auxiliary output are kept). A loop with unit DC gain and no
        dependence on the output's level is translation invariant, so ``step(y + δ, sp + δ)``
        then gives the move ``step(y, sp)`` would have: a jump the estimator re-synchronised
        to enters the loop as a set-point step of :math:`-\delta` would, not as an output
        disturbance on top of the inner loop's own reaction. Call it before :meth:`step`;
        non-finite values and a controller not started yet are ignored."""
        delta = float(delta)
        if not abs(delta) < MAX_MAGNITUDE or not delta or not self._started:
            return
        self._y0 += delta
        self.u_prev += delta

    def record_applied(self, u: float) -> None:
        """Tell the controller the input the plant really applied at the last step.

        Use it when an actuator saturates or overrides the command: the move history then
        matches the plant, so the free response cannot wind up.
        """
        u = float(u)
        if not math.isfinite(u):
            return
        correction = u - self.u_prev
        if correction:
            self._y0 += self._s_ext * correction
            self._hist[self._hpos] += correction
            aux = self._aux
            if aux is not None:
                aux.z0 += aux.g * correction
            self.u_prev = u
