"""The controller as generated C: the DMC step, the PID and the Kalman filter in C99.

:mod:`admc.codegen.build` compiles the C sources (``c/``, with DAQP's vendored) once per set
of sizes and caches the library; :mod:`admc.codegen.binding` calls it through ctypes. This
layer knows arrays only: the controllers hand their data over (``DMC(engine="c")``,
``simulate(..., engine="c")``, :func:`admc.codegen.export.export`). docs/codegen.md.
"""
