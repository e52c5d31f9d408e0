"""CasADi functions as compiled C: code generation, the system C compiler, an on-disk cache.

``compile_function(f)`` generates C for ``f`` (``casadi.CodeGenerator``), compiles it once with
the system compiler (``$CC``, default ``gcc``, flags :data:`CFLAGS`) into a shared library kept
in :func:`cache_dir`, and loads it with ``casadi.external``. The cache entry is named by a hash
of the generated source, the flags and the CasADi version, so the same model compiles once per
machine and a second run loads it without compiling. Entries are written atomically.

Without a working compiler it returns ``None`` and warns once; callers then keep the CasADi
virtual machine, which gives the same values.

:class:`WhenCached` never runs the compiler: it is the compiled C of a function as soon as its
library is in the cache (put there by a ``compiled=True`` run), the virtual machine until then.
The generated C does the VM's operations in the VM's order and gcc ``-O3`` (no ``-ffast-math``)
keeps them, so both give the same values bit for bit (tests/model/test_compiled.py): which one
ran does not change a result. It finds the library without generating the C (what the
library's name hashes; why: docs/design.md §5b): ``compile_function(f, index=True)`` also
writes an index entry named by a hash of ``f``'s outputs at a fixed point (the VM's values)
that names the library; a library found that way is used only if it gives those same outputs
bit for bit.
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
import numpy as np

from .. import interrupts
from ..writing import write_atomic

__all__ = [
    "CACHE_ENV",
    "CFLAGS",
    "cache_dir",
    "compile_function",
    "compilations",
    "index_name",
    "WhenCached",
]

CACHE_ENV = "SMSRS_PLAN_CACHE"  # overrides the cache folder
CFLAGS = ("-O3", "-fPIC", "-shared")
# the cache keys carry the CasADi version; casadi/__init__.pyi omits the __version__ that
# casadi/__init__.py sets
_CASADI_VERSION: str = ca.__version__  # type: ignore[attr-defined]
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
        warnings.warn(
            f"compiled fitness unavailable ({reason}); using the CasADi virtual "
            "machine (same values, slower)",
            stacklevel=3,
        )


def _source_and_library(fun: ca.Function) -> tuple[str, Path]:
    gen = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": False})
    gen.add(fun)
    source = gen.dump()
    key = hashlib.sha256(
        "\n".join([source, " ".join(CFLAGS), _CASADI_VERSION, platform.machine()]).encode()
    ).hexdigest()[:20]
    return source, cache_dir() / f"{fun.name()}-{key}.so"


def _probe_points(fun: ca.Function) -> list[list[ca.DM]]:
    """One fixed pseudo-random point (a list of one) in ``fun``'s (dense) inputs."""
    rng = np.random.default_rng(20261213)
    return [
        [
            ca.DM(fun.sparsity_in(i), rng.uniform(-1.0, 1.0, fun.nnz_in(i)))
            for i in range(fun.n_in())
        ]
    ]


def _probe_values(fun: ca.Function, points: list[list[ca.DM]]) -> bytes:
    return b"".join(
        np.array(out.nonzeros(), dtype=float).tobytes() for args in points for out in fun.call(args)
    )


def index_name(fun: ca.Function) -> tuple[str, bytes]:
    """(the index entry's file name, the probe values it hashes) of ``fun``: its name, sizes,
    instruction count, the flags, CasADi's version, the machine and its outputs at the probe
    points (no code generation)."""
    values = _probe_values(fun, _probe_points(fun))
    sizes = [fun.nnz_in(i) for i in range(fun.n_in())] + [
        fun.nnz_out(i) for i in range(fun.n_out())
    ]
    key = hashlib.sha256(
        b"\n".join(
            [
                fun.name().encode(),
                repr(sizes).encode(),
                str(fun.n_instructions()).encode(),
                " ".join(CFLAGS).encode(),
                _CASADI_VERSION.encode(),
                platform.machine().encode(),
                values,
            ]
        )
    ).hexdigest()[:20]
    return f"{fun.name()}-index-{key}.txt", values


def compile_function(fun: ca.Function, *, index: bool = False) -> ca.Function | None:
    """``fun`` as compiled C loaded with ``casadi.external``, or ``None`` without a compiler.

    ``index``: also write the index entry :class:`WhenCached` finds the library by."""
    name = fun.name()
    source, library = _source_and_library(fun)
    if not library.exists():
        compiler = shlex.split(os.environ.get("CC") or "gcc")
        if not compiler or shutil.which(compiler[0]) is None:
            _fall_back(f"no C compiler {' '.join(compiler) or '(empty $CC)'!r} found")
            return None
        with tempfile.TemporaryDirectory(prefix="smsrs-plan-cc-") as tmp:
            c_file, so_file = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
            c_file.write_text(source, encoding="utf-8")
            run = subprocess.run(
                [*compiler, *CFLAGS, "-o", str(so_file), str(c_file), "-lm"],
                capture_output=True,
                text=True,
            )
            _state["compilations"] += 1
            if run.returncode != 0:
                interrupts.check()  # Ctrl-C reached the compiler too: not a failure to fall back on
                last = (run.stderr.strip().splitlines() or ["no message"])[-1]
                _fall_back(f"{compiler[0]} failed: {last}")
                return None
            write_atomic(library, so_file.read_bytes())
    if index:
        entry = cache_dir() / index_name(fun)[0]
        if not entry.exists():
            write_atomic(entry, library.name.encode())
    return ca.external(name, str(library))


class WhenCached:
    """``fun`` as compiled C once its library is in the cache (with its index entry, written by
    ``compile_function(fun, index=True)``), the virtual machine until then; never runs the
    compiler. :meth:`compiled` looks again (one ``stat``) while it is not there, so a library
    another process compiles is used from then on; a library whose outputs at the probe points
    differ from the VM's is not used."""

    def __init__(self, fun: ca.Function):
        self.vm = fun
        self.index, self._values = index_name(fun)  # in whatever cache_dir() is when looked for
        self._loaded: ca.Function | None = None
        self._rejected = False

    def compiled(self) -> ca.Function | None:
        """The compiled function if its library is cached, else None."""
        if self._loaded is None and not self._rejected:
            entry = cache_dir() / self.index
            if entry.exists():
                try:
                    library = cache_dir() / entry.read_text(encoding="utf-8").strip()
                    fun = ca.external(self.vm.name(), str(library))
                    same = _probe_values(fun, _probe_points(self.vm)) == self._values
                except (OSError, RuntimeError, UnicodeDecodeError):
                    interrupts.check()  # CasADi turns a SIGINT in its call into a RuntimeError
                    same = False  # unreadable entry or library: keep the virtual machine
                if same:
                    self._loaded = fun
                else:
                    self._rejected = True
        return self._loaded

    def function(self) -> ca.Function:
        """The compiled function if cached, else the virtual machine's."""
        return self.compiled() or self.vm
