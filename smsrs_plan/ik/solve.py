"""Inverse kinematics with self-collision avoidance: ``solve_ik``, global search + IPOPT polish.

    >>> from smsrs_plan import load_case, solve_ik
    >>> res = solve_ik(load_case("case1"), seed=0)
    >>> res.fitness, res.collision_free, res.q_rad

Methods (:data:`METHODS`, from :mod:`smsrs_plan.search.registry`): ``"shcp"`` and the other
algorithms of the paper's comparison (``"pso"`` is LIW-PSO, ``"cma"`` CMA-ES, ``"de"``,
``"gwo"`` ...): global search alone, the paper's fitness;
``"<global>+ipopt"`` (the global search, then the IPOPT polish of its best and of other diverse
points of its final population, then of uniform random starts while no start has reached
``ftol``); ``"ipopt"`` (the polish from uniform random starts alone); ``"fast"``
(:func:`smsrs_plan.ik.multistart.multistart`: least-squares screening of seeded starts, polish of the lowest basin).

Every result says whether the target was ``reached`` (paper fitness ≤ ``reached_tol``) and, for
the answer it gives, which pairs carry the residual and which constraints are active (joints at
a limit, module pairs in contact).

A converged swarm sits in one basin of the paper fitness, which has several local minima (on
case2): the polish's random starts are the restarts that get it out (why: docs/design.md §5b).
"""

from __future__ import annotations

import logging
import math
import os
import time
from typing import Any

import numpy as np

from ..model import bounds
from ..model.cases import Case, load_case
from ..model.chain import Chain, as_chain, load_chain
from ..model.fitness import WHEN_CACHED, Fitness, build_fitness, pair_errors
from ..model.result import Result
from ..progress import progress
from ..search.base import time_limit
from ..search.registry import GLOBAL_METHODS, global_method, label
from ..search.registry import IK_METHODS as METHODS
from .multistart import multistart
from .polish import polish

__all__ = [
    "IKResult",
    "solve_ik",
    "solve_fitness",
    "default_compiled",
    "result_at",
    "METHODS",
    "describe",
]

REACHED_TOL = 1e-10  # default: a paper fitness at most this counts as the target reached
AT_LIMIT_TOL_RAD = 1e-6  # a joint this close to a limit has that limit active
CONTACT_TOL_M = 1e-5  # module pairs with a gap below this are in contact
RESIDUAL_SHARE = 0.01  # pairs carrying at least this share of f_pose are named as residual
log = logging.getLogger("smsrs_plan.ik")


class IKResult(Result):
    """The answer of :func:`solve_ik` (attribute access, like ``scipy.optimize.OptimizeResult``).

    - ``q_rad``: joint angles, radians, joint-vector order (docs/design.md); ``joint_names``
    - ``fitness`` (Eq. 19), ``f_pose`` (Eq. 16: the errors the task's kind scores, positions
      and/or attitudes), ``f_ca`` (Eq. 18, the collision penalty); the same names in the JSON
      of :meth:`to_json_dict` and in the bench's ``runs.csv``
    - ``pairs``: per task pair ``from``, ``to``, ``position_error_m`` (in the ``from`` module's
      frame), ``attitude_error_deg``
    - ``collision_free`` (no two bounding spheres overlap); ``min_clearance_m`` and
      ``closest_pair``: the smallest gap (m) between the bounding spheres of two modules that
      the joints move relative to each other (``kinematics(chain).moving``; neighbours keep a
      fixed gap and are left out), and their names; ``clearance_margin_m``: the gap those pairs
      had to keep (0: the paper's test) and ``margin_kept`` (``min_clearance_m`` ≥ it)
    - ``evaluations`` (fitness evaluations of the global stage), ``ipopt_iterations``
    - ``timing_s``: ``global``, ``polish``, ``total`` (wall time, seconds)
    - ``history``: the global stage's convergence history (see ``search.SearchResult``); for
      ``"fast"`` ``{"screen": [...]}``, per screened start its least-squares value, fitness and
      IPOPT iterations; ``polish_stages``: what each IPOPT stage reached
    - ``success``: reached, collision-free and the margin kept (an unreachable target comes back
      as its best compromise, never as a success); ``message``, ``case``, ``method``, ``seed``
    - ``reached`` (fitness ≤ ``reached_tol``); ``residual_pairs`` (when not reached: the pairs
      carrying ≥ 1 % of f_pose, largest first, with their ``share``); ``active_joint_limits``
      (joint name, ``min``/``max``, q_deg); ``contacts`` (module pairs whose bounding spheres
      touch: gap < CONTACT_TOL_M, or overlap)
    """

    def compromise(self) -> str:
        """How the target is missed, for a sentence about this answer: ``a best compromise
        (fitness F > tol; residual in a1 -> a4: 12.3 mm, 4.5 deg, ...)``, the pairs of
        :attr:`residual_pairs` (every pair when none carries a share), in mm and deg."""
        residual = {(p["from"], p["to"]) for p in self.residual_pairs}
        pairs = [p for p in self.pairs if (p["from"], p["to"]) in residual] or self.pairs
        return (
            f"a best compromise (fitness {self.fitness:.3e} > {self.reached_tol:g}; "
            "residual in "
            + ", ".join(
                f"{p['from']} -> {p['to']}: {p['position_error_m'] * 1e3:.1f} mm, "
                f"{p['attitude_error_deg']:.1f} deg"
                for p in pairs
            )
            + ")"
        )

    def to_json_dict(self) -> dict:
        """The ``smsrs-plan ik --json`` object: degrees and metres, joint-vector order (docs/design.md)."""
        return {
            "case": self.case,
            "method": self.method,
            "seed": self.seed,
            "error_kind": self.error_kind,
            "joint_names": list(self.joint_names),
            "q_deg": [float(v) for v in np.degrees(self.q_rad)],
            "fitness": self.fitness,
            "f_pose": self.f_pose,
            "f_ca": self.f_ca,
            "collision_free": self.collision_free,
            "min_clearance_m": self.min_clearance_m,
            "closest_pair": list(self.closest_pair),
            "clearance_margin_m": self.clearance_margin_m,
            "margin_kept": self.margin_kept,
            "pairs": self.pairs,
            "evaluations": int(self.evaluations),
            "ipopt_iterations": int(self.ipopt_iterations),
            "timing_s": dict(self.timing_s),
            "success": self.success,
            "message": self.message,
            "reached": self.reached,
            "reached_tol": self.reached_tol,
            "residual_pairs": self.residual_pairs,
            "active_joint_limits": self.active_joint_limits,
            "contacts": self.contacts,
        }


def check_options(
    *,
    method: str,
    seed,
    iterations,
    ftol,
    n_polish,
    n_starts,
    reached_tol,
    time_budget_s,
    global_options=None,
    ipopt_options=None,
) -> None:
    """TypeError / ValueError naming the first argument of :func:`solve_ik` that cannot be used.

    ``global_options``: None or a dict of keyword options the method's global algorithm takes
    (checked against its signature); ``ipopt_options``: None or IPOPT options, also checked by
    IPOPT itself (:func:`~smsrs_plan.ik.nlp.check_ipopt_options`)."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    bounds.check_option_dict(ipopt_options, "ipopt_options")
    if ipopt_options is not None:  # and by IPOPT itself: fast may never reach IPOPT
        from .nlp import check_ipopt_options
        from .polish import IPOPT_OPTIONS

        check_ipopt_options(ipopt_options, base=IPOPT_OPTIONS)
    stage = global_method(method)
    if global_options is not None and stage is None:
        raise TypeError(f"global_options: method {method!r} has no global stage")
    if stage is not None and global_options is not None:
        import inspect

        params = inspect.signature(stage.function).parameters.values()
        known = None  # a function that takes **options checks them itself
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            # its keyword options but those solve_ik sets itself
            set_here = {"iterations", "seed"}
            known = {p.name for p in params if p.kind == p.KEYWORD_ONLY} - set_here
        bounds.check_option_dict(global_options, "global_options", known=known)
    bounds.check_seed(seed)
    bounds.check_count(iterations, "iterations", maximum=bounds.MAX_ITERATIONS)
    bounds.check_count(n_polish, "n_polish", maximum=bounds.MAX_STARTS)
    bounds.check_count(n_starts, "n_starts", minimum=0, maximum=bounds.MAX_STARTS)
    bounds.check_real(ftol, "ftol", minimum=0.0)
    bounds.check_real(reached_tol, "reached_tol", minimum=0.0, strict_minimum=True)
    bounds.check_real(
        time_budget_s,
        "time_budget_s",
        minimum=0.0,
        strict_minimum=True,
        maximum=bounds.TIME_BUDGET_MAX_S,
        allow_none=True,
    )


def _as_case_and_chain(
    case: Case | str | os.PathLike, chain: Chain | str | os.PathLike | None
) -> tuple[Case, Chain]:
    if chain is not None:
        chain = as_chain(chain)
    if not isinstance(case, (Case, str, os.PathLike)):
        raise TypeError(
            f"case must be a Case, a case file or a bundled name, not {type(case).__name__}"
        )
    if not isinstance(case, Case):
        case = load_case(case, chain)
    return case, chain or load_chain(case.chain)


def _diverse_starts(
    xs: np.ndarray, fs: np.ndarray, first: np.ndarray, count: int, min_distance_rad: float
) -> list[np.ndarray]:
    """``first``, then the best of ``xs`` that differ from every chosen one by > min_distance."""
    chosen = [np.asarray(first, float)]
    for i in np.argsort(fs, kind="stable"):
        if len(chosen) >= count:
            break
        if not np.isfinite(fs[i]):
            continue
        if all(np.max(np.abs(xs[i] - c)) > min_distance_rad for c in chosen):
            chosen.append(xs[i])
    return chosen


def solve_ik(
    case: Case | str | os.PathLike,
    chain: Chain | str | os.PathLike | None = None,
    *,
    method: str = "fast",
    seed: int = 0,
    iterations: int = 1000,
    ftol: float = 1e-14,
    n_polish: int = 6,
    n_starts: int = 10,
    global_options: dict | None = None,
    ipopt_options: dict | None = None,
    reached_tol: float = REACHED_TOL,
    time_budget_s: float | None = None,
    compiled: bool | str | None = None,
    q0: np.ndarray | None = None,
    clearance_margin_m: float = 0.0,
) -> IKResult:
    """Solve the inverse kinematics of ``case`` on ``chain`` (default: the chain the case names).

    Parameters
    ----------
    method : one of :data:`METHODS`; default ``"fast"`` (the paper's pipeline is ``"shcp+ipopt"``).
    seed : every random choice derives from it; the same seed gives the same result.
    iterations : iterations of the global search (the paper uses 1000).
    ftol : once a polished point has a paper fitness ≤ ftol no further start is polished. The
        global stage spends all its ``iterations`` (as in the paper); to stop it early at a
        tolerance pass ``global_options={"ftol": ...}``.
    n_polish : with ``+ipopt``, how many diverse points of the final population are polished.
    n_starts : with ``+ipopt`` and ``ipopt``, how many uniform random starts are polished
        (after the population's points; skipped once a point reaches ftol).
    global_options : keyword options of the global algorithm (``smsrs_plan.search.shcp.shcp`` etc.).
    ipopt_options : IPOPT options updating ``polish.IPOPT_OPTIONS``.
    reached_tol : the result's ``reached`` is ``fitness <= reached_tol``.
    time_budget_s : wall time (seconds) after which no new stage or start begins, for every
        method: the global search stops at the end of its iteration, ``"fast"`` screens no new
        start, the polish takes no new start (the one running finishes, and at least one start
        is polished). A time-limited run depends on the machine's speed. ``"fast"`` ignores
        ``iterations``, ``n_polish``, ``n_starts`` and ``global_options``.
    compiled : evaluate the batched fitness (and ``fast``'s Levenberg-Marquardt residual) as
        compiled C (``model.fitness.build_fitness``; True compiles on first use, then caches on
        disk; ``"cached"`` uses a cached library only); default :func:`default_compiled`.
    q0 : an initial guess (joint angles, rad, joint-vector order), e.g. the answer of a previous
        solve or the current configuration: ``"fast"`` screens it first, ``"ipopt"`` and
        ``"<global>+ipopt"`` polish it first, a global method alone returns it if its search
        finds nothing better. A guess that already meets the task ends the solve at once.
    clearance_margin_m : the gap (m, ≥ 0) every pair of modules that the joints move relative to
        each other must keep; closer counts as a collision (``build_fitness``). Default 0, the
        paper's test (``smsrs-plan plan`` uses 5 mm).
    """
    choices: dict[str, Any] = {
        "method": method,
        "seed": seed,
        "iterations": iterations,
        "ftol": ftol,
        "n_polish": n_polish,
        "n_starts": n_starts,
        "reached_tol": reached_tol,
        "time_budget_s": time_budget_s,
        "global_options": global_options,
        "ipopt_options": ipopt_options,
    }
    check_options(**choices)  # before the fitness is built (which may compile)
    t_start = time.perf_counter()
    case, chain = _as_case_and_chain(case, chain)
    fitness = build_fitness(
        case,
        chain,
        compiled=default_compiled(method) if compiled is None else compiled,
        clearance_margin_m=clearance_margin_m,
    )
    return solve_fitness(fitness, **choices, q0=q0, _t_start=t_start)


def default_compiled(method: str) -> bool | str:
    """How :func:`solve_ik` evaluates the batched fitness (and ``fast``'s Levenberg-Marquardt
    residual) for ``method``: compiled C (True) for the global methods; for ``"fast"``
    :data:`~smsrs_plan.model.fitness.WHEN_CACHED`, compiled C if its library is already in the
    cache (a ``compiled=True`` run put it there) and the CasADi virtual machine otherwise, never
    running the compiler: fast evaluates about a thousand points and a few dozen residuals, which
    the VM does in milliseconds, while compiling a new task structure takes seconds (cached on
    disk afterwards; why: docs/design.md §5b); both give the same values bit for bit, so the
    answer is the same either way. ``"ipopt"``: the virtual machine (False)."""
    if method == "fast":
        return WHEN_CACHED
    return method != "ipopt"


def solve_fitness(
    fitness: Fitness,
    *,
    method: str = "fast",
    seed: int = 0,
    iterations: int = 1000,
    ftol: float = 1e-14,
    n_polish: int = 6,
    n_starts: int = 10,
    global_options: dict | None = None,
    ipopt_options: dict | None = None,
    reached_tol: float = REACHED_TOL,
    time_budget_s: float | None = None,
    q0: np.ndarray | None = None,
    _t_start: float | None = None,
) -> IKResult:
    """:func:`solve_ik` on a fitness already built (``model.fitness.build_fitness``): the same
    options, for a caller that uses the same fitness afterwards (the planner)."""
    check_options(
        method=method,
        seed=seed,
        iterations=iterations,
        ftol=ftol,
        n_polish=n_polish,
        n_starts=n_starts,
        reached_tol=reached_tol,
        time_budget_s=time_budget_s,
        global_options=global_options,
        ipopt_options=ipopt_options,
    )
    if q0 is not None:
        q0 = np.clip(
            bounds.check_q(q0, fitness.n_joints, "q0"), fitness.lower_rad, fitness.upper_rad
        )
    elif method == "ipopt" and n_starts == 0:
        raise ValueError(
            "n_starts must be at least 1 for method 'ipopt' without q0 (it has no other start)"
        )
    t_start = time.perf_counter() if _t_start is None else _t_start
    what = f"IK of {fitness.case.name} ({label(method)})"
    with progress(what):
        return _solve_fitness(
            fitness,
            method=method,
            seed=seed,
            iterations=iterations,
            ftol=ftol,
            n_polish=n_polish,
            n_starts=n_starts,
            global_options=global_options,
            ipopt_options=ipopt_options,
            reached_tol=reached_tol,
            time_budget_s=time_budget_s,
            q0=q0,
            t_start=t_start,
        )


def _solve_fitness(
    fitness: Fitness,
    *,
    method: str,
    seed: int,
    iterations: int,
    ftol: float,
    n_polish: int,
    n_starts: int,
    global_options: dict | None,
    ipopt_options: dict | None,
    reached_tol: float,
    time_budget_s: float | None,
    q0: np.ndarray | None,
    t_start: float,
) -> IKResult:
    deadline = None if time_budget_s is None else t_start + time_budget_s
    if method == "fast":
        return _solve_fast(
            fitness, seed, ftol, ipopt_options, reached_tol, time_budget_s, q0, t_start
        )
    global_name, _, polish_name = method.partition("+")
    history, evaluations = None, 0
    q, t_global = None, 0.0
    starts: list[np.ndarray] = []
    if global_name in GLOBAL_METHODS:
        with time_limit(None if deadline is None else deadline - time.perf_counter()):
            search = GLOBAL_METHODS[global_name].function(
                fitness.batch,
                fitness.lower_rad,
                fitness.upper_rad,
                iterations=iterations,
                seed=seed,
                **({"ftol": 0.0} | (global_options or {})),
            )
        q, history, evaluations = search.x, search.history, search.nfev
        t_global = time.perf_counter() - t_start
        if polish_name and q is not None:  # None: no finite value within its evaluation budget
            starts = _diverse_starts(search.population_x, search.population_f, q, n_polish, 0.05)
        elif q0 is not None and fitness(q0) < search.fun:
            q = q0  # the guess is better than anything the search found
    if polish_name or global_name == "ipopt":
        starts = _polish_starts(fitness, starts, q0, seed, n_starts)
    t_polish0 = time.perf_counter()
    q, stages, ipopt_iterations = _polish_best(fitness, starts, q, ftol, ipopt_options, deadline)
    t_polish = time.perf_counter() - t_polish0 if starts else 0.0
    if q is None:  # a global search given max_evaluations=0 (global_options) and no polish start
        raise ValueError(
            f"method {method!r} found no joint angles with a finite fitness "
            f"({evaluations} evaluations in the global search, {len(starts)} polish starts)"
        )
    return _result(
        fitness,
        q,
        method=method,
        seed=seed,
        evaluations=evaluations,
        ipopt_iterations=ipopt_iterations,
        history=history,
        polish_stages=stages,
        reached_tol=reached_tol,
        timing_s={"global": t_global, "polish": t_polish, "total": time.perf_counter() - t_start},
    )


def _solve_fast(
    fitness: Fitness,
    seed: int,
    ftol: float,
    ipopt_options: dict | None,
    reached_tol: float,
    time_budget_s: float | None,
    q0: np.ndarray | None,
    t_start: float,
) -> IKResult:
    """Method ``fast``: :func:`~smsrs_plan.ik.multistart.multistart`."""
    fast = multistart(
        fitness,
        seed=seed,
        ftol=ftol,
        time_budget_s=time_budget_s,
        ipopt_options=ipopt_options,
        x0=q0,
    )
    return _result(
        fitness,
        fast.x,
        method="fast",
        seed=seed,
        evaluations=fitness.evaluations,
        ipopt_iterations=fast.ipopt_iterations,
        history={"screen": fast.screen},
        polish_stages=fast.polish_stages,
        reached_tol=reached_tol,
        timing_s={
            "global": fast.timing_s["screen"],
            "polish": fast.timing_s["polish"],
            "total": time.perf_counter() - t_start,
        },
    )


def _polish_starts(
    fitness: Fitness, starts: list[np.ndarray], q0: np.ndarray | None, seed: int, n_starts: int
) -> list[np.ndarray]:
    """The polish's starts: the guess ``q0``, the global search's diverse points ``starts``,
    then ``n_starts`` uniform random starts inside the joint limits (Eq. 20, their own seeded
    stream)."""
    rng = np.random.default_rng([seed, 1])
    lo, hi = fitness.lower_rad, fitness.upper_rad
    guess = [] if q0 is None else [q0]
    return guess + starts + [lo + (hi - lo) * rng.random(lo.size) for _ in range(n_starts)]


def _polish_best(
    fitness: Fitness,
    starts: list[np.ndarray],
    q: np.ndarray | None,
    ftol: float,
    ipopt_options: dict | None,
    deadline: float | None,
) -> tuple[np.ndarray | None, list, int]:
    """Polish ``starts`` in turn (no new one after ``deadline`` but the first; none after one
    reaches ``ftol``): the best of them and ``q`` (the global search's answer, or None), the
    polish stages and the IPOPT iterations."""
    stages, ipopt_iterations = [], 0
    best_f = fitness(q) if q is not None else math.inf
    for k, x0 in enumerate(starts):
        if deadline is not None and k > 0 and time.perf_counter() > deadline:
            break
        res = polish(fitness, x0, ftol=ftol, ipopt_options=ipopt_options)
        stages.append(res.stages)
        ipopt_iterations += sum(s["iterations"] for s in res.stages)
        if res.fun < best_f:
            q, best_f = res.x, res.fun
        if best_f <= ftol:
            break
    return q, stages, ipopt_iterations


# what result_at carries over from the result of another configuration of the same solve
_CARRIED = (
    "method",
    "seed",
    "evaluations",
    "ipopt_iterations",
    "history",
    "polish_stages",
    "timing_s",
)


def result_at(
    fitness: Fitness,
    q_rad: np.ndarray,
    *,
    reached_tol: float | None = None,
    base: IKResult | None = None,
    **extra,
) -> IKResult:
    """The IKResult of joint angles ``q_rad`` (rad) for ``fitness``'s task: fitness, per-pair
    errors, clearance, reached, success, message, all computed at ``q_rad``.

    ``base``: an IKResult of the same solve whose method, seed, evaluations, IPOPT iterations,
    history, polish stages, timing and reached_tol are carried over; ``extra`` fields replace
    them. For a solution chosen after :func:`solve_ik` (e.g. the nearest of equally good ones).
    """
    carried = {k: base[k] for k in _CARRIED if k in base} if base is not None else {}
    if reached_tol is None:
        reached_tol = base.reached_tol if base is not None else REACHED_TOL
    return _result(fitness, q_rad, reached_tol=reached_tol, **{**carried, **extra})


def _result(fitness: Fitness, q: np.ndarray, *, reached_tol: float, **extra) -> IKResult:
    f, f_pose, f_ca = fitness.terms(q)
    clearance = fitness.clearances_m(q)
    collision_free = bool(np.all(clearance > 0))
    counted = fitness.model.kin.counted_pairs
    k_min = int(counted[np.argmin(clearance[counted])])
    i_min, j_min = fitness.model.module_pairs[k_min]
    margin = fitness.clearance_margin_m
    margin_kept = bool(clearance[k_min] >= margin) if margin > 0 else collision_free
    finite = bool(np.isfinite(f))
    reached = bool(finite and f <= reached_tol)
    pairs = pair_errors(fitness, q)
    residual = (
        []
        if reached or f_pose <= 0
        else sorted(
            (
                {
                    "from": p["from"],
                    "to": p["to"],
                    "fitness": p["fitness"],
                    "share": p["fitness"] / f_pose,
                }
                for p in pairs
                if p["fitness"] >= RESIDUAL_SHARE * f_pose
            ),
            key=lambda p: -p["fitness"],
        )
    )
    names = fitness.chain.module_names
    if not collision_free:
        message = "no collision-free configuration found: modules overlap"
    elif not margin_kept:
        message = (
            f"collision-free, but {names[i_min]} and {names[j_min]} are "
            f"{clearance[k_min] * 1e3:.3f} mm apart, closer than the "
            f"{margin * 1e3:g} mm margin"
        )
    else:
        message = "collision-free solution found"
    if not reached:
        where = ", ".join(p["from"] + " -> " + p["to"] for p in residual) or "the collision penalty"
        message += (
            f"; target not reached (fitness {f:.3e} > {reached_tol:g}): best compromise, "
            f"residual in {where}"
        )
    return IKResult(
        q_rad=np.asarray(q, float),
        joint_names=fitness.chain.joint_names,
        fitness=f,
        f_pose=f_pose,
        f_ca=f_ca,
        pairs=pairs,
        collision_free=collision_free,
        min_clearance_m=float(clearance[k_min]),
        closest_pair=[names[i_min], names[j_min]],
        clearance_margin_m=margin,
        margin_kept=margin_kept,
        success=collision_free and margin_kept and reached,
        message=message,
        case=fitness.case.name,
        error_kind=fitness.case.error,
        reached=reached,
        reached_tol=reached_tol,
        residual_pairs=residual,
        active_joint_limits=_active_joint_limits(fitness.chain, q),
        contacts=_contacts(fitness, clearance),
        **extra,
    )


def _active_joint_limits(chain: Chain, q: np.ndarray) -> list[dict]:
    """Joints within AT_LIMIT_TOL_RAD of a limit: name, which limit, angle in degrees."""
    q = np.asarray(q, dtype=float)
    at_min = np.abs(q - chain.q_min_rad) <= AT_LIMIT_TOL_RAD
    at_max = np.abs(q - chain.q_max_rad) <= AT_LIMIT_TOL_RAD
    out = []
    for k in np.flatnonzero(at_min | at_max):  # usually none: no Python loop over the joints
        for bound, hit in (("min", at_min[k]), ("max", at_max[k])):
            if hit:
                out.append(
                    {"joint": chain.joint_names[k], "limit": bound, "q_deg": math.degrees(q[k])}
                )
    return out


def _contacts(fitness: Fitness, clearance_m: np.ndarray) -> list[dict]:
    """Module pairs whose bounding spheres touch (gap < CONTACT_TOL_M) or overlap."""
    names = fitness.chain.module_names
    pairs = fitness.model.module_pairs
    return [
        {"modules": [names[pairs[k][0]], names[pairs[k][1]]], "clearance_m": float(clearance_m[k])}
        for k in np.flatnonzero(clearance_m < CONTACT_TOL_M)
    ]


def describe(res: IKResult) -> str:
    """A readable table of an IK result: per pair errors, fitness, clearance, time."""
    unscored = {"attitude": "position", "position": "attitude"}.get(res.error_kind)
    mark = {k: " *" if k == unscored else "" for k in ("position", "attitude")}
    lines = [
        f"case {res.case} ({res.error_kind}), method {res.method}, seed {res.seed}",
        f"{'pair':<14}{'position error' + mark['position']:>18}"
        f"{'attitude error' + mark['attitude']:>18}",
        f"{'':<14}{'mm':>18}{'deg':>18}",
    ]
    for p in res.pairs:
        lines.append(
            f"{p['from'] + ' -> ' + p['to']:<14}{p['position_error_m'] * 1e3:>18.6g}"
            f"{p['attitude_error_deg']:>18.6g}"
        )
    if unscored:
        lines.append(
            f"* {unscored} errors are not scored in {'an' if res.error_kind[0] in 'aeiou' else 'a'}"
            f" {res.error_kind} task: they do not count in the fitness"
        )
    t = res.timing_s
    margin = (
        f", margin {res.clearance_margin_m * 1e3:g} mm {'kept' if res.margin_kept else 'NOT kept'}"
        if res.clearance_margin_m > 0
        else ""
    )
    lines += [
        f"fitness {res.fitness:.6e}  (f_pose {res.f_pose:.6e}: the {res.error_kind} errors "
        f"of Eq. 16; f_ca {res.f_ca:g}: the collision penalty of Eq. 18)",
        f"collision-free: {'yes' if res.collision_free else 'NO'}, min clearance "
        f"{res.min_clearance_m * 1e3:.3f} mm ({res.closest_pair[0]}-{res.closest_pair[1]}, "
        f"of the modules that move relative to each other){margin}",
        f"evaluations {res.evaluations}, IPOPT iterations {res.ipopt_iterations}",
        f"time {t['total']:.2f} s (global {t['global']:.2f} s, polish {t['polish']:.2f} s)",
        f"target reached: {'yes' if res.reached else 'NO'} "
        f"(fitness {'<=' if res.reached else '>'} {res.reached_tol:g})",
    ]
    if not res.reached:
        lines += [
            f"residual: {p['from']} -> {p['to']} {p['fitness']:.3e} ({p['share']:.0%})"
            for p in res.residual_pairs
        ]
    lines += [
        "active joint limits: "
        + (
            ", ".join(
                f"{a['joint']} at {a['limit']} ({a['q_deg']:g} deg)"
                for a in res.active_joint_limits
            )
            or "none"
        ),
        "modules in contact: "
        + (", ".join(f"{c['modules'][0]}-{c['modules'][1]}" for c in res.contacts) or "none"),
        res.message,
    ]
    return "\n".join(lines)
