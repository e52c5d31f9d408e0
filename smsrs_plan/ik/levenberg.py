"""Levenberg–Marquardt on the least-squares task residual with its exact Jacobian: the cheap
first try of every ``fast`` start (stage 0 of :mod:`smsrs_plan.ik.multistart`).

The residual is the one the IPOPT least-squares stage (:func:`smsrs_plan.ik.polish.least_squares`)
squares and sums, per task pair ``k`` and only the errors the task kind scores:
``(p_k − p̂_k)/‖p̂_k‖`` (3 numbers) and ``vec(R_k − R̂_k)/‖R̂_k‖_F`` (9), followed by one
collision row per module pair the joints can move, ``max(0, r_i + r_j + m + LM_CLEARANCE_M −
‖p_i − p_j‖)`` (metres, m the fitness's clearance margin; zero once the pair has that gap): the
zero-residual answer is then collision-free by construction (why these rows: docs/design.md
§5b). Each start runs first on the task rows alone (a cheaper step); only an answer that meets
the task with overlapping modules goes on from there with the collision rows. Its Jacobian comes
from CasADi's algorithmic differentiation of the one symbolic chain
(:mod:`smsrs_plan.model.kinematics`, through :class:`~smsrs_plan.model.fitness.SymbolicModel`);
the targets are a parameter, so the function is built once per chain and task structure and
called through a CasADi buffer (no conversion per call). It is compiled C
(:mod:`smsrs_plan.model.compiled`, cached on disk) when the fitness is compiled
(``solve_ik(..., compiled=True)``: built on first use) and, by ``fast``'s default
(``compiled="cached"``), when that library is already in the cache; otherwise it runs on the
CasADi virtual machine, with the same values bit for bit. The default never runs the compiler
(why: docs/design.md §5b).

Why not IPOPT for this step: on a reachable target the least-squares problem has a zero
residual and a Gauss–Newton step converges quadratically; an IPOPT solve pays its set-up, the
barrier and the collision constraints (the measured difference: docs/results.md, "Real-time
IK"). What this stage does *not* do is what IPOPT is kept for: its collisions are penalties, not
constraints, and it treats the joint limits only by projection, so its answer is taken only when
it meets the task to ``ftol`` by the paper fitness (then inside the limits and collision-free);
otherwise the IPOPT stages run. ``scipy.optimize.least_squares`` would do the same iteration,
at the cost of its import and of its per-call Python overhead (why not: docs/design.md §5b).

The iteration (Madsen, Nielsen & Tingleff, "Methods for non-linear least squares problems",
2004, sec. 3.2): solve ``(JᵀJ + μI) h = −Jᵀr`` (``μI``, not Marquardt's diagonal scaling: the
chain is redundant and columns of J can vanish); accept the step when the cost falls; update μ
from the gain ratio. Joint limits by projection: the step is clipped to the limits, and joints
at a limit that the step pushes outward are frozen for that step. Near a singular target (a
stretched chain on the workspace boundary) the damping keeps the steps finite, and the error
keeps falling geometrically (the Gauss–Newton rate on a rank-deficient residual), so the stage
keeps iterating while the cost falls to ``STALL_RATIO`` of what it was ``STALL_WINDOW`` accepted
steps before.
"""

from __future__ import annotations

import functools
import threading

import casadi as ca
import numpy as np

from ..model.compiled import WhenCached, compile_function
from ..model.fitness import WHEN_CACHED, Fitness, SymbolicModel, repeated
from .nlp import scored_terms

__all__ = [
    "residual_jacobian",
    "task_rows",
    "levenberg_marquardt",
    "LM_MAX_ITER",
    "STALL_RATIO",
    "LM_CLEARANCE_M",
]

LM_MAX_ITER = 400  # evaluations per start: regular reachable targets take 5-40, a singular
# one (the workspace boundary) up to a few hundred
STALL_RATIO = 0.5  # less than half the cost gone over STALL_WINDOW accepted steps: stalled
STALL_WINDOW = 4
LM_CLEARANCE_M = 1e-3  # the collision rows push every moving pair to at least this gap
COST_FLOOR = 1e-30  # rᵀr this low: the paper fitness is ~1e-15, below ftol (1e-14): stop


def _residual(model: SymbolicModel, collisions: bool = True) -> tuple[ca.SX, int]:
    """(residual, number of task rows): task rows first, then (``collisions``) one collision
    row per moving pair."""
    use_p, use_R = scored_terms(model.kind)
    parts = []
    for k in range(len(model.pair_modules)):
        if use_p:
            parts.append(model.p_error[k] / model.position_scale[k])
        if use_R:
            parts.append(ca.vec(model.R_relative[k] - model.R_desired[k]) / model.attitude_scale[k])
    task = ca.vertcat(*parts)
    keep = model.kin.moving.tolist()
    if not keep or not collisions:
        return task, task.numel()
    distance = ca.sqrt(model.sq_distance[keep])
    hinge = ca.fmax(0, model.collision_distance[keep] + LM_CLEARANCE_M - distance)  # + margin
    return ca.vertcat(task, hinge), task.numel()


@functools.lru_cache(maxsize=64)
def _vm_function(model: SymbolicModel, collisions: bool) -> ca.Function:
    r, _ = _residual(model, collisions)
    J = ca.densify(ca.jacobian(r, model.q))
    name = f"smsrs_lm_{len(model.pair_modules)}_{model.kind}{'_collisions' if collisions else ''}"
    return ca.Function(name, [model.q, model.target], [r, J], ["q_rad", "target"], ["r", "J"])


@functools.lru_cache(maxsize=64)
def _compiled_function(model: SymbolicModel, collisions: bool) -> ca.Function:
    return compile_function(_vm_function(model, collisions), index=True) or _vm_function(
        model, collisions
    )


@functools.lru_cache(maxsize=64)
def _when_cached(model: SymbolicModel, collisions: bool) -> WhenCached:
    return WhenCached(_vm_function(model, collisions))


def residual_jacobian(
    model: SymbolicModel, compiled: bool | str = True, collisions: bool = True
) -> ca.Function:
    """``(q_rad, target) → (r, J)``: the residual and its exact Jacobian (dense); the first
    :func:`task_rows` rows are the task's, the others the collision hinges (m).

    Compiled C when ``compiled`` and a compiler is there (else the CasADi virtual machine);
    ``compiled=WHEN_CACHED``: compiled C if its library is already cached and the structure is
    solved again (:func:`~smsrs_plan.model.fitness.repeated`), else the virtual machine (the
    same values bit for bit; no compiler run). The collision rows' function stays on the
    virtual machine there: about one solve in a hundred uses it, for a few steps, and looking
    for its library costs more than it saves (why: docs/design.md §5b)."""
    if compiled == WHEN_CACHED:
        if collisions or not repeated(model):
            return _vm_function(model, collisions)
        return _when_cached(model, collisions).function()
    return _compiled_function(model, collisions) if compiled else _vm_function(model, collisions)


def task_rows(model: SymbolicModel) -> int:
    """How many rows of :func:`residual_jacobian`'s residual are task errors."""
    return _residual(model)[1]


class _Evaluator:
    """Calls a ``(q, target) → (r, J)`` function through its buffer: no conversion per call.
    One per function and thread, shared by the tasks of its structure that thread solves
    (:func:`evaluator` sets the target)."""

    def __init__(self, fun: ca.Function):
        self.n = fun.size1_in(0)
        self.m = fun.size1_out(0)
        self.q = np.zeros(self.n)
        self.target = np.zeros(fun.nnz_in(1))
        self.r = np.zeros(self.m)
        self.J_T = np.zeros((self.n, self.m))  # CasADi stores column-major: J.T row-major
        buffer, self.run = fun.buffer()
        # ndarray.data is memoryview(array) (numpy's stubs give ndarray the buffer protocol only from
        # Python 3.12); casadi.pyi asks set_arg/set_res for a size in bytes too, which the runtime
        # reads from the memoryview (casadi's docstring: set_arg(0, memoryview(a))): call-arg ignored
        buffer.set_arg(0, self.q.data)  # type: ignore[call-arg]
        buffer.set_arg(1, self.target.data)  # type: ignore[call-arg]
        buffer.set_res(0, self.r.data)  # type: ignore[call-arg]
        buffer.set_res(1, self.J_T.reshape(-1).data)  # type: ignore[call-arg]
        self.buffer = buffer  # keep alive

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.q[:] = q
        self.run()
        return self.r.copy(), self.J_T.T.copy()


_EVALUATORS = threading.local()  # per thread: {function: _Evaluator} (the buffer is not shared)


def _evaluator(fun: ca.Function) -> _Evaluator:
    mine = _EVALUATORS.__dict__.setdefault("by_function", {})
    if fun not in mine:
        if len(mine) >= 64:  # as many as the functions' own caches keep
            del mine[next(iter(mine))]
        mine[fun] = _Evaluator(fun)
    return mine[fun]


def evaluator(fitness: Fitness, compiled: bool | str = True, collisions: bool = True) -> _Evaluator:
    """The residual/Jacobian evaluator of ``fitness``'s task: this thread's one of its function
    (kept), set to its target."""
    ev = _evaluator(residual_jacobian(fitness.model, compiled, collisions))
    ev.target[:] = fitness.target
    return ev


def levenberg_marquardt(
    fitness: Fitness,
    q0_rad: np.ndarray,
    *,
    max_iter: int = LM_MAX_ITER,
    compiled: bool | str = True,
    collisions: bool = True,
) -> tuple[np.ndarray, dict]:
    """Levenberg–Marquardt from ``q0_rad`` (clipped to the limits) on the least-squares residual
    (``collisions=False``: the task rows alone, a cheaper step).

    Returns ``(q_rad, info)``: info holds ``cost`` (the least-squares value ``rᵀr`` reached, the
    objective of :func:`~smsrs_plan.ik.polish.least_squares`), ``iterations`` (residual and
    Jacobian evaluations) and ``reason`` (``"floor"``, ``"stalled"``, ``"max_iter"``).
    Deterministic: no random choice.
    """
    lo, hi = fitness.lower_rad, fitness.upper_rad
    ev = evaluator(fitness, compiled, collisions)
    q = np.clip(np.asarray(q0_rad, dtype=float), lo, hi)
    r, J = ev(q)
    cost = float(r @ r)
    n = q.size
    eye = np.eye(n)
    A, g = J.T @ J, J.T @ r
    # μ = λ·rᵀr (Yamashita & Fukushima): the damping vanishes with the residual, faster than
    # JᵀJ does at a singular target, so Gauss-Newton's rate survives on the workspace boundary
    scale = max(float(np.max(np.diag(A))), 1e-12)
    lam = 1e-3 * scale / max(cost, 1e-300)
    nu = 2.0
    history = [cost]
    evaluations, reason = 1, "max_iter"
    # which joints sit at a limit: looked at again only when q moves (an accepted step)
    at_lo, at_hi = q <= lo, q >= hi
    bounded = bool(at_lo.any() or at_hi.any())
    for _ in range(max_iter):
        if cost <= COST_FLOOR:
            reason = "floor"
            break
        mu = lam * cost + 1e-14 * scale
        h = np.linalg.solve(A + mu * eye, -g)
        if bounded:
            # joints at a limit that the step pushes outward stay there for this step
            frozen = (at_lo & (h < 0)) | (at_hi & (h > 0))
            if frozen.any():
                free = ~frozen
                h = np.zeros(n)
                Af = A[np.ix_(free, free)]
                h[free] = np.linalg.solve(Af + mu * np.eye(Af.shape[0]), -g[free])
        q_new = np.minimum(np.maximum(q + h, lo), hi)  # np.clip, without its overhead
        step = q_new - q
        if not step.any():
            reason = "stalled"
            break
        r_new, J_new = ev(q_new)
        evaluations += 1
        cost_new = float(r_new @ r_new)
        predicted = -(2.0 * g @ step + step @ A @ step)  # decrease of rᵀr the linear model predicts
        if cost_new < cost:
            rho = (cost - cost_new) / predicted if predicted > 0 else 0.0
            q, r, J, cost = q_new, r_new, J_new, cost_new
            A, g = J.T @ J, J.T @ r
            at_lo, at_hi = q <= lo, q >= hi
            bounded = bool(at_lo.any() or at_hi.any())
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            history.append(cost)
            if (
                len(history) > STALL_WINDOW
                and cost > STALL_RATIO * history[-1 - STALL_WINDOW]
                and cost > COST_FLOOR
            ):
                reason = "stalled"
                break
        else:
            lam *= nu
            nu *= 2.0
            if lam * cost > 1e16 * max(float(np.max(np.diag(A))), 1.0):
                reason = "stalled"
                break
    return q, {"cost": cost, "iterations": evaluations, "reason": reason}
