"""CasADi functions as compiled C: code generation, the system C compiler, an on-disk cache.

``compile_function(f)`` generates C for ``f`` (``casadi.CodeGenerator``), compiles it once with
the system compiler (``$CC``, default ``gcc``, flags :data:`CFLAGS`) into a shared library kept
in :func:`cache_dir`, and loads it with ``casadi.external``. The cache entry is named by a hash
of the generated source, the flags and the CasADi version, so the same model compiles once per
machine and a second run loads it without compiling. Entries are written atomically.

Without a working compiler it returns ``None`` and warns once; callers then keep the CasADi
virtual machine, which gives the same values.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from .files import write_atomic

__all__ = ["CACHE_ENV", "CFLAGS", "cache_dir", "compile_function", "compilations"]

CACHE_ENV = "SMSRS_PLAN_CACHE"  # overrides the cache folder
CFLAGS = ("-O3", "-fPIC", "-shared")
_state = {"compilations": 0, "warned": False}


def cache_dir() -> Path:
    """``$SMSRS_PLAN_CACHE``, else ``$XDG_CACHE_HOME/smsrs-plan``, else ``~/.cache/smsrs-plan``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "smsrs-plan"


def compilations() -> int:
    """How many times this process has run the C compiler (cache misses)."""
    return _state["compilations"]


def _fall_back(reason: str) -> None:
    if not _state["warned"]:
        _state["warned"] = True
        warnings.warn(f"compiled fitness unavailable ({reason}); using the CasADi virtual "
                      "machine (same values, slower)", stacklevel=3)


def compile_function(fun: ca.Function) -> ca.Function | None:
    """``fun`` as compiled C loaded with ``casadi.external``, or ``None`` without a compiler."""
    name = fun.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(fun)
    source = gen.dump()
    key = hashlib.sha256("\n".join([source, " ".join(CFLAGS), ca.__version__,
                                    platform.machine()]).encode()).hexdigest()[:20]
    library = cache_dir() / f"{name}-{key}.so"
    if not library.exists():
        compiler = shlex.split(os.environ.get("CC") or "gcc")
        if not compiler or shutil.which(compiler[0]) is None:
            _fall_back(f"no C compiler {' '.join(compiler) or '(empty $CC)'!r} found")
            return None
        with tempfile.TemporaryDirectory(prefix="smsrs-plan-cc-") as tmp:
            c_file, so_file = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
            c_file.write_text(source, encoding="utf-8")
            run = subprocess.run([*compiler, *CFLAGS, "-o", str(so_file), str(c_file), "-lm"],
                                 capture_output=True, text=True)
            _state["compilations"] += 1
            if run.returncode != 0:
                last = (run.stderr.strip().splitlines() or ["no message"])[-1]
                _fall_back(f"{compiler[0]} failed: {last}")
                return None
            write_atomic(library, so_file.read_bytes())
    return ca.external(name, str(library))
