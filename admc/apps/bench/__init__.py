"""``admc bench``: the solve replay and loop throughput (:mod:`.solve`), the adaptive step
(:mod:`.adaptive`) and the peers (:mod:`.peers`)."""
