"""One BLAS thread while a computation that must repeat bit for bit runs: :func:`one_blas_thread`.

OpenBLAS blocks its factorisations (Cholesky, LU) by its thread count, so one matrix factorised
with one thread and with two differs in the last bits (measured: scipy's Cholesky of the
attitude path's 192 x 192 step matrix, 8e-14), and with several threads on small matrices the
threads only contend (on a loaded two-core machine the first keep plan of a process spent 21 s
in 36 such factorisations instead of a fraction of a second). threadpoolctl limits the BLAS
libraries that are loaded when it is called, not one loaded afterwards, so the libraries a
computation uses are imported before the limit (``load``): scipy's OpenBLAS is loaded by the
first ``import scipy.linalg``, and a first plan that imported it inside the limit ran with two
threads where the next ran with one (issue 25: the first plan of a process differed from the
next by 2.7e-9 rad).

The limit is the process's (OpenBLAS with its own threads has one count per library), so it is
counted: it is set when the first computation enters and restored when the last one leaves,
whichever thread they run in, and meanwhile every BLAS call of the process runs on one thread.
threadpoolctl (3.8) lets only one thread set OpenBLAS's count and silently ignores the others
(a limit entered by a worker thread after the main thread had set one did nothing: the worker's
plan ran on two threads and differed from the main thread's by 5e-14); here the count is
changed only under this module's lock, by the thread that enters first or leaves last, which
takes that control each time (``OpenBLASController.clear_controlling_thread``).
"""

from __future__ import annotations

import contextlib
import importlib
import threading
from collections.abc import Iterator
from typing import Any

import threadpoolctl
from threadpoolctl import threadpool_info, threadpool_limits

__all__ = ["one_blas_thread"]

_lock = threading.Lock()
_limits: list[Any] = []  # the threadpool_limits set since the count was last zero, in order
_depth = [0]


def _free_control() -> None:
    """No thread keeps threadpoolctl's control of OpenBLAS (it has none before 3.8)."""
    controller = getattr(threadpoolctl, "OpenBLASController", None)
    clear = getattr(controller, "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)


@contextlib.contextmanager
def one_blas_thread(*, load: tuple[str, ...] = ()) -> Iterator[None]:
    """Run the block with every loaded BLAS library on one thread, after importing the modules
    ``load`` names (so that the libraries they load are limited too)."""
    for name in load:
        importlib.import_module(name)
    with _lock:
        # a library on more threads (all at the first entry, one loaded since): limited now
        if any(lib["num_threads"] != 1 for lib in threadpool_info() if lib["user_api"] == "blas"):
            _free_control()
            _limits.append(threadpool_limits(1, user_api="blas"))
            _free_control()
        _depth[0] += 1
    try:
        yield
    finally:
        with _lock:
            _depth[0] -= 1
            if _depth[0] == 0:  # the last one out: every library back to its own count
                while _limits:
                    _free_control()
                    _limits.pop().restore_original_limits()
                _free_control()
