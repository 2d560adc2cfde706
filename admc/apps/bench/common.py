"""What the benchmarks share: the replay's plant, limits and set-point, and the machine line.

The replay of ``admc bench solve``, ``adaptive`` and ``peers`` (and the ARX soak) runs on the
paper's ARX plant (eqs 6-7) with a deliberate gain and pole mismatch, under thrust and slew
limits chosen so that the bounds are active on a good share of the steps.
"""

from __future__ import annotations

import platform

from ...dmc.problem import Constraints

#: Plant used in the replay: the paper's ARX with a mismatch, so the loop is not trivial.
PLANT_A = (-1.80, 0.8050)
PLANT_B = (0.0050,)
CONSTRAINTS = Constraints(u_min=-1.2, u_max=1.2, du_min=-0.1, du_max=0.1)


def setpoint(k: int) -> float:
    """The replay's square-wave set-point at step ``k`` (100 steps per level)."""
    return (1.0, 0.0, -0.8, 0.3)[(k // 100) % 4]


def machine() -> str:
    """A one-line description of this machine."""
    import os

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"
