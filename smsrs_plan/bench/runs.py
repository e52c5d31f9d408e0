"""The paper's comparison (section 6, Tables 3-5), reproducible: many runs of many IK methods.

    rows, histories = run_bench(["case1"], ["shcp", "de"], runs=10, iterations=1000, jobs=2)
    write_outputs("out/bench", rows, histories)

Every run is one :func:`~smsrs_plan.ik.solve.solve_ik` call (a method of the registry's
:data:`~smsrs_plan.search.registry.IK_METHODS`, seed = run index),
spread over a process pool. ``runs.csv`` holds one row per run (:data:`CSV_FIELDS`); the
Markdown tables (mean, best, worst, std, median of the best fitness, as the paper's tables) are
computed from that CSV by :func:`tables_markdown`, with the paper's published numbers beside
ours where it gives them (``data/paper_tables.toml``); ``history_<case>.npz`` holds every run's
convergence history (best fitness and evaluations per iteration, which algorithm ran).

Budgets: ``iterations`` (the paper's 1000), or ``evaluations``: every run then spends exactly that
many fitness evaluations. Its iteration count, which drives the algorithms' schedules (inertia
weights, GWO's ``a`` ...), is one more than the budget divided by the fewest evaluations an
iteration of the algorithm spends (the registry's ``min_population``), so that the evaluation
budget, not the iteration count, ends every run. SHCP's iterations cost 40 (PSO) or 13 (CMA-ES)
evaluations; it gets the iterations of the cheaper kind, so its schedule (LIW-PSO's inertia
weight) stretches over more iterations than it will run when it stays in the PSO stage.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import os
import signal
import time
import warnings
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from .. import interrupts
from ..ik.solve import solve_ik
from ..model.cases import load_case
from ..model.chain import load_chain
from ..model.files import InputError
from ..search.registry import GROUPS, IK_METHODS, evaluations_per_iteration, global_method, label
from ..writing import name_as_file_part, write_atomic
from .tables import tables_markdown

__all__ = [
    "CSV_FIELDS",
    "parse_algorithms",
    "run_bench",
    "write_outputs",
    "read_runs",
    "load_histories",
    "progress_to_stderr",
]

CSV_FIELDS = (
    "case",
    "algorithm",
    "label",
    "seed",
    "budget",
    "iterations",
    "best_fitness",
    "f_pose",
    "f_ca",
    "collided",
    "min_clearance_m",
    "evaluations",
    "ipopt_iterations",
    "wall_time_s",
    "global_time_s",
    "polish_time_s",
    "q_deg",
)
WORKERS_END_S = 3.0  # after Ctrl-C, the pool's workers are terminated and reaped within this
# the columns f_pose (Eq. 16) and f_ca (Eq. 18) were once named so; read_runs still reads them
LEGACY_FIELDS = {"pose_error": "f_pose", "collision_penalty": "f_ca"}


def parse_algorithms(text: str) -> tuple[str, ...]:
    """``"shcp,de,cma+ipopt"`` or a group (``paper``, ``gradient``, ``all``) → method names."""
    out: list[str] = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        names = GROUPS.get(item, (item,))
        for name in names:
            if name not in IK_METHODS:
                raise InputError(
                    "--algorithms",
                    item,
                    f"unknown method; choose from {', '.join(GROUPS)} or {', '.join(IK_METHODS)}",
                )
            if name not in out:
                out.append(name)
    if not out:
        raise InputError("--algorithms", None, "no method given")
    return tuple(out)


def _budget(method: str, iterations: int, evaluations: int | None, dim: int) -> tuple[int, dict]:
    """(iterations, global options) of one run under the chosen budget, in dimension ``dim``."""
    if evaluations is None or global_method(method) is None:
        return iterations, {}  # "ipopt" alone has no global stage to budget
    per_iteration = evaluations_per_iteration(method, dim)
    return math.ceil(evaluations / per_iteration) + 1, {"max_evaluations": evaluations}


def _run_one(task: tuple) -> tuple[dict, dict | None]:
    """One run in a worker process: (CSV row, history arrays or None)."""
    case_ref, method, seed, iterations, evaluations = task
    with warnings.catch_warnings():  # the command read every case before the runs and said so
        warnings.simplefilter("ignore")
        case = load_case(case_ref)
    n_it, options = _budget(method, iterations, evaluations, load_chain(case.chain).n_joints)
    res = solve_ik(
        case,
        method=method,
        seed=seed,
        iterations=n_it,
        global_options=options if global_method(method) is not None else None,
    )
    t = res.timing_s
    row = {
        "case": res.case,
        "algorithm": method,
        "label": label(method),
        "seed": seed,
        "budget": "evaluations" if evaluations else "iterations",
        "iterations": n_it,
        "best_fitness": repr(float(res.fitness)),
        "f_pose": repr(float(res.f_pose)),
        "f_ca": repr(float(res.f_ca)),
        "collided": int(not res.collision_free),
        "min_clearance_m": repr(res.min_clearance_m),
        "evaluations": int(res.evaluations),
        "ipopt_iterations": int(res.ipopt_iterations),
        "wall_time_s": f"{t['total']:.4f}",
        "global_time_s": f"{t['global']:.4f}",
        "polish_time_s": f"{t['polish']:.4f}",
        "q_deg": " ".join(repr(float(v)) for v in np.degrees(res.q_rad)),
    }
    history = None
    if res.history is not None and "best_f" in res.history:  # "fast" keeps its screen log
        history = {k: np.asarray(res.history[k]) for k in ("best_f", "nfev", "algorithm")}
    return row, history


def _worker_start() -> None:
    """A pool worker dies at Ctrl-C: SIGINT's default action, at once even inside C code, and
    the compiler it may be running (the compile cache's gcc, in the same process group) dies of
    the same SIGINT. It says nothing more; the bench's process decides the exit
    (:func:`_run_on_pool`). (Ignored instead, the SIGINT stayed ignored in the gcc a worker
    started, which outlived the bench; handled, the workers printed their progress on until
    the bench terminated them, up to 1.7 s later on a loaded machine.)"""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _end_workers(workers: list, deadline_s: float = WORKERS_END_S) -> None:
    """Terminate the pool's ``workers`` and reap them, within ``deadline_s`` in all (a loaded
    machine takes a while to tear 16 processes down); those still there then are killed."""
    for worker in workers:
        worker.terminate()
    end = time.monotonic() + deadline_s
    for worker in workers:
        worker.join(max(0.0, end - time.monotonic()))
    for worker in workers:
        if worker.is_alive():
            worker.kill()
            worker.join(0.5)


def _run_on_pool(tasks: list[tuple], jobs: int, done: Callable) -> None:
    """Every task on a pool of ``jobs`` processes, ``done(i, row, history)`` as each finishes.
    On an interrupt (or any error) the queued runs are cancelled and the running ones ended at
    once (their workers terminated), not waited for: with 16 workers of long runs, leaving the
    pool's block waited for every running run (75-129 s after Ctrl-C)."""
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_worker_start)
    try:
        futures = [pool.submit(_run_one, task) for task in tasks]
        for i, fut in enumerate(as_completed(futures), 1):
            done(i, *fut.result())
    except BaseException:
        # the live workers (Python 3.14 has pool.terminate_workers() for this)
        workers = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        _end_workers(workers)
        raise
    pool.shutdown(wait=True)


def run_bench(
    cases: Iterable[str],
    algorithms: Iterable[str],
    *,
    runs: int = 10,
    iterations: int = 1000,
    evaluations: int | None = None,
    jobs: int = 2,
    first_seed: int = 0,
    progress: Callable[[str], None] | None = None,
    scheduler: str | None = None,
) -> tuple[list[dict], dict]:
    """Run every (case, algorithm, seed) with seeds ``first_seed .. first_seed + runs − 1``.

    Returns the CSV rows (sorted by case, algorithm order, seed) and the histories
    ``{(case, algorithm, seed): {"best_f", "nfev", "algorithm"}}`` (global methods only).
    ``progress`` receives one line per finished run. ``scheduler``: the address of a Dask
    scheduler (:mod:`.cluster`); the runs go there instead of a local pool of ``jobs``.
    """
    cases, algorithms = list(cases), list(algorithms)
    tasks = [
        (c, a, s, iterations, evaluations)
        for c in cases
        for a in algorithms
        for s in range(first_seed, first_seed + runs)
    ]
    rows, histories = [], {}
    t0 = time.perf_counter()

    def done(i: int, row: dict, history) -> None:
        interrupts.check()  # after Ctrl-C no run is reported (the interrupt ends the bench)
        rows.append(row)
        if history is not None:
            histories[(row["case"], row["algorithm"], row["seed"])] = history
        if progress:
            progress(
                f"[{i}/{len(tasks)}] {row['case']} {row['label']} seed {row['seed']}: "
                f"f = {float(row['best_fitness']):.3e}, {row['evaluations']} evaluations, "
                f"{float(row['wall_time_s']):.2f} s (elapsed {time.perf_counter() - t0:.0f} s)"
            )

    if scheduler is not None:
        from .cluster import map_on_cluster

        finished = iter(range(1, len(tasks) + 1))
        map_on_cluster(_run_one, tasks, scheduler, lambda result: done(next(finished), *result))
    elif jobs <= 1:
        for i, task in enumerate(tasks, 1):
            done(i, *_run_one(task))
    else:
        _run_on_pool(tasks, jobs, done)
    order_c = {c: i for i, c in enumerate(cases)}
    order_a = {a: i for i, a in enumerate(algorithms)}
    rows.sort(
        key=lambda r: (order_c.get(r["case"], len(cases)), order_a[r["algorithm"]], r["seed"])
    )
    return rows, histories


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_outputs(out: str | os.PathLike, rows: list[dict], histories: dict) -> list[Path]:
    """Write ``runs.csv``, ``tables.md`` (from that CSV) and ``history_<case>.npz``; each atomically."""
    out = Path(out)
    written = [out / "runs.csv"]
    write_atomic(written[0], _csv_text(rows))
    write_atomic(out / "tables.md", tables_markdown(read_runs(written[0])))
    written.append(out / "tables.md")
    for case in dict.fromkeys(r["case"] for r in rows):
        arrays = {}
        for (c, algorithm, seed), h in histories.items():
            if c == case:
                for key, value in h.items():
                    arrays[f"{algorithm}/{seed}/{key}"] = value
        if arrays:
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)
            path = out / f"history_{name_as_file_part(case)}.npz"  # a name, never a path
            write_atomic(path, buf.getvalue())
            written.append(path)
    return written


def load_histories(path: str | os.PathLike) -> dict:
    """``history_<case>.npz`` → ``{(algorithm, seed): {"best_f", "nfev", "algorithm"}}``."""
    out: dict = {}
    with np.load(path) as data:
        for key in data.files:
            algorithm, seed, field = key.split("/")
            out.setdefault((algorithm, int(seed)), {})[field] = data[key]
    return out


def read_runs(path: str | os.PathLike) -> list[dict]:
    """Read ``runs.csv`` back; numbers become floats / ints."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, None, "no such file") from None
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames:  # files written before the paper's names were used everywhere
        reader.fieldnames = [LEGACY_FIELDS.get(name, name) for name in reader.fieldnames]
    missing = set(CSV_FIELDS) - set(reader.fieldnames or ())
    if missing:
        raise InputError(
            path, None, f"not a bench CSV: columns {', '.join(sorted(missing))} missing"
        )
    rows = []
    for n, raw in enumerate(reader, 2):
        row = dict(raw)
        try:
            for key in (
                "best_fitness",
                "f_pose",
                "f_ca",
                "min_clearance_m",
                "wall_time_s",
                "global_time_s",
                "polish_time_s",
            ):
                row[key] = float(raw[key])
            for key in ("seed", "iterations", "collided", "evaluations", "ipopt_iterations"):
                row[key] = int(raw[key])
        except ValueError as err:
            raise InputError(path, f"line {n}", f"not a number ({err})") from None
        rows.append(row)
    return rows


def progress_to_stderr(line: str) -> None:
    """One progress line on the ``smsrs_plan`` logger (stderr from the command line; --quiet
    hides it)."""
    logging.getLogger("smsrs_plan").info(line)
