"""What the benchmarks share: the replay's plant, limits and set-point, and the machine line.

The replay of ``admc bench solve``, ``adaptive`` and ``peers`` (and the ARX soak) runs on the
paper's ARX plant (eqs 6-7) with a deliberate gain and pole mismatch, under thrust and slew
limits chosen so that the bounds are active on a good share of the steps.
"""

from __future__ import annotations

import platform
from collections.abc import Iterator
from contextlib import contextmanager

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


@contextmanager
def realtime(priority: int = 50) -> Iterator[str]:
    """Run the block as a real-time loop would: ``SCHED_FIFO`` at ``priority`` (ordinary
    processes can no longer preempt it; the kernel still keeps 5 % of each second for them)
    and the process's memory locked (no page fault inside a sample). Yields what was
    granted, e.g. ``"SCHED_FIFO 50, memory locked"``, or ``"not granted: <reason>"`` (an
    unprivileged user, a system without the call): the block then runs as it would have.
    The previous policy is restored and the memory unlocked on exit."""
    import ctypes
    import os

    granted: list[str] = []
    policy = param = None
    setter = getattr(os, "sched_setscheduler", None)
    try:
        if setter is None:
            raise OSError("no sched_setscheduler on this system")
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
        granted.append(f"SCHED_FIFO {priority}")
    except OSError as err:
        policy = None
        granted.append(f"not granted: {err.strerror or err}")
    libc = None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
            granted.append("memory locked")
        else:
            libc = None
    except (OSError, AttributeError):
        libc = None
    try:
        yield ", ".join(granted)
    finally:
        if libc is not None:
            libc.munlockall()
        if policy is not None and setter is not None and param is not None:
            setter(0, policy, param)
