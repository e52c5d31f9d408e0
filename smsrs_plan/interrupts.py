"""One interrupt policy: Ctrl-C (SIGINT) means exit 130 and nothing written, whatever was running.

Python turns SIGINT into ``KeyboardInterrupt`` in the main thread, but a library can swallow it:
CasADi checks for signals inside IPOPT's callbacks and turns the exception into IPOPT's
``User_Requested_Stop`` (the solve returns a worse answer and the program goes on); an exception
raised in a Python callback that C++ calls (OMPL's validity checker) comes back as another
exception or not at all; an interrupt during an import can surface as an ImportError. So the
command line's handler (:func:`handling`) *records* the interrupt before raising, and the record
is what counts:

- :func:`check` raises ``KeyboardInterrupt`` when an interrupt is pending. It is called where
  results leave the process -- before an output file or folder is put in place
  (``writing.write_atomic``, ``write_folder``) and before the command line prints a
  result -- and where a stage ends (``progress``), so a swallowed interrupt is never followed by
  an output, and a long run stops at its next stage;
- :func:`pending` tells the command line that an exception raised while an interrupt is pending
  (an internal error, an ImportError, an IPOPT stop) is the interrupt: exit 130, not 70 or 1.

The Python API does not install the handler: a program using it keeps Python's own SIGINT
behaviour, and :func:`pending` stays False (so :func:`check` never raises there).
SIGTERM is left alone: the default action ends the process at once, and the atomic writes
(``writing``) leave no partial output.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["early", "handling", "pending", "check", "settle", "deferred", "ignore_from_now"]

_state = {"pending": False, "active": False, "early": False}


def _on_sigint(signum: int, frame: object) -> None:
    _state["pending"] = True
    raise KeyboardInterrupt


def pending() -> bool:
    """Whether a SIGINT arrived since :func:`handling` began (False outside it)."""
    return _state["pending"]


def check() -> None:
    """``KeyboardInterrupt`` if an interrupt is pending (it may have been swallowed since)."""
    if _state["pending"]:
        raise KeyboardInterrupt


def _record_only(signum: int, frame: object) -> None:
    _state["pending"] = True


def settle() -> None:
    """From now on (within :func:`handling`) a SIGINT is recorded but raises nothing: the run
    has ended and its outcome is being reported, which must not be cut short."""
    if _state["active"] and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _record_only)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Within the block a SIGINT is recorded but raises nothing, so the block runs to its end
    (the few renames that put a set of outputs in place: all of them or, before it, none);
    afterwards the handler is as it was, and :func:`check` sees the interrupt."""
    if not _state["active"] or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _record_only)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def ignore_from_now() -> None:
    """Ignore SIGINT from now on: the process's exit code is decided and its exit (the
    interpreter's shutdown) must not turn into a death by signal. Main thread only."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def early() -> None:
    """Called first thing by the program's entry points (``smsrs-plan``, ``python -m
    smsrs_plan[.cli]``), before the command line's own imports: from here a SIGINT is recorded
    (not raised: the imports must not end in a traceback), and :func:`handling` then turns it
    into KeyboardInterrupt at once. Before this, only the interpreter's start-up (~50 ms) is
    Python's own. Leaves an ignored SIGINT ignored."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        return
    _state["early"] = True
    signal.signal(signal.SIGINT, _record_only)


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Within the block, SIGINT is recorded (:func:`pending`) and raised as KeyboardInterrupt;
    afterwards the previous handler is back and nothing is pending. Only in the main thread
    (where Python delivers signals), and not when SIGINT is ignored (the process was started
    so: it stays so, as Python leaves it); elsewhere the block runs unchanged."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # started with SIGINT ignored (a
        # background job of a script, nohup-like): Ctrl-C is not meant for it, as Python holds
    ):
        yield
        return
    previous = signal.signal(signal.SIGINT, _on_sigint)
    if _state["early"]:  # the program's start: its handler was :func:`early`'s
        previous = signal.default_int_handler
    _state.update(pending=_state["early"] and _state["pending"], active=True, early=False)
    try:
        check()  # an interrupt during the start-up's imports
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _state.update(pending=False, active=False)
