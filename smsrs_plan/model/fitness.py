"""The paper's fitness (Eqs. 5-9, 16, 18, 19) as one symbolic CasADi model of a chain and a task.

``f(q) = f_pose(q) + f_ca(q)``. For each relative pair (inner → outer, docs/design.md, "Tasks"):

- ``f_p = ‖p − p̂‖ / ‖p̂‖`` (Eq. 5) and ``f_R = ‖R − R̂‖_F / ‖R̂‖_F`` (Eq. 6), with the hatted
  quantities the desired relative pose (the paper prints its targets with hats),
- ``ε = 0.7·exp(−f_R) + 0.3`` (Eq. 8), ``f_pR = ε·f_p + (1 − ε)·f_R`` (Eq. 7), or ``f_p`` / ``f_R``
  alone for the ``position`` / ``attitude`` kinds (Eq. 9);

``f_pose`` is their sum (Eq. 16) and ``f_ca = Δ · (number of module pairs whose bounding spheres
overlap)`` (Eq. 18), a pair colliding when ``‖p_y − p_r‖ ≤ r_y + r_r``. With a clearance margin
``m`` (``build_fitness(..., clearance_margin_m=m)``, default 0: the paper's test) a pair that the
joints can move relative to each other (``kinematics.moving``) collides when
``‖p_y − p_r‖ ≤ r_y + r_r + m``: every solver that compares fitness values then keeps the margin.

The desired relative poses enter the CasADi functions as a parameter vector, so one model of a
chain and a pair structure serves every target.
"""

from __future__ import annotations

import functools
import math
import os
import threading
import weakref
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import bounds
from .bounds import check_q
from .cases import Case, Pair
from .chain import Chain, load_chain
from .compiled import WhenCached, compile_function
from .kinematics import Kinematics, PointCall, kinematics, module_poses

__all__ = [
    "COLLISION_PENALTY",
    "TARGET_SIZE",
    "WHEN_CACHED",
    "Fitness",
    "build_fitness",
    "SymbolicModel",
    "symbolic_model",
    "pose_weight",
    "attitude_weight",
    "pair_errors",
    "pair_terms",
    "target_vector",
    "default_threads",
]

COLLISION_PENALTY = 1e4  # Δ of Eq. (18), per colliding pair of modules
CHUNK = 32  # points per call of the compiled batch (one C loop; amortises the call overhead)
THREADS_ENV = "SMSRS_PLAN_THREADS"  # overrides the thread count of the batched fitness
MIN_THREADED = 512  # below this many points a batch runs on one thread (docs/design.md §5b)
TARGET_SIZE = 12  # per pair: desired R (9, row-major) and desired p (3)
WHEN_CACHED = "cached"  # compiled=WHEN_CACHED: compiled C if its library is cached, never compile


_SOLVES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # solves per SymbolicModel
_SOLVES_LOCK = threading.Lock()


def count_solve(model: SymbolicModel) -> int:
    """Count one more solve of ``model``'s task structure in this process; return the count."""
    with _SOLVES_LOCK:
        n = _SOLVES.get(model, 0) + 1
        _SOLVES[model] = n
    return n


def repeated(model: SymbolicModel) -> bool:
    """Whether ``model``'s task structure has been solved more than once in this process: from
    then on WHEN_CACHED looks for compiled libraries; a structure solved once, a command or a
    random task, stays on the virtual machine and never pays the look-up (why: docs/design.md
    §5b)."""
    return _SOLVES.get(model, 0) >= 2


@functools.cache
def _cpu_count() -> int:
    return os.cpu_count() or 1  # read once a process (it reads the system): docs/design.md §5b


def default_threads() -> int:
    """Threads of the batched fitness: ``$SMSRS_PLAN_THREADS``, else the machine's CPU count."""
    text = os.environ.get(THREADS_ENV, "")
    if text.strip():
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"{THREADS_ENV} must be a whole number, not {text!r}") from None
        if value < 1:
            raise ValueError(f"{THREADS_ENV} must be at least 1, not {value}")
        return value
    return _cpu_count()


def pose_weight(f_R):
    """ε of Eq. (8), ``0.7·exp(−f_R) + 0.3``: the weight of the position error in Eq. (7)."""
    return 0.7 * ca.exp(-f_R) + 0.3


def attitude_weight(f_R):
    """``1 − ε`` of Eq. (8), the weight of the attitude error in Eq. (7), written as
    ``0.7·(1 − exp(−f_R))``: the same value without the cancellation of ``1 − (0.7·e + 0.3)``
    near ``f_R = 0`` (where the polish's exact-position stage works)."""
    return 0.7 * (1 - ca.exp(-f_R))


@dataclass(frozen=True, eq=False)
class SymbolicModel:
    """Symbolic pieces of one chain + pair structure, built once and shared by every solver.

    ``kin`` is the chain's :class:`~smsrs_plan.model.kinematics.Kinematics` (``q``, frames,
    pair distances); ``target`` the desired relative poses (:data:`TARGET_SIZE` per pair). Per
    task pair ``k``: ``p_error[k] = p_k − p̂_k`` (m, in the inner module's frame),
    ``R_relative[k]`` / ``R_desired[k]``, ``sq_position[k] = ‖p_k − p̂_k‖²`` (m²),
    ``sq_attitude[k] = ‖R_k − R̂_k‖_F²``, ``position_scale[k] = ‖p̂_k‖`` (m),
    ``attitude_scale[k] = ‖R̂_k‖_F``. ``clearance_margin_m``: the gap (m) the moving pairs must
    keep; ``collision_distance``: per module pair the centre distance at or below which it
    counts as colliding, ``r_y + r_r`` (+ the margin for the moving pairs), metres.
    """

    kin: Kinematics
    pair_modules: tuple[tuple[int, int], ...]
    kind: str
    target: ca.SX
    p_error: list
    R_relative: list
    R_desired: list
    sq_position: list
    sq_attitude: list
    position_scale: list
    attitude_scale: list
    clearance_margin_m: float = 0.0

    @property
    def chain(self) -> Chain:
        return self.kin.chain

    @property
    def q(self) -> ca.SX:
        return self.kin.q

    @property
    def module_pairs(self) -> tuple[tuple[int, int], ...]:
        return self.kin.module_pairs

    @property
    def sq_distance(self) -> ca.SX:
        return self.kin.sq_distance

    @property
    def min_distance(self) -> np.ndarray:
        return self.kin.min_distance_m

    @functools.cached_property
    def collision_distance(self) -> np.ndarray:
        d = np.array(self.kin.min_distance_m, dtype=float)
        d[self.kin.moving] += self.clearance_margin_m
        return d

    def pair_fitness(self, f_p, f_R):
        """Eq. (7)-(9) for one pair, from its relative errors (works on SX, MX, floats)."""
        if self.kind == "position":
            return f_p
        if self.kind == "attitude":
            return f_R
        eps = pose_weight(f_R)
        return eps * f_p + (1 - eps) * f_R


@functools.lru_cache(maxsize=64)
def symbolic_model(
    chain: Chain,
    pair_modules: tuple[tuple[int, int], ...],
    kind: str,
    clearance_margin_m: float = 0.0,
) -> SymbolicModel:
    kin = kinematics(chain)
    target = ca.SX.sym("target", TARGET_SIZE * len(pair_modules))
    dp, R_rel, R_des_all, sq_p, sq_R, scale_p, scale_R = [], [], [], [], [], [], []
    for k, (i, j) in enumerate(pair_modules):
        R, p = kin.relative_pose(i, j)
        t = target[TARGET_SIZE * k : TARGET_SIZE * (k + 1)]
        R_des = ca.reshape(t[:9], 3, 3).T  # row-major in the vector
        p_des = t[9:12]
        dp.append(p - p_des)
        R_rel.append(R)
        R_des_all.append(R_des)
        sq_p.append(ca.sumsqr(p - p_des))
        sq_R.append(ca.sumsqr(R - R_des))
        scale_p.append(ca.norm_2(p_des))
        scale_R.append(ca.norm_fro(R_des))
    return SymbolicModel(
        kin,
        pair_modules,
        kind,
        target,
        dp,
        R_rel,
        R_des_all,
        sq_p,
        sq_R,
        scale_p,
        scale_R,
        float(clearance_margin_m),
    )


@functools.lru_cache(maxsize=64)
def _fitness_functions(model: SymbolicModel) -> tuple[ca.Function, ca.Function]:
    f_pairs = []
    for k in range(len(model.pair_modules)):
        f_p = ca.sqrt(model.sq_position[k]) / model.position_scale[k]
        f_R = ca.sqrt(model.sq_attitude[k]) / model.attitude_scale[k]
        f_pairs.append(model.pair_fitness(f_p, f_R))
    f_pose = ca.sum1(ca.vertcat(*f_pairs))
    collides = ca.if_else(model.sq_distance <= model.collision_distance**2, 1, 0)
    f_ca = COLLISION_PENALTY * ca.sum1(collides)
    full = ca.Function(
        "fitness",
        [model.q, model.target],
        [f_pose + f_ca, f_pose, f_ca],
        ["q_rad", "target"],
        ["f", "f_pose", "f_ca"],
    )
    scalar = ca.Function("f", [model.q, model.target], [f_pose + f_ca], ["q_rad", "target"], ["f"])
    return full, scalar


@functools.lru_cache(maxsize=64)
def _point_calls(model: SymbolicModel) -> tuple[PointCall, PointCall]:
    """The two fitness functions of :func:`_fitness_functions` through their buffers."""
    full, scalar = _fitness_functions(model)
    return PointCall(full), PointCall(scalar)


def target_vector(pairs: list[Pair]) -> np.ndarray:
    """The parameter vector of the desired relative poses (row-major R, then p, per pair)."""
    return np.concatenate([np.r_[p.T_desired[:3, :3].ravel(), p.T_desired[:3, 3]] for p in pairs])


@dataclass
class Fitness:
    """The paper fitness of one task on one chain, numeric side.

    ``fitness(q_rad)`` → f; ``fitness.batch(Q_rad)`` evaluates a population, shape (N, n_joints),
    in one CasADi call. ``evaluations`` counts every point evaluated through either.

    With ``compiled`` the batch runs as compiled C (:mod:`smsrs_plan.compiled`, chunks of
    :data:`CHUNK` points mapped over ``threads`` threads, default :func:`default_threads`); without a C compiler, or with
    ``compiled=False``, on the CasADi virtual machine. ``compiled=WHEN_CACHED``: compiled C when
    its library is already in the cache and the task structure is solved again
    (:func:`repeated`), else the virtual machine, never running the compiler
    (:class:`~smsrs_plan.model.compiled.WhenCached`). All give the same values. The mapped
    functions and their buffers are shared per model and batch size, each buffer used under its
    own lock, so ``batch`` may be called from several Python threads.
    """

    chain: Chain
    case: Case
    pairs: list[Pair]
    model: SymbolicModel
    target: np.ndarray
    evaluations: int = 0
    compiled: bool | str = True  # True, False or WHEN_CACHED
    threads: int = field(default_factory=default_threads)

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    @property
    def lower_rad(self) -> np.ndarray:
        return self.chain.q_min_rad

    @property
    def upper_rad(self) -> np.ndarray:
        return self.chain.q_max_rad

    @property
    def clearance_margin_m(self) -> float:
        """The gap (m) the pairs that move relative to each other must keep (0: the paper's)."""
        return self.model.clearance_margin_m

    def __call__(self, q_rad: np.ndarray) -> float:
        q = check_q(q_rad, self.n_joints)
        self.evaluations += 1
        return float(_point_calls(self.model)[1](q, self.target)[0][0])

    def terms(self, q_rad: np.ndarray) -> tuple[float, float, float]:
        """(f, f_pose, f_ca) at one point; not counted as an evaluation."""
        f, fp, fc = _point_calls(self.model)[0](check_q(q_rad, self.n_joints), self.target)
        return float(f[0]), float(fp[0]), float(fc[0])

    def batch(self, Q_rad: np.ndarray) -> np.ndarray:
        Q = check_q(Q_rad, self.n_joints, "Q_rad", batch=True, finite=False)
        n = Q.shape[0]
        self.evaluations += n
        if self.compiled == WHEN_CACHED:
            chunk = cached_chunk(self.model).compiled() if repeated(self.model) else None
        else:
            chunk = compiled_chunk(self.model) if self.compiled else None
        if chunk is None:
            return _evaluate(
                _mapped(self.model, n, self.threads), np.ascontiguousarray(Q), self.target, n
            )
        k = -(-n // CHUNK)
        padded = np.empty((k * CHUNK, Q.shape[1]))
        padded[:n], padded[n:] = Q, Q[0]
        return _evaluate(_mapped_chunks(chunk, k, self.threads), padded, self.target, k * CHUNK)[:n]

    def clearances_m(self, q_rad: np.ndarray) -> np.ndarray:
        """Surface gap of every module pair (``model.module_pairs`` order), metres; < 0 overlaps."""
        d2 = self.model.kin.sq_distance_call(check_q(q_rad, self.n_joints))[0]
        return np.sqrt(d2) - self.model.min_distance


def _evaluate(mapped: tuple, Q: np.ndarray, target: np.ndarray, n: int) -> np.ndarray:
    """Call a mapped fitness on the rows of C-contiguous ``Q`` in place (no DM conversion); the
    buffer is shared by every caller of that map, so it is set and run under its lock."""
    fun, buffer, run, lock = mapped
    out = np.empty(n)
    copies = fun.size2_in(1)  # the map's calls, each with its own copy of the target
    targets = np.ascontiguousarray(np.broadcast_to(target, (copies, target.size)), dtype=float)
    with lock:
        # ndarray.data: memoryview(array) (numpy's stubs give ndarray __buffer__ from Python 3.12)
        buffer.set_arg(0, Q.reshape(-1).data)  # rows of Q = columns of the 24 x n input
        buffer.set_arg(1, targets.reshape(-1).data)
        buffer.set_res(0, out.data)
        run()
    return out


@functools.lru_cache(maxsize=256)
def _mapped(model: SymbolicModel, n: int, threads: int) -> tuple:
    return _with_buffer(_fitness_functions(model)[1], n, threads, n)


def _chunk_function(model: SymbolicModel) -> ca.Function:
    return _fitness_functions(model)[1].map("smsrs_fitness_chunk", "serial", CHUNK, [1], [])


@functools.lru_cache(maxsize=64)
def compiled_chunk(model: SymbolicModel) -> ca.Function | None:
    """The fitness of CHUNK points (target shared) as compiled C, or None (no compiler)."""
    return compile_function(_chunk_function(model), index=True)


@functools.lru_cache(maxsize=64)
def cached_chunk(model: SymbolicModel) -> WhenCached:
    """The fitness of CHUNK points as compiled C when its library is cached (:class:`WhenCached`)."""
    return WhenCached(_chunk_function(model))


@functools.lru_cache(maxsize=256)
def _mapped_chunks(chunk: ca.Function, k: int, threads: int) -> tuple:
    return _with_buffer(chunk, k, threads, k * CHUNK)


def _with_buffer(fun: ca.Function, calls: int, threads: int, points: int) -> tuple:
    """``fun`` mapped over ``calls`` calls, threaded from MIN_THREADED points on, its buffer and
    the lock a caller holds while it uses the buffer."""
    if threads > 1 and points >= MIN_THREADED:
        mapped = fun.map(calls, "thread", threads)
    else:
        mapped = fun.map(calls, "serial")
    return (mapped, *mapped.buffer(), threading.Lock())


def build_fitness(
    case: Case,
    chain: Chain | None = None,
    *,
    compiled: bool | str = True,
    clearance_margin_m: float = 0.0,
) -> Fitness:
    """The fitness of ``case`` on ``chain`` (default: the chain the case names).

    ``compiled``: evaluate ``batch`` as compiled C (compiled on first use, then cached on disk);
    :data:`WHEN_CACHED`: compiled C only if already cached, else the CasADi virtual machine.
    ``clearance_margin_m``: the gap (m, ≥ 0) the pairs that move relative to each other must
    keep; closer counts as a collision in f_ca (see the module docstring). 0 is the paper's test.
    """
    bounds.check_real(
        clearance_margin_m,
        "clearance_margin_m",
        minimum=0.0,
        maximum=bounds.CLEARANCE_MARGIN_MAX_M,
    )
    if compiled not in (True, False, WHEN_CACHED):
        raise ValueError(f"compiled must be True, False or {WHEN_CACHED!r}, not {compiled!r}")
    chain = chain or load_chain(case.chain)
    pairs = case.pairs_on(chain)
    index = {name: i for i, name in enumerate(chain.module_names)}
    structure = tuple((index[p.inner], index[p.outer]) for p in pairs)
    model = symbolic_model(chain, structure, case.error, float(clearance_margin_m))
    return Fitness(chain, case, pairs, model, target_vector(pairs), compiled=compiled)


@functools.lru_cache(maxsize=64)
def _pair_terms_function(model: SymbolicModel) -> PointCall:
    terms = [
        model.pair_fitness(
            ca.sqrt(model.sq_position[k]) / model.position_scale[k],
            ca.sqrt(model.sq_attitude[k]) / model.attitude_scale[k],
        )
        for k in range(len(model.pair_modules))
    ]
    return PointCall(
        ca.Function("pair_terms", [model.q, model.target], [ca.densify(ca.vertcat(*terms))])
    )


def pair_terms(fitness: Fitness, q_rad: np.ndarray) -> np.ndarray:
    """Each task pair's term of f_pose (Eq. 7 or 9) at ``q_rad``, in ``fitness.pairs`` order."""
    q = np.asarray(q_rad, float).reshape(-1)
    if q.size != fitness.n_joints:
        raise ValueError(f"q_rad must have {fitness.n_joints} entries, not {q.size}")
    return _pair_terms_function(fitness.model)(q, fitness.target)[0]


def _norm(x: np.ndarray) -> float:
    """``np.linalg.norm(x)`` (2-norm, Frobenius for a matrix) as it computes it, ``√(x·x)`` of
    the flattened array, without its per-call overhead: the same value."""
    x = x.ravel(order="K")
    return math.sqrt(float(x.dot(x)))


def pair_errors(fitness: Fitness, q_rad: np.ndarray) -> list[dict]:
    """Per pair: position error (m, in the inner module's frame), attitude error (deg) and
    ``fitness``, the pair's term of f_pose (Eq. 7 or 9; they sum to f_pose, Eq. 16).

    The attitude error is the angle of the rotation between desired and estimated relative attitude.
    Reported for every error kind, whether or not the kind scores it.
    """
    T = module_poses(fitness.chain, q_rad)
    index = {name: i for i, name in enumerate(fitness.chain.module_names)}
    terms = pair_terms(fitness, q_rad)
    out = []
    for pair, term in zip(fitness.pairs, terms):
        T_rel = np.linalg.solve(T[index[pair.inner]], T[index[pair.outer]])
        dp = _norm(T_rel[:3, 3] - pair.T_desired[:3, 3])
        # ‖R̂ − R‖_F = 2·√2·sin(angle/2): accurate for tiny angles, unlike acos of the trace
        chord = _norm(T_rel[:3, :3] - pair.T_desired[:3, :3]) / (2.0 * math.sqrt(2.0))
        angle = math.degrees(2.0 * math.asin(min(1.0, chord)))
        out.append(
            {
                "from": pair.inner,
                "to": pair.outer,
                "position_error_m": dp,
                "attitude_error_deg": angle,
                "fitness": float(term),
            }
        )
    return out
