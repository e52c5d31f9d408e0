"""Fast multistart IK: Levenberg–Marquardt first, then screen basins with a cheap
least-squares IPOPT and polish only the best.

Stage 0 (:mod:`smsrs_plan.ik.levenberg`): Levenberg–Marquardt on the exact Jacobian from up
to ``lm_starts`` starts: the best by the paper fitness of ``LM_POOL`` uniform points (their
own seeded stream ``[seed, 3]``), each more than ``min_distance_rad`` from the ones used
before. Each start runs on the task rows; an answer that meets the task with overlapping modules
goes on with the collision rows. The first answer that meets the task to ``ftol`` by the paper
fitness (so inside the limits and collision-free) is the result: on a reachable target that is
the whole solve. A zero-residual answer whose modules still overlap is handed to the IPOPT
least-squares stage (collision constraints) as a start. Stage 0 ends early once ``lm_probe``
starts all stopped with a residual (cost above ``ZERO_RESIDUAL``) and none met the task: the
target looks unreachable, and the IPOPT stages below, on their own seeded stream, find its best
compromise (the answer they give without stage 0, seed for seed).

The global stage of the paper (SHCP) spends tens of thousands of fitness evaluations to find a
basin that IPOPT then polishes. Here the value a loose least-squares solve reaches identifies
the basin (why: docs/design.md §5b), so :func:`multistart` does, from seeded starts inside the
joint limits (alternately the best diverse points of a sampled population and fresh uniform
points):

1. a loose least-squares solve (``SCREEN_OPTIONS``); a start already at ``ftol`` ends the search;
   a start whose least-squares value is near zero (the task is met there) is polished at once;
2. stop screening, once ``min_starts`` starts are screened, as soon as the lowest least-squares
   value has been reached from ``confirm`` starts (relative spread ``confirm_rtol``); or after
   ``max_starts`` starts, or at ``time_budget_s``;
3. polish (``polish.polish``, its later stages with ``POLISH_OPTIONS``) the ``n_candidates``
   lowest distinct basins; return the best point by the paper fitness.

Restart when stuck: after ``min_starts`` independent starts, every other start takes the best
least-squares point so far and draws afresh only the joints between the two modules of one
pair that still carries a residual (chosen at random among them): the other pairs keep their
solved sub-chains. Only independent starts count towards ``confirm`` and ``min_starts``.

IPOPT runs with exact Hessians (CasADi) and its default linear solver MUMPS (why not SPRAL:
docs/design.md §5b). Each polish stage starts from the point the previous one reached.

``min_starts`` guards against a poor basin reached twice first (why 8: docs/design.md §5b).
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from ..model.fitness import Fitness, count_solve, pair_terms
from ..model.result import Result
from .levenberg import levenberg_marquardt, residual_jacobian
from .polish import least_squares, polish

__all__ = ["MultistartResult", "multistart", "SCREEN_OPTIONS", "POLISH_OPTIONS"]

# the screening solve: IPOPT's tol stays tight (a zero-residual start converges in the same
# solve), while a basin with a residual stops 5 iterations after the 1e-6 "acceptable" level
# (why these values: docs/design.md §5b)
SCREEN_OPTIONS = {"acceptable_tol": 1e-6, "acceptable_iter": 5, "max_iter": 80}
# the polish of a basin with a residual (why 1e-10: docs/design.md §5b)
POLISH_OPTIONS = {"tol": 1e-10}
ZERO_RESIDUAL = 1e-12  # a least-squares value below this: the task is met there, polish now
LM_STARTS = 16  # stage 0: Levenberg-Marquardt starts at most
LM_PROBE = 8  # stage 0 ends after this many starts with a residual and none met the task
# (why 8: docs/design.md §5b)
LM_POOL = 128  # stage 0 starts: the best (paper fitness) of this many uniform points, diverse
# (why 128: docs/design.md §5b)
LM_COLLIDING = 2  # zero-residual but overlapping LM answers handed to IPOPT, at most


class MultistartResult(Result):
    """``x`` (joint angles, rad), ``fun`` (paper fitness), ``nstarts`` (screened starts),
    ``screen`` (per start: least-squares value, paper fitness, IPOPT iterations),
    ``polish_stages`` (per polished candidate), ``ipopt_iterations``, ``lm_iterations`` (stage 0
    residual and Jacobian evaluations), ``message``,
    ``timing_s`` (``screen``, ``polish``)."""


def multistart(
    fitness: Fitness,
    *,
    seed: int = 0,
    ftol: float = 1e-14,
    max_starts: int = 40,
    min_starts: int = 8,
    confirm: int = 2,
    confirm_rtol: float = 1e-3,
    n_candidates: int = 1,
    n_sample: int = 1024,
    min_distance_rad: float = 0.3,
    time_budget_s: float | None = None,
    screen_options: dict | None = None,
    ipopt_options: dict | None = None,
    lm_starts: int = LM_STARTS,
    lm_probe: int = LM_PROBE,
    x0: np.ndarray | None = None,
) -> MultistartResult:
    """Multistart least-squares screening + IPOPT polish of the best basins (see module doc).

    ``time_budget_s``: wall time after which no new start is screened (the polish of the
    candidates found so far still runs, so the total may exceed it by one polish).
    ``lm_starts``, ``lm_probe``: stage 0 (module doc); ``lm_starts=0`` skips it.
    ``n_sample``: uniform points evaluated by the paper fitness (one ``fitness.batch`` call);
    every other start is the next best of them that is more than ``min_distance_rad`` (max
    norm) from the sampled starts already used, the others are fresh uniform points.
    ``x0``: an initial guess (rad): the first start of stage 0 and the first start screened
    by IPOPT (there it counts as an independent start).
    """
    t0 = time.perf_counter()
    lo, hi = fitness.lower_rad, fitness.upper_rad
    options = {**(ipopt_options or {}), **SCREEN_OPTIONS, **(screen_options or {})}
    run = _Run(fitness, ftol)
    guess = None if x0 is None else np.clip(np.asarray(x0, float), lo, hi)
    lm, colliding = _levenberg_stage(
        fitness,
        seed,
        ftol,
        lm_starts,
        lm_probe,
        None if time_budget_s is None else t0 + time_budget_s,
        min_distance_rad,
        guess,
    )
    run.log.extend(lm["log"])
    run.consider(lm["q"], lm["f"])
    if run.done:
        return run.result("fitness tolerance reached (Levenberg-Marquardt)", lm, t0)
    if _colliding_stage(run, colliding, options, ipopt_options):
        return run.result("fitness tolerance reached", lm, t0)
    screened, best_ls, message = _screen(
        run,
        options,
        ipopt_options,
        seed=seed,
        guess=guess,
        max_starts=max_starts,
        min_starts=min_starts,
        confirm=confirm,
        confirm_rtol=confirm_rtol,
        n_sample=n_sample,
        min_distance_rad=min_distance_rad,
        deadline=None if time_budget_s is None else (t0, time_budget_s),
    )
    t_screen = time.perf_counter() - t0
    if not run.done:
        candidates = screened + ([best_ls] if best_ls is not None else [])
        for q in _distinct_basins(candidates, n_candidates, confirm_rtol):
            run.polished(
                q,
                ipopt_options={**POLISH_OPTIONS, **(ipopt_options or {})},
                least_squares_first=False,
            )
            if run.done:
                break
    return run.result(message, lm, t0, t_screen=t_screen, success=run.done)


class _Run:
    """What one :func:`multistart` has found so far: the best point (``best_q``, paper fitness
    ``best_f``), the screening ``log``, the polish ``stages``, the IPOPT ``iterations``."""

    def __init__(self, fitness: Fitness, ftol: float) -> None:
        self.fitness, self.ftol = fitness, ftol
        self.best_q: np.ndarray | None = None
        self.best_f = math.inf
        self.log: list[dict] = []
        self.stages: list = []
        self.iterations = 0

    @property
    def done(self) -> bool:
        """The best point meets the task to ``ftol``."""
        return self.best_f <= self.ftol

    def consider(self, q: np.ndarray, f: float) -> None:
        if f < self.best_f:
            self.best_q, self.best_f = q, f

    def polished(self, q: np.ndarray, **options) -> None:
        """Polish ``q`` (its later stages skipped once the exact-position stage converged)."""
        res = polish(self.fitness, q, ftol=self.ftol, epigraph_after_exact=False, **options)
        self.stages.append(res.stages)
        self.iterations += sum(s["iterations"] for s in res.stages)
        self.consider(res.x, res.fun)

    def result(
        self,
        message: str,
        lm: dict,
        t0: float,
        *,
        t_screen: float | None = None,
        success: bool = True,
    ) -> MultistartResult:
        """The answer; ``t_screen`` None: the search ended while screening (no polish stage)."""
        now = time.perf_counter() - t0
        return MultistartResult(
            x=self.best_q,
            fun=self.best_f,
            nstarts=len(self.log),
            screen=self.log,
            polish_stages=self.stages,
            ipopt_iterations=self.iterations,
            success=success,
            message=message,
            lm_iterations=lm["iterations"],
            timing_s={"screen": now, "polish": 0.0}
            if t_screen is None
            else {"screen": t_screen, "polish": now - t_screen},
        )


def _colliding_stage(
    run: _Run, colliding: list[np.ndarray], options: dict, ipopt_options: dict | None
) -> bool:
    """The zero-residual but overlapping answers of stage 0 pushed apart by the least-squares
    IPOPT (collision constraints), polished when it meets the task there; True when one meets
    the task to ``ftol``."""
    fitness = run.fitness
    for x0 in colliding:
        q, info = least_squares(fitness, x0, ipopt_options=options)
        run.iterations += info["iterations"]
        run.consider(q, fitness(q))
        run.log.append(
            {
                "least_squares": info["objective"],
                "fitness": fitness(q),
                "iterations": info["iterations"],
                "restart": False,
                "stage": "lm_colliding",
            }
        )
        if not run.done and info["objective"] < ZERO_RESIDUAL:
            run.polished(q, ipopt_options=ipopt_options)
        if run.done:
            return True
    return False


def _screen(
    run: _Run,
    options: dict,
    ipopt_options: dict | None,
    *,
    seed: int,
    guess: np.ndarray | None,
    max_starts: int,
    min_starts: int,
    confirm: int,
    confirm_rtol: float,
    n_sample: int,
    min_distance_rad: float,
    deadline: tuple[float, float] | None,
) -> tuple[list[tuple[float, np.ndarray]], tuple[float, np.ndarray] | None, str]:
    """Stage 1, the screening of seeded starts by the loose least-squares IPOPT (module
    docstring; ``deadline``: (start time, budget s)). Returns the screened independent starts
    (least-squares value, point), the lowest least-squares point and why the screening ended."""
    fitness = run.fitness
    rng = np.random.default_rng([seed, 2])  # stage 1's stream (made only when stage 1 runs)
    starts = _starts(fitness, rng, n_sample, min_distance_rad)
    if guess is not None:
        starts = itertools.chain([guess], starts)
    paths = [fitness.model.kin.joints_between(i, j) for i, j in fitness.model.pair_modules]
    screened: list[tuple[float, np.ndarray]] = []
    best_ls: tuple[float, np.ndarray] | None = None
    for start in range(max_starts):
        if deadline is not None and start > 0 and time.perf_counter() - deadline[0] > deadline[1]:
            return screened, best_ls, f"time budget {deadline[1]:g} s reached"
        mutate = len(screened) >= min_starts and start % 2 == 1 and best_ls is not None
        if mutate:
            assert best_ls is not None  # mutate asks for it
            x0 = redraw_residual_pair(fitness, best_ls[1], paths, rng)
        else:
            x0 = next(starts)
        q, info = least_squares(fitness, x0, ipopt_options=options)
        f = fitness(q)
        run.iterations += info["iterations"]
        run.log.append(
            {
                "least_squares": info["objective"],
                "fitness": f,
                "iterations": info["iterations"],
                "restart": mutate,
                "stage": "ipopt",
            }
        )
        if best_ls is None or info["objective"] < best_ls[0]:
            best_ls = (info["objective"], q)
        run.consider(q, f)
        if run.done:
            return screened, best_ls, "fitness tolerance reached"
        if info["objective"] < ZERO_RESIDUAL:
            run.polished(q, ipopt_options=ipopt_options)
            if run.done:
                return screened, best_ls, "fitness tolerance reached"
        if mutate:
            continue
        screened.append((info["objective"], q))
        lowest = min(v for v, _ in screened)
        if (
            len(screened) >= min_starts
            and sum(v <= lowest * (1 + confirm_rtol) + 1e-300 for v, _ in screened) >= confirm
        ):
            return screened, best_ls, f"lowest least-squares basin reached from {confirm} starts"
    return screened, best_ls, f"{max_starts} starts screened"


def _levenberg_stage(
    fitness: Fitness,
    seed: int,
    ftol: float,
    lm_starts: int,
    lm_probe: int,
    deadline: float | None,
    min_distance_rad: float,
    guess: np.ndarray | None = None,
) -> tuple[dict, list[np.ndarray]]:
    """Stage 0: LM from the best diverse of LM_POOL uniform points (stream ``[seed, 3]``)
    until one meets the task to ftol;
    no new start after ``deadline`` (``time.perf_counter()`` seconds) but the first.

    Returns ({"q", "f": best point and paper fitness, "log", "iterations"}, zero-residual
    points whose modules overlap)."""
    rng = np.random.default_rng([seed, 3])
    if count_solve(fitness.model) == 2 and fitness.compiled is not True:
        # a task structure solved again: its collision rows' function is built now (once a
        # process; cached), not in whichever later solve first meets the task with
        # overlapping modules (why: docs/design.md §5b). Not in the first solve: a structure
        # solved once (a command, random tasks) never pays for it unless it needs it.
        residual_jacobian(fitness.model, fitness.compiled, True)
    best_q: np.ndarray | None = None
    best_f, total = math.inf, 0
    log: list[dict] = []
    colliding: list[np.ndarray] = []
    residual_starts = 0
    starts = _starts(fitness, rng, LM_POOL, min_distance_rad, uniform_every=False)
    if guess is not None:  # an initial guess goes first
        starts = itertools.chain([guess], starts)
    for start in range(lm_starts):
        if deadline is not None and start > 0 and time.perf_counter() > deadline:
            break
        x0 = next(starts)
        q, info = levenberg_marquardt(fitness, x0, compiled=fitness.compiled, collisions=False)
        f = fitness(q)
        total += info["iterations"]
        if info["cost"] < ZERO_RESIDUAL and f > ftol:  # met with overlapping modules: push apart
            q, more = levenberg_marquardt(fitness, q, compiled=fitness.compiled, collisions=True)
            f = fitness(q)
            total += more["iterations"]
            info = {**more, "iterations": info["iterations"] + more["iterations"]}
        log.append(
            {
                "least_squares": info["cost"],
                "fitness": f,
                "iterations": 0,
                "lm_iterations": info["iterations"],
                "restart": False,
                "stage": "lm",
            }
        )
        if f < best_f:
            best_q, best_f = q, f
        if f <= ftol:
            break
        if info["cost"] < ZERO_RESIDUAL:
            if len(colliding) < LM_COLLIDING and fitness.terms(q)[2] > 0:  # overlap or margin
                colliding.append(q)
        else:
            residual_starts += 1
            if residual_starts >= lm_probe and not colliding:
                break
    return {"q": best_q, "f": best_f, "log": log, "iterations": total}, colliding


def redraw_residual_pair(
    fitness: Fitness, q: np.ndarray, paths: list[np.ndarray], rng: np.random.Generator
) -> np.ndarray:
    """``q`` with the joints of one residual-carrying pair (random among them) drawn afresh."""
    terms = pair_terms(fitness, q)
    residual = (
        np.flatnonzero(terms >= 0.01 * terms.sum()) if terms.sum() > 0 else np.arange(len(paths))
    )
    joints = paths[int(rng.choice(residual))]
    x = np.array(q, dtype=float)
    lo, hi = fitness.lower_rad[joints], fitness.upper_rad[joints]
    x[joints] = lo + (hi - lo) * rng.random(joints.size)
    return x


def _starts(
    fitness: Fitness,
    rng: np.random.Generator,
    n_sample: int,
    min_distance_rad: float,
    uniform_every: bool = True,
):
    """Start points: the best diverse of ``n_sample`` uniform points, alternating with uniform
    ones (``uniform_every``; else uniform only once the diverse ones are used up)."""
    lo, hi = fitness.lower_rad, fitness.upper_rad
    pool = lo + (hi - lo) * rng.random((n_sample, lo.size))
    order = iter(np.argsort(fitness.batch(pool), kind="stable")) if n_sample else iter(())
    used: list[np.ndarray] = []
    while True:
        for i in order:
            if all(np.max(np.abs(pool[i] - u)) > min_distance_rad for u in used):
                used.append(pool[i])
                yield pool[i]
                break
        else:
            yield lo + (hi - lo) * rng.random(lo.size)
            continue
        if uniform_every:
            yield lo + (hi - lo) * rng.random(lo.size)


def _distinct_basins(
    screened: list[tuple[float, np.ndarray]], count: int, rtol: float
) -> list[np.ndarray]:
    """The points of the ``count`` lowest least-squares values that differ by more than rtol."""
    chosen: list[tuple[float, np.ndarray]] = []
    for value, q in sorted(screened, key=lambda item: item[0]):
        if len(chosen) >= count:
            break
        if all(abs(value - v) > rtol * max(abs(v), 1e-300) for v, _ in chosen):
            chosen.append((value, q))
    return [q for _, q in chosen]
