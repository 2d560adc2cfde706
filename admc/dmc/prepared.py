"""The prepared step-response model of a :class:`admc.DMC`: :math:`G` of eq. (19), the QP
Hessian :math:`P = G^\\top G + rI` and the closed-form gain :math:`H` of eq. (20).

:class:`ModelPreparer` validates a step response and builds its matrices for one controller's
horizons and weight; :class:`PreparedModel` is the result, swapped in by
:meth:`admc.DMC.set_step_response` (:class:`ModelSwap`, the model part of the controller) with
no further factorisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

import solvers

from .._validate import MAX_MAGNITUDE, MAX_MODEL_LENGTH, vector
from ..exceptions import ProblemError, SolverError
from .free_response import input_part
from .solve import translate_errors


@dataclass(frozen=True, eq=False)
class PreparedModel:
    r"""A validated step-response model with its matrices, ready to swap into a :class:`DMC`
    (:meth:`DMC.prepare_step_response`).

    Attributes
    ----------
    s
        :math:`s(1) \dots s(N)`.
    s_ext
        :math:`\mathbf s` extended (settled) to the free response's length.
    G, Gt, neg_Gt
        The dynamic matrix of eq. (19), its transpose and negated transpose.
    H
        The closed-form gain of eq. (20).
    P
        The QP Hessian :math:`G^\top G + rI` (positive definite: its Cholesky succeeded).
    """

    owner: object
    s: np.ndarray
    s_ext: np.ndarray
    G: np.ndarray
    Gt: np.ndarray
    neg_Gt: np.ndarray
    H: np.ndarray
    P: np.ndarray


class ModelPreparer:
    """Builds the :class:`PreparedModel` of a step response for one controller.

    Parameters
    ----------
    n
        Length :math:`N` of the controller's step-response model.
    p, c
        Prediction and control horizons (already validated).
    r
        Move-suppression weight of eq. (15) (already validated).

    Notes
    -----
    The preparer is the ``owner`` of the models it builds: a :class:`PreparedModel` of another
    controller is refused. The free response covers :math:`k \\dots k+M-1` with
    :math:`M = \\max(N, p + 1)` (:attr:`m`); beyond :math:`N` the response is settled.
    """

    def __init__(self, n: int, p: int, c: int, r: float) -> None:
        self.n, self.p, self.c, self.r = n, p, c, r
        self.m = max(n, p + 1)
        self._s0 = np.zeros(p + 1)
        i, j = np.indices((p, c))
        self._g_index = np.where(i >= j, i - j + 1, 0)

    def prepare(self, step_response: np.ndarray | PreparedModel) -> PreparedModel:
        """A model of this controller as it is, or ``step_response`` validated and built
        (:meth:`admc.DMC.prepare_step_response`)."""
        if isinstance(step_response, PreparedModel):
            if step_response.owner is not self:
                raise ProblemError("step_response: prepared for another controller")
            return step_response
        s = vector(
            "step_response",
            step_response,
            min_length=self.n,
            max_abs=MAX_MAGNITUDE,
            max_length=MAX_MODEL_LENGTH,
        )
        return self.build(np.array(s[: self.n], dtype=np.float64))

    def build(self, s: np.ndarray) -> PreparedModel:
        """The matrices of ``s`` (float64, length :math:`N`; made read-only)."""
        if not float(np.abs(s).max()) < MAX_MAGNITUDE:  # NaN fails too; G'G cannot overflow
            raise ProblemError(
                f"step_response: needs finite values below {MAX_MAGNITUDE:g} in magnitude"
            )
        s_ext = np.empty(self.m)
        s_ext[: s.size] = s
        s_ext[s.size :] = s[-1]
        self._s0[1:] = s[: self.p]
        G = self._s0[self._g_index]  # G_ij = s(i - j + 1), 0 above the diagonal (eq. 19)
        Gt = np.ascontiguousarray(G.T)
        P = Gt @ G
        P.flat[:: self.c + 1] += self.r
        # H = (G'G + rI)^-1 G' (eq. 20) by Cholesky (LAPACK dposv): its success proves the QP
        # Hessian positive definite, so no eigen-check is needed downstream
        _, H, info = _dposv(P, Gt)
        if info != 0 or not math.isfinite(float(np.abs(H).max())):
            raise ProblemError(
                "step_response: G'G + rI is not positive definite (r = 0 needs G of full "
                "column rank)"
            )
        s.setflags(write=False)
        return PreparedModel(self, s, s_ext, G, Gt, -Gt, H, P)


class ModelSwap:
    """The model part of :class:`admc.DMC`: prepare a step response, swap it in with the
    solver kept (the adaptive controllers' refresh), and the current :math:`G` and :math:`H`."""

    c: int
    step_response_: np.ndarray
    _preparer: ModelPreparer
    _model: PreparedModel
    _backend: solvers.Solver | None
    _s_ext: np.ndarray
    _G: np.ndarray
    _Gt: np.ndarray
    _neg_Gt: np.ndarray
    _H: np.ndarray
    _P: np.ndarray
    _A: np.ndarray
    _lower: np.ndarray
    _upper: np.ndarray
    _y0: np.ndarray
    _hist: np.ndarray
    _hpos: int
    _hist_old: float

    def prepare_step_response(self, step_response: np.ndarray) -> PreparedModel:
        r"""Validate a step response and build its matrices, without changing the controller.

        Pure: returns a :class:`PreparedModel` (:math:`\mathbf s`, :math:`G`, :math:`H` of
        eq. 20 and the QP Hessian :math:`G^\top G + rI`) that :meth:`set_step_response` swaps
        in with no further factorisation. The adaptive controllers prepare a model on one
        sample and swap it in on the next, so no single sample pays for both.

        Raises
        ------
        ProblemError
            Too short, non-finite or too large values, or :math:`G^\top G + rI` not positive
            definite (its Cholesky factorisation fails).
        """
        return self._preparer.prepare(step_response)

    def _prepare(self, s: np.ndarray) -> PreparedModel:
        """:meth:`prepare_step_response` of a float64 array of the model's length, unchecked."""
        return self._preparer.build(s)

    def _install(self, model: PreparedModel) -> None:
        self.step_response_ = model.s
        self._s_ext = model.s_ext
        self._G, self._Gt, self._neg_Gt = model.G, model.Gt, model.neg_Gt
        self._H, self._P = model.H, model.P
        self._model = model

    def set_step_response(
        self, step_response: np.ndarray | PreparedModel, *, repredict: bool = True
    ) -> None:
        r"""Swap in a new step-response model of the same length, keeping the solver.

        ``step_response`` is an array (at least as long as the current model; the rest is
        ignored) or a :class:`PreparedModel` from :meth:`prepare_step_response`. The QP
        Hessian is updated in place (same sparsity), so no solver is rebuilt. With
        ``repredict`` (default) the part of the free response due to the inputs already applied
        is predicted again with the new model from the input history (the last :math:`N`
        moves and the sum of older ones, which the truncated model treats as settled):

        .. math:: y^0(k+i) \mathrel{+}= \sum_{j \ge 0}
            \big(s_{new}(i+j+1) - s_{old}(i+j+1)\big)\,\Delta u(k-1-j)

        so every past move is predicted by one model, not by the models in force when each
        was made; the disturbance term and eq. (19)'s correction are kept. ``repredict=False``
        keeps the free response as it is.

        Raises
        ------
        ProblemError
            Wrong length, non-finite values, or :math:`G^\top G + rI` not positive definite.
        """
        try:
            model = self.prepare_step_response(step_response)  # type: ignore[arg-type]
        except ProblemError as err:
            raise ProblemError(f"step_response: rejected ({err})") from err
        old = self._model
        if self._backend is not None:
            try:
                with translate_errors():
                    # P is positive definite by construction (its Cholesky succeeded)
                    self._backend.update_trusted_hessian(model.P)
            except ProblemError as err:
                raise ProblemError(f"step_response: rejected ({err})") from err
            except SolverError:
                # a native update failure leaves the backend unusable: rebuild it on the old model
                self._rebuild_backend()
                raise
        self._install(model)
        if repredict:
            self._y0 += input_part(model.s_ext - old.s_ext, self._hist, self._hpos, self._hist_old)

    def _rebuild_backend(self) -> None:
        """Set the backend up again on the current model and bounds (after a native failure)."""
        assert self._backend is not None
        with translate_errors():
            self._backend.setup(
                solvers.QP(self._P, np.zeros(self.c), self._A, self._lower, self._upper)
            )

    @property
    def G(self) -> np.ndarray:
        """The current dynamic matrix (eq. 19)."""
        return self._G

    @property
    def H(self) -> np.ndarray:
        """The current closed-form gain (eq. 20)."""
        return self._H
