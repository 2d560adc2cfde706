"""The auxiliary output of a :class:`admc.DMC` (e.g. the thrust a PID asks for): its free
response, its QP rows :math:`G_z\\Delta\\mathbf u` and their per-sample bounds.

:class:`AuxiliaryOutput` holds what an :class:`admc.OutputConstraint` adds to the controller;
its free response is corrected with the measured value as eq. (19) corrects the output's.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import toeplitz

from .._validate import MAX_MAGNITUDE, real
from .problem import OutputConstraint


def first_difference(z: np.ndarray, z_prev: float) -> np.ndarray:
    """:math:`z(k+i) - z(k+i-1)` for ``i = 0 … h-1``, with :math:`z(k-1)` = ``z_prev``."""
    dz = z.copy()
    dz[1:] -= z[:-1]
    dz[0] -= z_prev
    return dz


class AuxiliaryOutput:
    """The rows and free response an :class:`admc.OutputConstraint` adds to a controller.

    Parameters
    ----------
    oc
        The bounds on the auxiliary output and its rate.
    z0
        The auxiliary output's value before the first step (e.g. the hover thrust).
    c
        The controller's control horizon.

    Attributes
    ----------
    g
        The auxiliary output's step response, extended (settled) to at least :math:`h + 1`
        samples: the length of its free response.
    Gz
        Its dynamic matrix over the constraint horizon :math:`h`.
    A
        The QP rows: ``Gz``, then (with rate bounds) its first difference.
    lower, upper
        Buffers for the rows' bounds (``A.shape[0]``), concatenated into the QP's bounds.
    z0
        The model-only free response :math:`z^0(k) \\dots`, changed in place only (shifted
        each sample by :meth:`admc.DMC.step` and moved by the known inputs, inline: per-sample
        paths).
    z_meas
        The value measured this sample (:meth:`admc.DMC.record_output`), or None.
    sd
        The response to a unit disturbance step (``disturbance_output_response``), or None.
    """

    def __init__(self, oc: OutputConstraint, z0: float, c: int) -> None:
        z0 = real("z0", z0, max_abs=MAX_MAGNITUDE)
        self.oc = oc
        h = oc.horizon or c
        g = oc.step_response
        m = max(g.size, h + 1)
        self.g = np.r_[g, np.full(m - g.size, g[-1])]
        Gz = np.asarray(toeplitz(self.g[:h], np.zeros(c)), dtype=np.float64)
        rows = [Gz]
        self.rate = oc.n_rows == 2
        if self.rate:  # z(k+i) - z(k+i-1): the first row differs from the measured z(k-1)
            R = Gz.copy()
            R[1:] -= Gz[:-1]
            rows.append(R)
        self.A = np.vstack(rows)
        self.Gz = Gz
        # the rows as constructed: set_scale writes g, Gz and A as these times a scale
        self.scale = 1.0
        self._nominal = (self.g.copy(), Gz.copy(), self.A.copy())
        self.h = h
        self.z_init = z0
        self.lower = np.empty(self.A.shape[0])
        self.upper = np.empty(self.A.shape[0])
        self.z0 = np.full(m, z0)
        self.tmp = np.empty(m)
        self.z_meas: float | None = None
        self.sd: np.ndarray | None = None

    def set_scale(self, scale: float) -> None:
        r"""The auxiliary output's step response, and so its rows, times ``scale`` from now on
        (in place: the views and buffers stay valid). The free response :math:`z^0` is left
        as it is: the measured value corrects it every sample (eq. 19's form)."""
        g, Gz, A = self._nominal
        np.multiply(g, scale, out=self.g)
        np.multiply(Gz, scale, out=self.Gz)
        np.multiply(A, scale, out=self.A)
        self.scale = scale

    def reset(self) -> None:
        """Back to ``z0`` at rest, nothing measured."""
        self.z0[:] = self.z_init
        self.z_meas = None

    def free(self) -> tuple[np.ndarray, float]:
        r"""Free response :math:`z^{free}(k \dots k+h-1)` and :math:`z(k-1)`, feedback-corrected."""
        z0 = self.z0
        if self.z_meas is None:
            return z0[1 : self.h + 1], float(z0[0])
        corr = self.z_meas - z0[0]
        return z0[1 : self.h + 1] + corr, self.z_meas

    def bind(self, lower: np.ndarray, upper: np.ndarray, k: int) -> None:
        """Views into the QP bounds (the rows from ``k`` on) and the free response, so that the
        per-sample bounds are written by a few ufuncs with ``out=`` and no temporaries."""
        h = self.h
        self._zv = self.z0[1 : h + 1]  # z0 is only ever changed in place
        self._zf_buf = np.empty(h)
        self._dz_buf = np.empty(h)
        self._lz, self._uz = lower[k : k + h], upper[k : k + h]
        self._lr, self._ur = lower[k + h : k + 2 * h], upper[k + h : k + 2 * h]

    def write_bounds(self) -> None:
        r"""The rows' bounds into the views of :meth:`bind`: :math:`z_{min} - z^{free}` and,
        with rate rows, the same for its first difference."""
        oc = self.oc
        zf = self._zf_buf
        z0 = self.z0
        if self.z_meas is None:
            np.copyto(zf, self._zv)
            z_prev = float(z0[0])
        else:
            np.add(self._zv, self.z_meas - z0[0], out=zf)
            z_prev = self.z_meas
        np.subtract(oc.lower, zf, out=self._lz)
        np.subtract(oc.upper, zf, out=self._uz)
        if self.rate:
            dz = self._dz_buf
            np.subtract(zf[1:], zf[:-1], out=dz[1:])
            dz[0] = zf[0] - z_prev
            np.subtract(oc.rate_lower, dz, out=self._lr)
            np.subtract(oc.rate_upper, dz, out=self._ur)

    def violation(self, du: np.ndarray) -> float:
        """Largest violation of the output's (and its rate's) bounds by the moves ``du``."""
        oc = self.oc
        zf, z_prev = self.free()
        z = self.Gz @ du
        z += zf
        worst = max(0.0, oc.lower - z.min(), z.max() - oc.upper)
        if self.rate:
            dz = first_difference(z, z_prev)
            worst = max(worst, oc.rate_lower - dz.min(), dz.max() - oc.rate_upper)
        return float(worst)
