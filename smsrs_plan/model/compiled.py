"""CasADi functions as compiled C: code generation, the system C compiler, an on-disk cache.

``compile_function(f)`` generates C for ``f`` (``casadi.CodeGenerator``), compiles it once with
the system compiler (``$CC``, default ``gcc``, flags :data:`CFLAGS`) into a shared library kept
in :func:`cache_dir`, and loads it with ``casadi.external``. The cache entry is named by a hash
of the generated source, the flags and the CasADi version, so the same model compiles once per
machine and a second run loads it without compiling.

**An entry is trusted only once verified.** Beside each library a check file
(``<library>.sha256``: its size and SHA-256) is written with it; a library is loaded only after
its size and checksum match (before ``dlopen``: mapping a truncated library can kill the process
with SIGBUS), and used only when a probe call gives the virtual machine's outputs at a fixed
point bit for bit. A library that fails (truncated, empty, garbage, another architecture's,
another function's, no check file) is removed and, by ``compile_function``, rebuilt once. The
compiler runs in a build folder of the cache (``.build-<pid>-<random>``, also gcc's own
``$TMPDIR``), from which the library and its check file are renamed into place; the build
folders of killed processes (their pid gone) are removed by the next process that uses the
cache.

Without a working compiler, or with a cache that cannot be written (its path a file, ``HOME``
a file, a read-only or full file system), it returns ``None`` and warns once; callers then keep
the CasADi virtual machine, which gives the same values.

:class:`WhenCached` never runs the compiler: it is the compiled C of a function as soon as its
library is in the cache (put there by a ``compiled=True`` run), the virtual machine until then.
The generated C does the VM's operations in the VM's order and gcc ``-O3`` (no ``-ffast-math``)
keeps them, so both give the same values bit for bit (tests/model/test_compiled.py): which one
ran does not change a result. It finds the library without generating the C (what the
library's name hashes; why: docs/design.md §5b): ``compile_function(f, index=True)`` also
writes an index entry named by a hash of ``f``'s outputs at a fixed point (the VM's values)
that names the library; a library found that way is verified as above (a bad one removed, an
entry naming another function's library removed).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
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
    "BUILD_PREFIX",
    "CACHE_ENV",
    "CFLAGS",
    "CHECK_SUFFIX",
    "cache_dir",
    "compile_function",
    "compilations",
    "index_name",
    "WhenCached",
]

CACHE_ENV = "SMSRS_PLAN_CACHE"  # overrides the cache folder
CHECK_SUFFIX = ".sha256"  # beside each library: "<size> <sha256>"
BUILD_PREFIX = ".build-"  # the compiler's folders in the cache: .build-<pid>-<random>
CFLAGS = ("-O3", "-fPIC", "-shared")
# the cache keys carry the CasADi version; casadi/__init__.pyi omits the __version__ that
# casadi/__init__.py sets
_CASADI_VERSION: str = ca.__version__  # type: ignore[attr-defined]
_state = {"compilations": 0, "warned": False}
_swept: set[str] = set()  # cache folders whose stale build folders this process removed
log = logging.getLogger("smsrs_plan")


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


def _check_file(library: Path) -> Path:
    return library.with_name(library.name + CHECK_SUFFIX)


def _check_text(data: bytes) -> str:
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}\n"


def _intact(library: Path) -> bool:
    """Whether ``library``'s size and SHA-256 are those of its check file (read, never mapped)."""
    try:
        size_text, digest = _check_file(library).read_text(encoding="ascii").split()
        size = int(size_text)
        with open(library, "rb") as fh:
            if os.fstat(fh.fileno()).st_size != size:
                return False
            data = fh.read(size + 1)
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return len(data) == size and hashlib.sha256(data).hexdigest() == digest


def _load(fun: ca.Function, library: Path, values: bytes | None = None) -> ca.Function | None:
    """``library`` loaded as ``fun``'s compiled C if it verifies (size and checksum first, then
    the probe call against ``values``, the VM's outputs at the probe point), else None."""
    if not _intact(library):
        return None
    points = _probe_points(fun)
    try:
        loaded = ca.external(fun.name(), str(library))
        same = _probe_values(loaded, points) == (values or _probe_values(fun, points))
    except (OSError, RuntimeError):
        interrupts.check()  # CasADi turns a SIGINT in its call into a RuntimeError
        return None
    return loaded if same else None


def _remove(*paths: Path) -> None:
    """Remove cache files that failed verification (a read-only cache keeps them)."""
    for path in paths:
        with contextlib.suppress(OSError):
            path.unlink()
            log.debug("compile cache: removed %s (it failed verification)", path)


def _sweep(cache: Path) -> None:
    """Remove the build folders that killed processes left in ``cache`` (once per process)."""
    if str(cache) in _swept:
        return
    _swept.add(str(cache))
    try:
        entries = list(os.scandir(cache))
    except OSError:
        return
    for entry in entries:
        if entry.name.startswith(BUILD_PREFIX) and entry.is_dir(follow_symlinks=False):
            pid = entry.name[len(BUILD_PREFIX) :].split("-", 1)[0]
            if pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(entry.path, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _compiler() -> list[str] | None:
    compiler = shlex.split(os.environ.get("CC") or "gcc")
    if not compiler or shutil.which(compiler[0]) is None:
        _fall_back(f"no C compiler {' '.join(compiler) or '(empty $CC)'!r} found")
        return None
    return compiler


def _build(name: str, source: str, library: Path) -> bool:
    """Compile ``source`` into ``library`` with its check file, through a build folder of the
    cache; False (warned once) when the compiler or the cache fails."""
    compiler = _compiler()
    if compiler is None:
        return False
    cache = library.parent
    try:
        cache.mkdir(parents=True, exist_ok=True)
        _sweep(cache)
        build = Path(tempfile.mkdtemp(prefix=f"{BUILD_PREFIX}{os.getpid()}-", dir=cache))
    except OSError as err:
        _fall_back(f"the compile cache {cache} cannot be written ({err.strerror or err})")
        return False
    try:
        c_file, so_file = build / f"{name}.c", build / library.name
        c_file.write_text(source, encoding="utf-8")
        # names relative to the build folder: the library's bytes do not depend on where it
        # was built (processes that build it at once write the same file and check)
        run = subprocess.run(
            [*compiler, *CFLAGS, "-o", so_file.name, c_file.name, "-lm"],
            capture_output=True,
            text=True,
            cwd=build,
            env=dict(os.environ, TMPDIR=str(build)),  # gcc's temporaries go with the folder
        )
        _state["compilations"] += 1
        if run.returncode != 0:
            interrupts.check()  # Ctrl-C reached the compiler too: not a failure to fall back on
            last = (run.stderr.strip().splitlines() or ["no message"])[-1]
            _fall_back(f"{compiler[0]} failed: {last}")
            return False
        check = build / (library.name + CHECK_SUFFIX)
        check.write_text(_check_text(so_file.read_bytes()), encoding="ascii")
        interrupts.check()  # after Ctrl-C nothing is put in place
        os.replace(check, _check_file(library))  # first: a library in place has its check
        os.replace(so_file, library)
    except OSError as err:
        _fall_back(f"the compile cache {cache} cannot be written ({err.strerror or err})")
        return False
    finally:
        shutil.rmtree(build, ignore_errors=True)
    return True


def _write_index(fun: ca.Function, library: Path) -> None:
    """The index entry naming ``library`` (rewritten if it names another)."""
    entry = library.parent / index_name(fun)[0]
    try:
        if entry.read_text(encoding="utf-8").strip() == library.name:
            return
    except (OSError, UnicodeDecodeError):
        pass
    try:
        write_atomic(entry, library.name.encode())
    except OSError as err:
        _fall_back(f"the compile cache {library.parent} cannot be written ({err.strerror or err})")


def compile_function(fun: ca.Function, *, index: bool = False) -> ca.Function | None:
    """``fun`` as compiled C loaded with ``casadi.external`` (a cached library that verifies, or
    one built now), or ``None`` without a compiler or a cache that can be written.

    ``index``: also write the index entry :class:`WhenCached` finds the library by."""
    try:
        source, library = _source_and_library(fun)
    except RuntimeError as err:  # no home folder for the default cache
        _fall_back(f"no compile cache ({err})")
        return None
    _sweep(library.parent)
    loaded = _load(fun, library)
    if loaded is None:
        if os.path.lexists(library):  # damaged, unverifiable or another function's
            _remove(library, _check_file(library))
        if not _build(fun.name(), source, library):
            return None
        loaded = _load(fun, library)
        if loaded is None:
            _fall_back(f"the library compiled for {fun.name()} does not verify")
            return None
    if index:
        _write_index(fun, library)
    return loaded


class WhenCached:
    """``fun`` as compiled C once its library is in the cache (with its index entry, written by
    ``compile_function(fun, index=True)``), the virtual machine until then; never runs the
    compiler. :meth:`compiled` looks again (one ``stat``) while it is not there, so a library
    another process compiles is used from then on; a library that does not verify (see the
    module docstring) is not used: a damaged one is removed with its entry, an entry naming
    another function's library is removed."""

    def __init__(self, fun: ca.Function):
        self.vm = fun
        self.index, self._values = index_name(fun)  # in whatever cache_dir() is when looked for
        self._loaded: ca.Function | None = None
        self._rejected = False

    def compiled(self) -> ca.Function | None:
        """The compiled function if its library is cached and verifies, else None."""
        if self._loaded is None and not self._rejected:
            try:
                cache = cache_dir()
                entry = cache / self.index
                found = entry.is_file()
            except (OSError, RuntimeError):
                return None
            if found:
                _sweep(cache)
                self._loaded = self._verified(entry)
                self._rejected = self._loaded is None
        return self._loaded

    def _verified(self, entry: Path) -> ca.Function | None:
        try:
            name = entry.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError):
            name = ""
        if not name or "/" in name or name.startswith("."):
            _remove(entry)  # not an index entry of this cache
            return None
        library = entry.parent / name
        loaded = _load(self.vm, library, self._values)
        if loaded is None and os.path.lexists(library):  # (missing: it may be being rebuilt)
            if _intact(library):  # a sound library of another function: the entry is wrong
                _remove(entry)
            else:
                _remove(entry, library, _check_file(library))
        return loaded

    def function(self) -> ca.Function:
        """The compiled function if cached, else the virtual machine's."""
        return self.compiled() or self.vm
