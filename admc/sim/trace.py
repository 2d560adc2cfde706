"""Closed-loop results as data: :class:`Trace`, with ``to_pandas()``, ``plot()``, ``metrics()``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import metrics as _metrics


@dataclass(frozen=True)
class Trace:
    r"""One closed-loop run, sample by sample (index ``k`` at time ``t[k] = k·dt``).

    Attributes
    ----------
    t
        Sample times (s).
    altitude
        True altitude :math:`h = -z` at ``t`` (m), before the controller acts.
    measured
        What the controller saw: ``altitude + noise``.
    setpoint
        Altitude set-point (m).
    command
        The controller's manipulated variable: the altitude command into the PID loop for
        DMC/ADMC cascades, the thrust for a bare PID.
    thrust_cmd, thrust
        Thrust asked of the motors and thrust they applied after saturation and slew (N).
    disturbance, noise, mass
        Force disturbance (N, up; the step force plus the gust), measurement noise (m),
        vehicle mass (kg).
    thrust_efficiency
        Rotor efficiency :math:`\eta` (the rotors produce :math:`\eta` × ``thrust``); ones
        when not given.
    compute_time
        Wall time of ``controller.step`` (s).
    deadline_miss
        ``compute_time > dt``.
    status
        The controller's status after each step (solver status, ``"fast_path"``, fallback...).
    extra
        Per-sample histories a controller adds (e.g. the adaptive controller's mode and θ).
    """

    name: str
    controller: str
    dt: float
    t: np.ndarray
    altitude: np.ndarray
    measured: np.ndarray
    setpoint: np.ndarray
    command: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    disturbance: np.ndarray
    noise: np.ndarray
    mass: np.ndarray
    compute_time: np.ndarray
    deadline_miss: np.ndarray
    status: tuple[str, ...]
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    thrust_efficiency: np.ndarray = field(default_factory=lambda: np.empty(0))

    def __post_init__(self) -> None:
        # traces built before the rotor efficiency existed: full thrust throughout
        if self.thrust_efficiency.size == 0 and self.t.size > 0:
            object.__setattr__(self, "thrust_efficiency", np.ones(self.t.size))

    def __len__(self) -> int:
        return int(self.t.size)

    def to_pandas(self) -> Any:
        """One row per sample, indexed by time."""
        import pandas as pd

        cols = {
            "altitude": self.altitude,
            "measured": self.measured,
            "setpoint": self.setpoint,
            "command": self.command,
            "thrust_cmd": self.thrust_cmd,
            "thrust": self.thrust,
            "disturbance": self.disturbance,
            "noise": self.noise,
            "mass": self.mass,
            "thrust_efficiency": self.thrust_efficiency,
            "compute_time": self.compute_time,
            "deadline_miss": self.deadline_miss,
            "status": list(self.status),
        }
        for key, arr in self.extra.items():
            cols[key] = list(arr) if np.ndim(arr) > 1 else arr
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def metrics(self, t_dist: float | None = None, band: float = 0.02) -> dict[str, float]:
        """Tracking, effort, disturbance and compute-time metrics (:mod:`admc.metrics`).

        Parameters
        ----------
        t_dist
            Disturbance onset; when given, ``recovery_time`` and ``peak_deviation`` are added
            (recovery band: ``band`` m). Default: the scenario's :attr:`admc.Scenario.onset`
            when the trace came from :func:`admc.simulate` on a disturbed case.
        band
            Relative settling band (and absolute recovery band in metres).
        """
        if t_dist is None:
            scenario = self.info.get("scenario") if isinstance(self.info, dict) else None
            t_dist = getattr(scenario, "onset", None)
        out = _metrics.summarize(
            self.t,
            self.altitude,
            self.setpoint,
            self.thrust,
            band=band,
            u_ref=float(np.median(self.thrust)),
        )
        out["tracking_rmse"] = float(np.sqrt(np.mean((self.altitude - self.setpoint) ** 2)))
        if t_dist is not None:
            out["recovery_time"] = _metrics.recovery_time(
                self.t, self.altitude, self.setpoint, t_dist, band
            )
            out["peak_deviation"] = _metrics.peak_deviation(
                self.t, self.altitude, self.setpoint, t_dist
            )
        stats = _metrics.compute_time_stats(self.compute_time, self.dt)
        out["compute_median_us"] = stats.median * 1e6
        out["compute_p99_us"] = stats.p99 * 1e6
        out["compute_max_us"] = stats.max * 1e6
        out["deadline_misses"] = float(np.count_nonzero(self.deadline_miss))
        out["thrust_tv"] = _metrics.total_variation(self.thrust)
        return out

    def plot(self, axes: Any = None, label: str | None = None) -> dict[str, Any]:
        """Altitude and set-point over thrust; returns ``{"fig", "axes", "lines"}``.

        Never calls ``plt.show()``. Pass the ``axes`` of an earlier call to overlay runs.
        """
        import matplotlib.pyplot as plt

        if axes is None:
            fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
            axes[0].plot(self.t, self.setpoint, "k--", lw=1, label="set-point")
        else:
            fig = axes[0].figure
        lab = label or self.controller
        lines = [
            axes[0].plot(self.t, self.altitude, label=lab)[0],
            axes[1].plot(self.t, self.thrust, label=lab)[0],
        ]
        axes[0].set_ylabel("altitude h (m)")
        axes[1].set_ylabel("thrust u1 (N)")
        axes[1].set_xlabel("t (s)")
        axes[0].legend(loc="best")
        axes[0].set_title(self.name)
        return {"fig": fig, "axes": axes, "lines": lines}
