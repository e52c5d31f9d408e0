"""One memory policy: memory that runs out ends a command at once, exit 70 and one line.

Under an address-space limit (``ulimit -v``, ``RLIMIT_AS``) or on a machine out of memory an
allocation can fail anywhere: Python raises ``MemoryError``, the dynamic loader cannot map a
library (an ``ImportError``), a thread cannot start, CasADi's C++ throws ``std::bad_alloc`` (a
``RuntimeError``), IPOPT returns ``Insufficient_Memory``. :func:`out_of_memory` says which
exceptions are that, for the command line's one line.

The BLAS libraries did not fail so. The OpenBLAS that CasADi bundles (0.3.24, called by IPOPT's
linear solver MUMPS) retries a failed allocation of its work buffer (128 MiB) for ever --
OpenBLAS issue 5289; 0.3.30 on, as numpy's and scipy's, exit the process with code 1 after ten
tries instead -- so under a 400 MiB limit ``plan current -> case1`` spun in IPOPT for minutes;
and an OpenBLAS that cannot start its threads when it is loaded raises SIGINT, which read as
Ctrl-C (exit 130 under 250 MiB). Hence:

- CasADi's OpenBLAS is loaded with one thread (:func:`load_ipopt_blas`, when ``ik.nlp``, the
  module of the one IPOPT call, is imported: before any IPOPT plugin loads it); the command
  line puts every OpenBLAS on one thread (:func:`one_blas_thread_unless_set`, before numpy
  loads) unless ``OPENBLAS_NUM_THREADS`` says otherwise. Without threads an OpenBLAS starts
  none, and none allocates a buffer of its own later, where a failure spins or exits. The
  problems here are small (tens of joints): on the loaded two-core machine CasADi's OpenBLAS
  on two threads cost a plan 2-3 times the CPU of one thread (benchmarks/blas_threads.py).
- :func:`warm_blas` allocates the one buffer of each OpenBLAS loaded (a 1 x 1 ``dgemm``; it is
  reused for every later call) after checking that the address space left holds it, else
  ``MemoryError``: the command line once a command's input is checked (numpy's, and scipy's
  for a plan that keeps or targets the base attitude), :func:`prepare_ipopt` before the first
  IPOPT solve of a process (CasADi's).

(:mod:`smsrs_plan.blas` is the other owner of a BLAS thread count, for repeatability: it limits
every loaded BLAS to one thread while the keep/target SQP runs, whatever the count at load.)
"""

from __future__ import annotations

import ctypes
import errno
import os
import resource
import threading

__all__ = [
    "BLAS_BUFFER_BYTES",
    "address_space_left",
    "load_ipopt_blas",
    "one_blas_thread_unless_set",
    "prepare_ipopt",
    "warm_blas",
    "out_of_memory",
]

# CasADi's OpenBLAS's BUFFER_SIZE (128 MiB, and the page blas_memory_alloc adds), numpy's and
# scipy's (32 MiB: what their 1 x 1 dgemm maps, measured), and what the rest of a call may take
BLAS_BUFFER_BYTES = (128 << 20) + (1 << 12)
OTHER_BUFFER_BYTES = (32 << 20) + (1 << 12)
MARGIN_BYTES = 4 << 20
_CASADI_OPENBLAS = "libcasadi-tp-openblas.so.0"
_state: dict = {"ready": False, "blas": None}  # blas: the CDLL, False where there is none
_warmed: set[str] = set()  # the OpenBLAS libraries whose buffer is allocated
_lock = threading.RLock()


def address_space_left() -> int | None:
    """Bytes this process can still map under its address-space limit (``RLIMIT_AS``), or None
    without a limit (or where ``/proc/self/status`` does not say the process's size)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return soft - int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


def _casadi_openblas() -> ctypes.CDLL | None:
    """CasADi's bundled OpenBLAS (the one MUMPS links: same file, same soname), loaded with one
    thread if it is not loaded yet, or None where CasADi has none."""
    import casadi

    path = os.path.join(os.path.dirname(casadi.__file__), _CASADI_OPENBLAS)
    if not os.path.exists(path):
        return None
    # OpenBLAS reads its thread count when it is loaded, and starts its threads then: one that
    # cannot start (no address space left for its stack) makes it raise SIGINT, which read as
    # Ctrl-C (exit 130 under a 250 MiB limit). Loaded here first, it starts none.
    before = os.environ.get("OPENBLAS_NUM_THREADS")
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    try:
        return ctypes.CDLL(path)
    except OSError:
        return None
    finally:
        if before is None:
            del os.environ["OPENBLAS_NUM_THREADS"]
        else:
            os.environ["OPENBLAS_NUM_THREADS"] = before


def load_ipopt_blas() -> None:
    """Load CasADi's OpenBLAS with one thread before any IPOPT plugin loads it (called when the
    module of the one IPOPT call, ``ik.nlp``, is imported; cheap: the plugin loads it anyway)."""
    with _lock:
        if _state["blas"] is None:
            _state["blas"] = _casadi_openblas() or False


def _loaded_openblas() -> list[str]:
    """The OpenBLAS libraries mapped in this process (numpy's, scipy's, CasADi's)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
            paths = {line.split(None, 5)[-1].strip() for line in fh if "openblas" in line}
    except OSError:
        return []
    return sorted(p for p in paths if p.startswith("/") and ".so" in p)


def _gemm(lib: ctypes.CDLL) -> tuple:
    """(dgemm, its integer type) of an OpenBLAS, whatever its symbols' prefix and suffix."""
    for name in ("dgemm_", "scipy_dgemm_64_", "scipy_dgemm_", "dgemm_64_"):
        f = getattr(lib, name, None)
        if f is not None:
            return f, ctypes.c_int64 if name.endswith("64_") else ctypes.c_int
    return None, None


def _dgemm_1x1(gemm, integer) -> None:
    one, zero, n, no = ctypes.c_double(1.0), ctypes.c_double(0.0), integer(1), b"N"
    a, b, c = ctypes.c_double(1.0), ctypes.c_double(1.0), ctypes.c_double(0.0)
    ref = ctypes.byref
    gemm(
        ctypes.c_char_p(no), ctypes.c_char_p(no), ref(n), ref(n), ref(n), ref(one),
        ref(a), ref(n), ref(b), ref(n), ref(zero), ref(c), ref(n),
    )  # fmt: skip


def warm_blas() -> None:
    """Allocate now the work buffer of each OpenBLAS loaded in this process that has none yet
    (one 1 x 1 ``dgemm``; it is reused for every later call on one thread), after checking that
    the address space left under the limit holds it: ``MemoryError`` if not. CasADi's buffer
    is 128 MiB (its failed allocation spins), numpy's and scipy's 32 MiB (measured; theirs,
    0.3.30 on, end the process with exit 1 after ten failed tries)."""
    with _lock:
        for path in _loaded_openblas():
            if path in _warmed:
                continue
            lib = ctypes.CDLL(path)
            gemm, integer = _gemm(lib)
            if gemm is None:
                _warmed.add(path)
                continue
            casadi = _CASADI_OPENBLAS in path
            if casadi:
                lib.openblas_set_num_threads(1)  # loaded by someone else before this module
            need = (BLAS_BUFFER_BYTES if casadi else OTHER_BUFFER_BYTES) + MARGIN_BYTES
            left = address_space_left()
            if left is not None and left < need:
                raise MemoryError(
                    f"out of memory: {max(left, 0) >> 20} MiB of address space left under the "
                    f"limit of {resource.getrlimit(resource.RLIMIT_AS)[0] >> 20} MiB "
                    f"(ulimit -v); {os.path.basename(path)} needs {need >> 20} MiB"
                )
            _dgemm_1x1(gemm, integer)
            _warmed.add(path)


def prepare_ipopt() -> None:
    """Before an IPOPT solve (once a process): CasADi's OpenBLAS loaded on one thread and its
    work buffer, and those of the other OpenBLAS libraries, allocated (:func:`warm_blas`)."""
    if not _state["ready"]:
        load_ipopt_blas()
        warm_blas()
        _state["ready"] = True


def one_blas_thread_unless_set() -> None:
    """For the command line, before numpy loads: every OpenBLAS of the process on one thread
    unless ``OPENBLAS_NUM_THREADS`` says otherwise (an OpenBLAS starts its threads when it is
    loaded and raises SIGINT when one cannot start; each thread allocates a buffer of its own
    when first given work)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


_MEMORY_TEXTS = (
    "std::bad_alloc",
    "cannot allocate memory",
    "failed to map segment",
    "can't start new thread",
    "out of memory",
    "insufficient_memory",
)


def out_of_memory(err: BaseException) -> bool:
    """Whether ``err`` is memory running out: a MemoryError, an OSError ENOMEM, or a library's
    way of saying so (a library that cannot be mapped, a thread that cannot start, C++'s
    ``std::bad_alloc``, IPOPT's ``Insufficient_Memory``)."""
    if isinstance(err, MemoryError):
        return True
    if isinstance(err, OSError) and err.errno == errno.ENOMEM:
        return True
    text = str(err).lower()
    return isinstance(err, (ImportError, RuntimeError, OSError)) and any(
        t in text for t in _MEMORY_TEXTS
    )
