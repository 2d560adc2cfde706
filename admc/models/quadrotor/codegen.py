"""CasADi functions compiled to C once and cached on disk: :func:`compiled`.

CasADi generates C for an ``SX`` function (``casadi.CodeGenerator``); the system C compiler
builds a shared library from it, which ``casadi.external`` loads. Calling the library
through ``Function.buffer()`` costs a fraction of a microsecond, against about a
microsecond for CasADi's own virtual machine on the quadrotor's RK4 step and tens of
microseconds for an ordinary ``f(x)`` call (docs/performance.md, "The plant and the loop").

The library is cached in a user cache folder (``$ADMC_CACHE_DIR``, else
``$XDG_CACHE_HOME/admc``, else ``~/.cache/admc``) under a name that hashes the generated
source, the CasADi version, the compiler and its flags, so a change of any of them builds a
new one and the old is never loaded by mistake. Nothing here raises: without a compiler, with
an unwritable cache or a failed build, :func:`compiled` answers ``None`` and the caller keeps
the CasADi function (``ADMC_CODEGEN=0`` asks for that on purpose).
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca

from ...codegen.build import cache_dir, compiler, enabled  # one cache, one compiler lookup

#: Flags of every build. ``-ffp-contract=off`` keeps ``a*b + c`` two roundings (no fused
#: multiply-add) so that the library computes what CasADi's virtual machine computes.
CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")
#: The name of the generated C file; CasADi derives its internal symbol prefix from it.
_SOURCE_NAME = "admc_codegen.c"


def source(f: Any) -> str:
    """The C source CasADi generates for ``f`` (an ``SX`` ``casadi.Function``)."""
    gen = ca.CodeGenerator(_SOURCE_NAME, {"with_header": False})
    gen.add(f)
    return str(gen.dump())


def library_key(src: str, cc: str) -> str:
    """Hash naming the library of ``src`` built by ``cc``: source, CasADi, compiler, flags."""
    h = hashlib.sha256()
    for part in (
        src,
        str(getattr(ca, "__version__", "")),
        cc,
        " ".join(CFLAGS),
        platform.machine(),
    ):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def compiled(f: Any) -> Any | None:
    """``f`` as a compiled ``casadi.external`` function, or ``None`` if that cannot be had.

    Builds the library on the first call for this source (about half a second) and loads it
    from the cache afterwards; the answer is also kept for the process. Never raises.
    """
    if not enabled():
        return None
    cc = compiler()
    if cc is None:
        return None
    try:
        return _compiled(f.name(), source(f), cc, cache_dir())
    except Exception:  # codegen is an optimisation: any failure keeps the CasADi function
        return None


@lru_cache(maxsize=32)
def _compiled(name: str, src: str, cc: str, folder: Path) -> Any:
    lib = folder / f"{name}-{library_key(src, cc)}{_suffix()}"
    if not lib.exists():
        folder.mkdir(parents=True, exist_ok=True)
        # build beside the target and rename: a concurrent process sees no half-written file
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            c_file = Path(tmp) / _SOURCE_NAME
            c_file.write_text(src)
            out = Path(tmp) / lib.name
            subprocess.run(
                [cc, *CFLAGS, str(c_file), "-o", str(out), "-lm"],
                check=True,
                capture_output=True,
                timeout=120,
            )
            os.replace(out, lib)
    fn: Any = ca.external(name, str(lib))
    fn.admc_library = lib  # the file, for a caller calling the C directly (admc.sim.c_run)
    return fn


def library_of(fn: Any) -> Path | None:
    """The shared library a function of :func:`compiled` was loaded from (else ``None``)."""
    lib = getattr(fn, "admc_library", None)
    return lib if isinstance(lib, Path) else None


def _suffix() -> str:
    system = platform.system()
    return ".dylib" if system == "Darwin" else ".dll" if system == "Windows" else ".so"
