"""The bench on a Dask distributed cluster: the same runs as the local process pool, elsewhere.

``smsrs-plan bench --scheduler ADDRESS`` sends every (case, algorithm, seed) run, the very
task tuple the local pool gets, to the Dask scheduler at ``ADDRESS`` (``tcp://host:8786``, or
the path of a scheduler file written by ``dask scheduler --scheduler-file``) and collects the
rows as they finish. A run's result depends on its task alone (every random choice comes from
its seed), so a cluster gives the rows a local run gives, bar the wall times. Each worker needs
this package installed (same version, e.g. ``pip install 'smsrs-plan[cluster]'``); the bundled
cases and chains travel by name, so a case given as a file path must be readable there too.

Dask distributed rather than Ray: the bench is a flat map of independent tasks with small
arguments and results, which is what ``Client.map`` / ``as_completed`` do, and ``distributed``
is pure Python (the ``cluster`` extra). Why: docs/design.md §7.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from ..model.files import InputError, printable, read_bytes

__all__ = [
    "map_on_cluster",
    "scheduler_address",
    "CONNECT_TIMEOUT_S",
    "WORKERS_TIMEOUT_S",
    "CLOSE_TIMEOUT_S",
]

CONNECT_TIMEOUT_S = 10  # seconds to reach the scheduler and hear it answer, or it is bad input
WORKERS_TIMEOUT_S = 30  # seconds for a first worker to be there (a scheduler without any)
CLOSE_TIMEOUT_S = 2  # seconds to close the client after an interrupt
SCHEMES = ("tcp",)  # what the bench connects over (tls:// needs certificates it does not take)


def _bad(address: str, problem: str) -> InputError:
    return InputError("--scheduler", printable(address)[:200], problem)


def scheduler_address(text: str) -> str:
    """The scheduler address ``--scheduler`` means: ``tcp://host:port`` (or ``host:port``), or the
    ``address`` field of a scheduler file (JSON, written by ``dask scheduler --scheduler-file``).
    InputError naming --scheduler for anything else: another scheme (``tls://``, ``ucx://``,
    ``inproc://``), no port, a file that is not a scheduler file (``{}``, ``[1, 2]``, empty)."""
    if not isinstance(text, str) or not text:
        raise _bad(str(text), "is empty: give tcp://host:port or a scheduler file")
    address = text
    if os.path.isfile(text):
        raw = read_bytes(Path(text), "scheduler")
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            raise _bad(text, "is a file but not a Dask scheduler file (JSON)") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("address"), str):
            raise _bad(text, 'is not a Dask scheduler file: it has no "address" string')
        address = doc["address"]
    scheme, sep, location = address.partition("://")
    if not sep:
        scheme, location = "tcp", address
    if scheme not in SCHEMES:
        raise _bad(
            text,
            f"{scheme}:// is not supported: the bench connects over {', '.join(SCHEMES)}:// "
            "(tcp://host:port, or a scheduler file)",
        )
    host, colon, port = location.rpartition(":")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise _bad(text, "must be tcp://host:port with a port 1 .. 65535")
    return f"{scheme}://{location}"


async def _identity(address: str) -> dict:
    """The scheduler's answer to ``identity`` (a Dask comm handshake, then one request)."""
    from distributed.comm import connect

    comm = await connect(address, timeout=CONNECT_TIMEOUT_S)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _probe(address: str) -> None:
    """Fail (InputError) unless a Dask scheduler answers at ``address`` within
    CONNECT_TIMEOUT_S: every wait on the network is under that one deadline, in a private event
    loop (distributed waits for the handshake's answer without a timeout)."""
    try:
        reply = asyncio.run(asyncio.wait_for(_identity(address), CONNECT_TIMEOUT_S))
    except TimeoutError:
        raise _bad(
            address, f"cannot connect: no Dask scheduler answered there in {CONNECT_TIMEOUT_S} s"
        ) from None
    except Exception as err:  # refused, reset, garbage instead of the protocol, ...
        raise _bad(
            address,
            f"cannot connect to a Dask scheduler there "
            f"({type(err).__name__}: {' '.join(str(err).split())[:200]})",
        ) from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise _bad(address, "what answers there is not a Dask scheduler")


def _client(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise InputError(
            "--scheduler",
            address,
            "needs the 'distributed' package: pip install 'smsrs-plan[cluster]'",
        ) from None
    address = scheduler_address(address)
    _probe(address)
    box: dict = {}

    def connect() -> None:
        try:
            box["client"] = Client(address, timeout=CONNECT_TIMEOUT_S)
        except Exception as err:
            box["error"] = err

    # the client connects in a thread of its own so that its wait, too, has a deadline
    thread = threading.Thread(target=connect, name="dask-connect", daemon=True)
    thread.start()
    thread.join(2 * CONNECT_TIMEOUT_S)
    if "client" not in box:
        err = box.get("error")
        why = f"{type(err).__name__}: {' '.join(str(err).split())[:200]}" if err else "no answer"
        raise _bad(address, f"cannot connect to the Dask scheduler there ({why})")
    client = box["client"]
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
    except Exception:
        client.close()
        raise _bad(
            address,
            f"the Dask scheduler there has no worker (none joined in {WORKERS_TIMEOUT_S} s)",
        ) from None
    return client


def map_on_cluster(
    function: Callable, tasks: Iterable[tuple], address: str, each: Callable[[Any], None]
) -> None:
    """``function(task)`` for every task on the cluster at ``address``; ``each(result)`` as each
    finishes (finishing order).

    Each task is its own Dask task (``pure=False``: two equal tasks both run); an exception in a
    run is raised here, as the local pool does. When ``each`` raises (the bench's interrupt) or
    a run fails, the tasks not finished are cancelled (a task already running in a worker's
    thread runs to its end there: Dask cannot stop it) and the client is closed within
    ``CLOSE_TIMEOUT_S``, not waited for."""
    from distributed import as_completed

    tasks = list(tasks)
    client = _client(address)
    futures: list = []
    try:
        futures = client.map(function, tasks, pure=False)
        for future in as_completed(futures):
            each(future.result())
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(futures, force=True)
        raise
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=CLOSE_TIMEOUT_S)
