"""``admc bench``: the solve replay (:mod:`.solve`), loop throughput (:mod:`.simulate`), the
plant's step (:mod:`.plant`), the adaptive step (:mod:`.adaptive`) and the peers (:mod:`.peers`);
what they share (the replay's plant, the machine line) is :mod:`.common`."""
