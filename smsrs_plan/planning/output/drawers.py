"""The drawers: the processes that draw a plan's pictures from their scenes (:mod:`.scenes`).

:func:`render_files` is the one place that turns a :class:`~smsrs_plan.planning.result.PlanResult`
into the picture files of its folder; :func:`~smsrs_plan.planning.output.files.write_plan` adds
trajectory.csv and plan.json and puts the whole folder in place.

The drawing (:mod:`.figures`, :mod:`.film`) needs only numpy, matplotlib and Pillow, no
solver, so it can run in helper processes, the *drawers*: started early (:func:`start_drawers`,
which the command line calls before it plans), one process imports matplotlib while this one
plans and forks the second, each prepares the figure layouts it will fill, and the figures and
the film are then drawn at the same time on separate cores (jobs and answers: pickled messages
on pipes). Without drawers (the API's default, one core, or ``SMSRS_PLAN_DRAWERS=0``) the same
functions draw in this process; the bytes are the same either way.
"""

from __future__ import annotations

import atexit
import logging
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ...model.result import Result
from ...progress import progress

if TYPE_CHECKING:  # this module is imported before the drawers start: no numpy yet
    from ..result import PlanResult

__all__ = [
    "render_files",
    "start_rendering",
    "Rendering",
    "start_drawers",
    "stop_drawers",
]

log = logging.getLogger("smsrs_plan")


# --- drawing: in this process or in the drawers ---------------------------------------------------

_KINDS = ("configuration", "trajectory", "film")  # the order of the files in plan.json


def _draw(kind: str, scene: Result, layout: Any = None) -> tuple[str, bytes]:
    """``(file name, content)`` of one picture drawn from its scene (in whichever process);
    ``layout``: a prepared figure to fill (:func:`_prepare`)."""
    if kind == "film":
        from .film import film

        return film(scene)
    from .figures import configuration_figure, png_bytes, trajectory_figure

    if kind == "trajectory":
        return "trajectory.png", png_bytes(trajectory_figure(scene, layout=layout))
    return "configuration.png", png_bytes(configuration_figure(scene, layout=layout))


def _prepare(kind: str) -> Any:
    """What a drawer can make of a picture before its scene exists: the figure's layout with the
    tick objects a draw would create (``Axis.get_major_ticks``: each costs more to make than to
    draw); None for the film."""
    if kind == "film":
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .figures import configuration_layout, trajectory_layout

    layout = trajectory_layout() if kind == "trajectory" else configuration_layout()
    for ax in layout.axes:
        for axis, n in _TICKS[kind].items():
            getattr(ax, f"{axis}axis").get_major_ticks(n)
    FigureCanvasAgg(layout)
    return layout


# ticks made ahead per axis: at least as many as current -> case1's figures draw
_TICKS = {"trajectory": {"x": 12, "y": 9}, "configuration": {"x": 10, "y": 10, "z": 10}}


def _write_message(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(struct.pack(">Q", len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def _read_exactly(fd: int, n: int) -> bytes:
    parts, left = [], n
    while left:
        part = os.read(fd, min(left, 1 << 20))
        if not part:
            raise EOFError
        parts.append(part)
        left -= len(part)
    return b"".join(parts)


def _read_message(fd: int) -> Any:
    (n,) = struct.unpack(">Q", _read_exactly(fd, 8))
    return pickle.loads(_read_exactly(fd, n))


# the folder that holds this smsrs_plan package: the drawers import the same code as this process
PACKAGE_ROOT = Path(__file__).resolve().parents[3]
_CODE = (
    "import sys; sys.path[:] = {path!r}; "
    "from smsrs_plan.planning.output.drawers import serve; serve({prepare!r}, {second!r})"
)


def serve(prepare: tuple[str, ...] = (), second: tuple | None = None) -> None:  # pragma: no cover
    """A drawer process (tested through :func:`render_files`): import the drawing modules, then
    (``second``: ``(job fd, answer fd, prepare)``) fork the second drawer, which shares those
    imports, and serve jobs on stdin/stdout (the second on its fds)."""
    reply = os.dup(1)  # the answers' pipe: nothing else may write to it
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    try:
        from . import figures, film  # noqa: F401 - matplotlib, mplot3d, Pillow

        if second is not None:
            job_fd, answer_fd, prepare_second = second
            signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # the second is never waited for
            if os.fork() == 0:
                os.close(0)
                os.close(reply)
                try:
                    _serve_jobs(job_fd, answer_fd, tuple(prepare_second))
                finally:
                    os._exit(0)
            os.close(job_fd)
            os.close(answer_fd)
        _serve_jobs(0, reply, prepare)
    except (KeyboardInterrupt, BrokenPipeError):
        return


def _serve_jobs(job_fd: int, answer_fd: int, prepare: tuple[str, ...]) -> None:
    """A drawer's loop: say ``("ready", pid)``, make the ``prepare`` layouts, then read
    ``(kind, scene)`` messages and answer each with ``("ok", name, bytes, warnings, seconds)``
    or ``("error", text)``; end at EOF. A used layout is made again while no job waits."""
    import select

    try:
        _write_message(answer_fd, ("ready", os.getpid()))
        ready: dict[str, Any] = {}
        warm = False
        while True:
            for kind in prepare:
                if ready.get(kind) is None and not select.select([job_fd], [], [], 0)[0]:
                    ready[kind] = _prepare(kind)
            if not warm and not select.select([job_fd], [], [], 0)[0]:
                from .film import warm_up

                warm_up()  # fonts, text metrics: what a first drawing would load
                warm = True
            try:
                kind, scene = _read_message(job_fd)
            except EOFError:
                return
            t0 = time.perf_counter()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    name, data = _draw(kind, scene, ready.pop(kind, None))
                    answer: tuple = (
                        "ok",
                        name,
                        data,
                        [str(w.message) for w in caught],
                        time.perf_counter() - t0,
                    )
                except Exception as err:
                    answer = ("error", f"drawing {kind}: {type(err).__name__}: {err}")
            _write_message(answer_fd, answer)
    except (KeyboardInterrupt, BrokenPipeError):
        return


class _DrawerLost(RuntimeError):
    """A drawer process is gone (killed, out of memory): its jobs are drawn in this process."""


class _Drawer:
    """One drawer: jobs are messages to ``job_fd``, answers come from ``answer_fd``; ``pid``
    once it said it is ready."""

    def __init__(self, job_fd: int, answer_fd: int, proc: subprocess.Popen | None = None):
        self.job_fd, self.answer_fd, self.proc = job_fd, answer_fd, proc
        self.pid: int | None = None
        self.lock = threading.Lock()  # one Rendering's jobs at a time (their answers in order)

    def _ready(self) -> None:
        if self.pid is None:
            hello = _read_message(self.answer_fd)
            self.pid = hello[1]

    def draw(self, kind: str, scene: Result) -> tuple[str, bytes, list[str], float]:
        try:
            _write_message(self.job_fd, (kind, scene))
            self._ready()
            answer = _read_message(self.answer_fd)
        except (OSError, EOFError, ValueError, pickle.UnpicklingError) as err:
            raise _DrawerLost(f"the drawer process ended ({type(err).__name__})") from None
        if answer[0] != "ok":
            raise RuntimeError(answer[1])
        return answer[1], answer[2], answer[3], answer[4]

    def close(self) -> None:
        """End the drawer: EOF when it waits for a job; a process still starting is stopped."""
        for fd in (self.job_fd, self.answer_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()


def _spawn(first: tuple[str, ...], second: tuple[str, ...] | None) -> list[_Drawer]:
    """Start the drawer process (and, with ``second``, the second drawer it forks)."""
    path = [str(PACKAGE_ROOT), *sys.path]
    extra: tuple = ()
    fds: tuple[int, ...] = ()
    if second is not None:
        job_r, job_w = os.pipe()
        answer_r, answer_w = os.pipe()
        extra, fds = (job_r, answer_w, second), (job_r, answer_w)
    try:
        proc = subprocess.Popen(
            # -S: no site initialisation (.pth files); this process's own module path instead
            [
                sys.executable,
                "-S",
                "-c",
                _CODE.format(path=path, prepare=first, second=extra or None),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            pass_fds=fds,
        )
    finally:
        for fd in fds:
            os.close(fd)
    assert proc.stdin is not None and proc.stdout is not None  # both are pipes
    drawers = [_Drawer(os.dup(proc.stdin.fileno()), os.dup(proc.stdout.fileno()), proc)]
    proc.stdin.close()
    proc.stdout.close()
    if second is not None:
        drawers.append(_Drawer(job_w, answer_r))
    return drawers


_drawers: list[_Drawer] = []
_lock = threading.Lock()


def _route(kind: str, animation: bool, n: int) -> int:
    """Which drawer draws what: the figures' drawer (0) and the film's (1); configuration.png
    goes to the film's drawer when there is no film."""
    index = {"trajectory": 0, "film": 1, "configuration": 0 if animation else 1}[kind]
    return min(index, n - 1)


def _wanted() -> int:
    """How many drawers: two, one per core at most; none on one core or when
    ``SMSRS_PLAN_DRAWERS=0`` (1 or 2 there set it)."""
    text = os.environ.get("SMSRS_PLAN_DRAWERS", "").strip()
    if text:
        try:
            return min(2, max(0, int(text)))
        except ValueError:
            return 0
    cores = os.cpu_count() or 1
    return 2 if cores >= 2 else 0


def start_drawers(*, animation: bool = True) -> int:
    """Start the drawers now: one process that imports matplotlib and forks the second, and
    each prepares the layouts of the figures it will draw (``animation``: the figures' drawer
    both, else one each), while the caller plans. Returns how many run (0: the pictures are
    drawn in this process). Idempotent; they end with this process (or :func:`stop_drawers`)."""
    with _lock:
        want = _wanted()
        if _drawers or not want:
            return len(_drawers)
        first = ("trajectory", "configuration") if animation else ("trajectory",)
        second = (() if animation else ("configuration",)) if want > 1 else None
        if second is not None and not hasattr(os, "fork"):
            second = None
        try:
            _drawers.extend(_spawn(first, second))
        except OSError as err:  # no process can be started: draw in this process
            log.debug("no drawer process (%s): drawing in this process", err)
        return len(_drawers)


def stop_drawers() -> None:
    """End the drawers (they end with this process anyway)."""
    with _lock:
        for drawer in _drawers:
            drawer.close()
        _drawers.clear()


atexit.register(stop_drawers)


class Rendering:
    """Pictures on their way (:func:`start_rendering`): the drawers draw them while the caller
    does something else; :meth:`files` waits for them (in this process, without drawers, it
    draws them then)."""

    def __init__(self, jobs, animation: bool, what: str):
        self._jobs, self._animation, self._what = jobs, animation, what
        self._done: dict[str, tuple[str, bytes]] = {}
        self._lost: list[tuple[str, Result]] = []
        self._failed: list[BaseException] = []
        self._said: list[str] = []
        self._threads: list[threading.Thread] = []
        with _lock:
            self._drawers = list(_drawers)
        self._queues: list[queue.SimpleQueue] = [queue.SimpleQueue() for _ in self._drawers]
        for k in range(len(self._drawers)):
            thread = threading.Thread(target=self._work, args=(k,), daemon=True)
            thread.start()
            self._threads.append(thread)
        try:
            if self._drawers:  # each scene goes to its drawer as soon as it is made
                for kind, scene in jobs:
                    self._queues[_route(kind, animation, len(self._drawers))].put((kind, scene))
        finally:
            for q in self._queues:
                q.put(None)

    def _work(self, k: int) -> None:
        with self._drawers[k].lock:
            self._work_locked(k)

    def _work_locked(self, k: int) -> None:
        while (job := self._queues[k].get()) is not None:
            if self._failed or self._lost:
                if not self._failed:
                    self._lost.append(job)
                continue
            kind, scene = job
            try:
                name, data, texts, seconds = self._drawers[k].draw(kind, scene)
            except _DrawerLost:
                self._lost.append(job)
                continue
            except BaseException as err:
                self._failed.append(err)
                continue
            self._done[kind] = (name, data)
            self._said.extend(texts)
            log.debug("drew %s in %.3f s (drawer %d)", name, seconds, k + 1)

    def files(self) -> dict[str, bytes]:
        """``{file name: content}`` in plan.json's order (configuration.png, trajectory.png,
        the film); raises what a drawing raised."""
        with progress(f"drawing {self._what}"):
            for thread in self._threads:
                thread.join()
            if self._failed:
                raise self._failed[0]
            todo = list(self._lost) if self._drawers else list(self._jobs)
            if self._lost:
                stop_drawers()  # one is gone: the others are not trusted either
            for kind, scene in todo:  # in this process
                t0 = time.perf_counter()
                self._done[kind] = _draw(kind, scene)
                log.debug(
                    "drew %s in %.3f s (this process)",
                    self._done[kind][0],
                    time.perf_counter() - t0,
                )
        for text in self._said:
            warnings.warn(text, stacklevel=2)
        return {self._done[k][0]: self._done[k][1] for k in _KINDS if k in self._done}


def _draw_jobs(jobs, animation: bool) -> dict[str, bytes]:
    """Draw the ``(kind, scene)`` of ``jobs`` and wait for them (:class:`Rendering`)."""
    return Rendering(iter(jobs), animation, "the pictures").files()


def start_rendering(res: PlanResult, *, animation: bool = True) -> Rendering:
    """Start drawing the plan's pictures (configuration.png, trajectory.png, with ``animation``
    the film): with drawers (:func:`start_drawers`) they are drawn from now on, in parallel,
    while the caller goes on (writing trajectory.csv and plan.json, say);
    :meth:`Rendering.files` waits for them."""
    from .scenes import plan_scenes

    what = "the figures and the film" if animation else "the figures"
    return Rendering(plan_scenes(res, animation=animation), animation, what)


def render_files(res: PlanResult, *, animation: bool = True) -> dict[str, bytes]:
    """``{"configuration.png": ..., "trajectory.png": ..., "animation.gif" or "animation.mp4":
    ...}`` (the film only with ``animation``), each file's content as bytes.

    Drawn by the drawer processes when :func:`start_drawers` has started them (the figures and
    the film at the same time), else in this process; the same bytes either way."""
    return start_rendering(res, animation=animation).files()
