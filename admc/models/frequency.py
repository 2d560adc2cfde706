r"""Fast frequency responses of a cascade's loops, from its blocks' own responses.

:func:`admc.models.linear.cascade_margins` describes a cascade as blocks (the DMC, the PID's
halves, the plant, the sensor, the filter, ...) and connections. Its reference path joins them
with ``control.interconnect`` into one ~300-state system and evaluates that on a grid, one
300 × 300 solve per frequency. Here each block is evaluated on its own and the connections are
solved per frequency as a small linear system in the block signals:

.. math::

    v = G(z)\,u, \quad u = K v + e\,r \quad\Longrightarrow\quad (I - G(z) K)\,v = G(z)\,e\,r,

with :math:`G(z)` block-diagonal (each block's response), :math:`K` the connections and
:math:`e` the cut input. The DMC, the only large block, is evaluated from its structure
(:func:`dmc_frequency_response`: an FIR in :math:`z^{-1}` over :math:`1 - z^{-1}`, :math:`O(M)`
per frequency) instead of from its state space. The margins are the roots of
:math:`|L| = 1` and :math:`\operatorname{Im} L = 0` (with :math:`\operatorname{Re} L < 0`)
bracketed on the reference's own grid and refined on the exact :math:`L` by Brent's method
(:func:`loop_crossings`), where the reference refines a spline through the grid.

The closed loop's state matrix, for the spectral radius, comes from the same blocks
(:meth:`Network.closed_loop`): a few matrix products, no ``interconnect``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: A block's frequency response: angular frequencies (rad/s) to an array
#: ``(n_w, n_outputs, n_inputs)``.
Response = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- the DMC


def dmc_gains(
    dmc: Any, alpha: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    r"""``(s, sd, kx, ky)``: the unconstrained DMC's first move as
    :math:`\Delta u = k_y y + \mathbf k_x^\top \mathbf y^{0\prime}`, with its extended step
    response :math:`\mathbf s` and disturbance response :math:`\mathbf s^d` (zeros if none).

    :func:`admc.models.linear.dmc_state_space` is built from these gains: with
    :math:`\mathbf h_1` the first row of :math:`H` (eq. 20),
    :math:`k_y = \mathbf h_1^\top(\boldsymbol\alpha - \mathbf 1)`,
    :math:`k_{x,0} = \sum \mathbf h_1`, :math:`k_{x,1..p} = -\mathbf h_1`.
    """
    s = np.asarray(dmc._s_ext, dtype=float)
    m, p = s.size, dmc.p
    h1 = np.asarray(dmc.H[0], dtype=float)
    alpha_pow = dmc._alpha_pow if alpha is None else float(alpha) ** np.arange(1, p + 1)
    ky = float(h1 @ (alpha_pow - 1.0))
    kx = np.zeros(m)
    kx[1 : p + 1] -= h1
    kx[0] += h1.sum()
    sd = np.asarray(dmc._sd, dtype=float) if dmc._sd is not None else np.zeros(m)
    return s, sd, kx, ky


def dmc_frequency_response(dmc: Any, dt: float, alpha: float | None = None) -> Response:
    r"""The unconstrained DMC's response from ``[y, d]`` to :math:`u`, as a function of the
    angular frequency.

    The free response is the past moves and disturbance changes seen through the step
    responses, :math:`y^{0\prime}_i(k) = \sum_{j\ge1} s_{i+j-1}\Delta u(k-j)
    + \sum_{j\ge0} s^d_{i+j}\Delta d(k-j)` (indices held at :math:`M-1`, where the responses
    are settled), so the move :math:`\Delta u = k_y y + \mathbf k_x^\top\mathbf y^{0\prime}`
    (:func:`dmc_gains`) is

    .. math::

        \Delta U = k_y Y + A(z)\,\Delta U + B(z)\,\Delta D, \qquad
        A(z) = \sum_{j=1}^{M-1} a_j z^{-j}, \quad B(z) = \sum_{j=0}^{M-2} b_j z^{-j},

    :math:`a_j = \sum_i k_{x,i} s_{i+j-1}`, :math:`b_j = \sum_i k_{x,i} s^d_{i+j}`; both
    FIRs end at :math:`M` because :math:`\sum_i k_{x,i} = 0`. Hence

    .. math::

        U = \frac{k_y}{(1 - A(z))(1 - z^{-1})}\,Y + \frac{B(z)}{1 - A(z)}\,D,

    the transfer function of :func:`admc.models.linear.dmc_state_space` with its modes that
    no input reaches left out; :math:`O(M)` per frequency.
    """
    s, sd, kx, ky = dmc_gains(dmc, alpha)
    m, p = s.size, dmc.p
    k = kx[: p + 1]
    # s and sd held at their last value beyond M - 1: a_j = sum_i k_i s[i + j - 1]
    s_pad = np.concatenate([s, np.full(p + 1, s[-1])])
    sd_pad = np.concatenate([sd, np.full(p + 1, sd[-1])])
    a = np.correlate(s_pad[: m + p - 1], k, mode="valid")[: m - 1]  # a_1 .. a_{M-1}
    b = np.correlate(sd_pad[: m + p - 1], k, mode="valid")[: m - 1]  # b_0 .. b_{M-2}
    one_minus_a = np.concatenate([[1.0], -a])  # 1 - A(z), coefficients of z^0, z^-1, ...

    has_d = bool(np.any(b))
    last: list[np.ndarray] = []  # the last grid and its response: both loop breaks share it

    def response(w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        if last and last[0].shape == w.shape and np.array_equal(last[0], w):
            return last[1]
        zinv = np.exp(-1j * w * dt)
        den = _fir(one_minus_a, w, dt)
        out = np.zeros((w.size, 1, 2), dtype=complex)
        out[:, 0, 0] = ky / (den * (1.0 - zinv))
        if has_d:
            out[:, 0, 1] = _fir(b, w, dt) / den
        if w.size > 32:
            last[:] = [w.copy(), out]
        return out

    return response


def _fir(c: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    r""":math:`\sum_j c_j z^{-j}` at :math:`z = e^{i w \Delta t}`: the powers at once for a
    few frequencies (the root refinement), Horner's rule over a grid."""
    if w.size <= 32:
        return np.exp(-1j * dt * np.outer(w, np.arange(c.size))) @ c
    zinv = np.exp(-1j * w * dt)
    acc = np.full(w.size, c[-1], dtype=complex)
    for cj in c[-2::-1]:
        acc *= zinv
        acc += cj
    return acc


# --------------------------------------------------------------------------- the network


@dataclass(frozen=True)
class Network:
    """Blocks joined by connections, in the naming of ``control.interconnect``.

    Each block has a ``name``, ``input_labels``, ``output_labels`` and ``A, B, C, D`` (a
    python-control ``StateSpace``); a connection ``[input, output]`` feeds the block input
    ``"block.label"`` from the block output ``"block.label"`` (``"-block.label"`` negated).
    An input no connection feeds is zero.
    """

    blocks: tuple[Any, ...]
    inputs: dict[str, int]
    outputs: dict[str, int]
    links: tuple[tuple[int, int, float], ...]

    @classmethod
    def of(cls, blocks: Sequence[Any], connections: Sequence[Sequence[str]]) -> Network:
        """The network of ``blocks`` joined by ``connections``."""
        inputs: dict[str, int] = {}
        outputs: dict[str, int] = {}
        for b in blocks:
            for label in b.input_labels:
                inputs[f"{b.name}.{label}"] = len(inputs)
            for label in b.output_labels:
                outputs[f"{b.name}.{label}"] = len(outputs)
        links = []
        for dest, *sources in connections:
            for src in sources:
                sign = -1.0 if src.startswith("-") else 1.0
                links.append((inputs[dest], outputs[src.lstrip("-")], sign))
        return cls(tuple(blocks), inputs, outputs, tuple(links))

    def _k(self) -> np.ndarray:
        k = np.zeros((len(self.inputs), len(self.outputs)))
        for i, o, sign in self.links:
            k[i, o] += sign
        return k

    def evaluator(
        self, inp: str, out: str, dt: float, custom: dict[str, Response] | None = None
    ) -> Callable[[np.ndarray], np.ndarray]:
        """The transfer from the (unconnected) block input ``inp`` to the block output ``out``,
        as a function of the angular frequencies; ``custom`` gives some blocks' responses by
        name (the DMC's, :func:`dmc_frequency_response`), the others are evaluated together
        as one block-diagonal state space (one small solve per frequency)."""
        custom = custom or {}
        A, B, C, D = self._stacked(skip=set(custom))
        k = self._k()
        n_o, n_x = len(self.outputs), A.shape[0]
        i_ext, o_ext = self.inputs[inp], self.outputs[out]
        placed = []
        io, ii = 0, 0
        for b in self.blocks:
            no, ni = len(b.output_labels), len(b.input_labels)
            if b.name in custom:
                placed.append((custom[b.name], slice(io, io + no), slice(ii, ii + ni)))
            io, ii = io + no, ii + ni
        eye_o, eye_x = np.eye(n_o), np.eye(n_x)

        def evaluate(w: np.ndarray) -> np.ndarray:
            w = np.atleast_1d(np.asarray(w, dtype=float))
            z = np.exp(1j * w * dt)
            rhs = np.broadcast_to(B, (w.size, *B.shape))
            x = np.linalg.solve(z[:, None, None] * eye_x - A, rhs)
            g = C @ x + D
            for resp, rows, cols in placed:
                g[:, rows, cols] = resp(w)
            v = np.linalg.solve(eye_o - g @ k, g[:, :, i_ext : i_ext + 1])
            return v[:, o_ext, 0]

        return evaluate

    def _stacked(
        self, skip: set[str] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The blocks' ``A, B, C, D`` stacked block-diagonally on all the network's inputs and
        outputs; the blocks named in ``skip`` left out (no states, no feedthrough)."""
        skip = skip or set()
        ns = [0 if b.name in skip else np.asarray(b.A).shape[0] for b in self.blocks]
        n, n_o, n_i = sum(ns), len(self.outputs), len(self.inputs)
        Ab, Bb = np.zeros((n, n)), np.zeros((n, n_i))
        Cb, Db = np.zeros((n_o, n)), np.zeros((n_o, n_i))
        xs, io, ii = 0, 0, 0
        for b, nx in zip(self.blocks, ns, strict=True):
            no, ni = len(b.output_labels), len(b.input_labels)
            if b.name not in skip:
                Ab[xs : xs + nx, xs : xs + nx] = b.A
                Bb[xs : xs + nx, ii : ii + ni] = b.B
                Cb[io : io + no, xs : xs + nx] = b.C
                Db[io : io + no, ii : ii + ni] = b.D
            xs, io, ii = xs + nx, io + no, ii + ni
        return Ab, Bb, Cb, Db

    def closed_loop(self, out: str) -> tuple[np.ndarray, np.ndarray]:
        r"""``(A, c)``: the state matrix of the network with every connection closed and no
        input, and the row reading the block output ``out`` from the state.

        States are the blocks' states stacked; with :math:`x^+ = A_b x + B_b u`,
        :math:`v = C_b x + D_b u` (block-diagonal) and :math:`u = K v`:
        :math:`v = (I - D_b K)^{-1} C_b x`, :math:`A = A_b + B_b K (I - D_b K)^{-1} C_b`.
        """
        Ab, Bb, Cb, Db = self._stacked()
        k = self._k()
        read = np.linalg.solve(np.eye(len(self.outputs)) - Db @ k, Cb)  # v = read x
        return Ab + Bb @ (k @ read), read[self.outputs[out]]


# --------------------------------------------------------------------------- margins


@dataclass(frozen=True)
class Crossings:
    """Where a loop crosses the unit circle and the negative real axis, and its value there.

    ``gain`` is :math:`1/|L|` at each phase crossover ``w_phase`` (where
    :math:`\\operatorname{Im} L = 0`, :math:`\\operatorname{Re} L \\le 0`), ``phase`` the
    phase margin (degrees, :math:`\\angle L + 180°` wrapped to :math:`(-180°, 180°]`) at each
    gain crossover ``w_gain`` (:math:`|L| = 1`): python-control's ``stability_margins``
    (``returnall``) conventions.
    """

    gain: np.ndarray
    phase: np.ndarray
    w_phase: np.ndarray
    w_gain: np.ndarray


def loop_crossings(loop: Callable[[np.ndarray], np.ndarray], w: np.ndarray) -> Crossings:
    r"""The crossings of ``loop`` (angular frequencies to :math:`L`) bracketed on the grid
    ``w`` and refined on ``loop`` itself (Brent's method, ``scipy.optimize.brentq``, to
    1e-13 rad/s).

    The brackets are those of python-control's ``stability_margins`` on the grid's data: sign
    changes of :math:`|L| - 1`, and of :math:`\operatorname{Im} L` where
    :math:`\operatorname{Re} L \le 0` at the bracket's left end. Two crossings closer than
    the grid's spacing are missed, as they are there.
    """
    from scipy.optimize import brentq

    w = np.asarray(w, dtype=float)
    lw = loop(w)

    def mod(x: float) -> float:
        return float(abs(loop(np.array([x]))[0]) - 1.0)

    def imag(x: float) -> float:
        return float(loop(np.array([x]))[0].imag)

    def roots(f: Callable[[float], float], idx: np.ndarray) -> np.ndarray:
        return np.array([brentq(f, w[i], w[i + 1], xtol=1e-13) for i in idx], dtype=float)

    finite = np.isfinite(lw)
    both = finite[:-1] & finite[1:]  # a pole on the grid (never seen) brackets nothing
    with np.errstate(invalid="ignore"):
        i_gain = np.nonzero(both & (np.diff(np.sign(np.abs(lw) - 1.0)) != 0))[0]
        i_phase = np.nonzero(both & (np.diff(np.sign(lw.imag)) != 0))[0]
    i_phase = i_phase[lw.real[i_phase] <= 0]
    w_gain, w_phase = roots(mod, i_gain), roots(imag, i_phase)
    l_gain = loop(w_gain) if w_gain.size else np.zeros(0, dtype=complex)
    l_phase = loop(w_phase) if w_phase.size else np.zeros(0, dtype=complex)
    with np.errstate(divide="ignore"):
        gain = 1.0 / np.abs(l_phase)
    phase = np.remainder(np.angle(l_gain, deg=True), 360.0) - 180.0
    return Crossings(gain=gain, phase=phase, w_phase=w_phase, w_gain=w_gain)


def margin_grid(dt: float, n_freq: int) -> np.ndarray:
    """The frequency grid of :func:`admc.models.linear.cascade_margins`: ``n_freq`` points
    log-spaced from 1e-3 rad/s to just below the Nyquist frequency."""
    return np.logspace(-3, math.log10(math.pi / dt * 0.999), n_freq)


def spectral_radius(A: np.ndarray, c: np.ndarray) -> float:
    """Largest pole modulus of the closed loop ``A``, leaving out the modes at exactly 1 that
    the output row ``c`` does not see."""
    eigvals, vectors = np.linalg.eig(np.asarray(A))
    # leave out the modes at exactly 1 that no output sees: eq. (19) makes a constant added to
    # the free response (and the matching input) invisible, so they are internal invariances
    c = np.atleast_2d(np.asarray(c))
    seen = np.abs(c @ vectors).ravel() > 1e-9 * np.abs(vectors).max(axis=0)
    keep = ~((np.abs(eigvals - 1.0) < 1e-9) & ~seen)
    radii = np.abs(eigvals[keep])
    return float(radii.max()) if radii.size else 0.0
