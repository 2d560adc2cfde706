"""Adaptive DMC (§3.1, §4, Fig. 6): supervisors and the controller variants, a module each.

- :mod:`.modes`: the two modes and what supervisors and controllers share;
- :mod:`.poles`: the estimated poles and their distance to the nominal ones;
- :mod:`.pole_supervisor`: the paper's supervisor on the poles (and the DC gain);
- :mod:`.force_supervisor`: the supervisor of the force estimate;
- :mod:`.rls_dmc`: :class:`AdaptiveDMC`, RLS on the ARX (the ``rls`` and ``paper`` variants);
- :mod:`.force_dmc`: :class:`ForceAdaptiveDMC`, the ``force`` variant;
- :mod:`.change_supervisor`: the CUSUM supervisor of the default ADMC's filter bandwidth;
- :mod:`.physical`: :class:`PhysicalAdaptation`, the default ADMC's adaptation (effective mass,
  force feed-forward, the PID's gains re-derived).

Imports estimation and below; docs/architecture.md draws the layers.
"""

from .change_supervisor import ChangeSupervisor, ChangeSupervisorConfig
from .force_dmc import ForceAdaptiveDMC
from .force_supervisor import ForceSupervisor, ForceSupervisorConfig
from .modes import DISTURBANCE, NOMINAL
from .physical import PhysicalAdaptation
from .pole_supervisor import MEASURED_RULE, Supervisor, SupervisorConfig
from .poles import pole_distance, polynomial_roots
from .rls_dmc import AdaptiveDMC

__all__ = [
    "DISTURBANCE",
    "MEASURED_RULE",
    "NOMINAL",
    "AdaptiveDMC",
    "ChangeSupervisor",
    "ChangeSupervisorConfig",
    "ForceAdaptiveDMC",
    "ForceSupervisor",
    "ForceSupervisorConfig",
    "PhysicalAdaptation",
    "Supervisor",
    "SupervisorConfig",
    "pole_distance",
    "polynomial_roots",
]
