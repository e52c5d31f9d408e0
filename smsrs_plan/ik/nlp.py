"""The one IPOPT call of the project, and the pieces every IPOPT problem of the IK shares:
collision constraints, normalised task errors, which errors a task kind scores.

:func:`solve_nlp` is where every IPOPT problem (the IK's polish and nearest-solution stages, the
path optimisation, the base-attitude path) is solved: one call of the CasADi ``nlpsol``
function, its statistics read once, and a user's interrupt turned back into
``KeyboardInterrupt`` (IPOPT catches SIGINT itself and returns ``User_Requested_Stop``). One
solve runs at a time in a process (:data:`IPOPT_LOCK`): IPOPT's linear solver MUMPS is not
thread-safe (two polishes in two threads crashed the process in ``Function.call``; casadi#3456,
Ipopt#733), and a solver's statistics are those of its last call.

Every problem takes its symbols from one :class:`~smsrs_plan.model.fitness.SymbolicModel` (and
through it the chain's :mod:`~smsrs_plan.model.kinematics`); the targets are parameters, so a
problem is built once per chain, task structure and option set (``functools.lru_cache``).
"""

from __future__ import annotations

import functools
import re
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts, memory
from ..model.fitness import Fitness, SymbolicModel
from ..model.result import Result

memory.load_ipopt_blas()  # CasADi's OpenBLAS single-threaded, before an IPOPT plugin loads it

__all__ = [
    "CONVERGED",
    "CLEARANCE_MARGIN_M",
    "Problem",
    "collision_constraints",
    "scored_terms",
    "normalised_errors",
    "run_problem",
    "solve_nlp",
    "NLPSolution",
    "check_ipopt_options",
    "IPOPT_LOCK",
]

CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")  # IPOPT statuses of a solution
CLEARANCE_MARGIN_M = 1e-6  # the paper's test is strict (d > r_y + r_r): keep a hair of room
IPOPT_LOCK = threading.Lock()  # one IPOPT solve at a time in a process (module docstring)


@dataclass(frozen=True)
class Problem:
    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    n_extra: int  # epigraph variables after q


def collision_constraints(model: SymbolicModel) -> tuple[ca.SX, np.ndarray]:
    """Squared distances of the module pairs the joints can move relative to each other
    (``kinematics.moving``), and their lower bounds ``(r_y + r_r + margin + CLEARANCE_MARGIN_M)²``
    (``margin``: the model's ``clearance_margin_m``)."""
    keep = model.kin.moving.tolist()
    g = model.sq_distance[keep] if keep else ca.SX(0, 1)
    lb = (model.collision_distance[keep] + CLEARANCE_MARGIN_M) ** 2
    return g, lb


def scored_terms(kind: str) -> tuple[bool, bool]:
    """Which errors an error kind scores: (position, attitude)."""
    return kind in ("pose", "position"), kind in ("pose", "attitude")


@functools.lru_cache(maxsize=64)
def normalised_errors(model: SymbolicModel) -> ca.Function:
    n = len(model.pair_modules)
    ep = [ca.sqrt(model.sq_position[k]) / model.position_scale[k] for k in range(n)]
    eR = [ca.sqrt(model.sq_attitude[k]) / model.attitude_scale[k] for k in range(n)]
    return ca.Function(
        "normalised_errors", [model.q, model.target], [ca.vertcat(*ep), ca.vertcat(*eR)]
    )


class NLPSolution(Result):
    """What :func:`solve_nlp` returns: ``x`` (the solver's point, flat), ``fun`` (the objective
    there), ``status`` (IPOPT's return status), ``iterations``, ``success`` (IPOPT's own verdict)
    and ``message`` (the status)."""


def check_ipopt_options(options, *, base: dict | None = None, name: str = "ipopt_options") -> dict:
    """``options`` (IPOPT options a caller gives, over ``base``) checked by IPOPT itself: a dict
    of option names to values that IPOPT accepts, else TypeError / ValueError naming ``name``
    (CasADi would raise a RuntimeError inside a solve, or a method that never reaches IPOPT
    would take a misspelt option silently). Built on a one-variable problem, once per option
    set (the values' types: ``bounds.check_option_dict`` first)."""
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise TypeError(f"{name} must be a dict of IPOPT option names to values, not "
                        f"{type(options).__name__}")  # fmt: skip
    merged = {**(base or {}), **options, "print_level": 0, "sb": "yes"}
    message = _ipopt_refusal(tuple(sorted(merged.items())))
    if message:
        raise ValueError(f"{name}: IPOPT refuses them ({message})")
    return options


@functools.lru_cache(maxsize=32)
def _ipopt_refusal(options: tuple) -> str:
    """IPOPT's complaint about ``options`` (sorted items), or ''."""
    x = ca.SX.sym("x")
    try:
        ca.nlpsol(
            "check", "ipopt", {"x": x, "f": x * x}, {"ipopt": dict(options), "print_time": False}
        )
    except Exception as err:  # CasADi's RuntimeError, SWIG's TypeError for a value it cannot take
        text = " ".join(str(err).split())
        return re.split(r"\.(?:cpp|hpp):\d+: ", text)[-1][:200]  # CasADi's last word on it
    return ""


def solve_nlp(solver: ca.Function, **arguments) -> NLPSolution:
    """Call the nlpsol ``solver`` with ``arguments`` (``x0``, ``p``, ``lbx``, ``ubx``, ``lbg``,
    ``ubg``) and read its statistics. Raises KeyboardInterrupt when IPOPT stopped because the
    user interrupted it (Ctrl-C), so that an interrupt means the same in every stage: IPOPT's
    own handler says ``User_Requested_Stop``; CasADi, when the signal reached Python's handler
    inside a callback, ``NonIpopt_Exception_Thrown`` (the command line's handler recorded it:
    :func:`smsrs_plan.interrupts.check`). Holds :data:`IPOPT_LOCK` for the call and its
    statistics. MemoryError when memory runs out (:mod:`smsrs_plan.memory`)."""
    memory.prepare_ipopt()  # once: CasADi's OpenBLAS, whose failed allocation would spin
    with IPOPT_LOCK:
        sol = solver(**arguments)
        stats = solver.stats()
    interrupts.check()
    status = str(stats.get("return_status", "?"))
    if status == "User_Requested_Stop":
        raise KeyboardInterrupt
    if status == "Insufficient_Memory":
        raise MemoryError("out of memory: IPOPT returned Insufficient_Memory")
    return NLPSolution(
        x=np.array(sol["x"]).ravel(),
        fun=float(sol["f"]),
        status=status,
        iterations=int(stats.get("iter_count", 0)),
        success=bool(stats.get("success", False)),
        message=status,
    )


def run_problem(problem: Problem, fitness: Fitness, x0: np.ndarray) -> tuple[np.ndarray, dict]:
    """Solve ``problem`` from ``x0`` with ``fitness``'s targets; (joint angles clipped to the
    limits, rad; info with IPOPT ``status``, ``iterations`` and the ``objective`` reached)."""
    sol = solve_nlp(
        problem.solver,
        x0=x0,
        p=fitness.target,
        lbx=problem.lbx,
        ubx=problem.ubx,
        lbg=problem.lbg,
        ubg=problem.ubg,
    )
    q = np.clip(sol.x[: fitness.n_joints], fitness.lower_rad, fitness.upper_rad)
    return q, {"status": sol.status, "iterations": sol.iterations, "objective": sol.fun}
