"""The keep/target attitude problem (planning/attitude/problem.py) under four solvers, on the
free-floating benchmark's rows, interleaved in one run: the project's SQP with its library QP
(CasADi conic, DAQP), the same SQP with the former hand-written QP step (closed-form elimination
of the attitude rows and scipy's nnls on the dual, kept here as the reference), and CasADi's
``sqpmethod`` and ``feasiblesqpmethod`` on the same formulation.

    .venv/bin/python benchmarks/attitude_solvers.py [--pairs 40] [--large 6] [--detours 4]
        [--cases case1,case2,case3] [--solvers sqp+daqp,sqp+nnls,sqpmethod,feasiblesqpmethod]
        [--json out.json]

Per row (keep on every pair, target on the cases) and solver: success (benchmarks/
free_floating.py's check_new: end error <= 0.01 deg integrated again, certified, inside the
limits), the keep stage's planning time, the duration against the free motion. The looped
restarts of a failed attempt (smooth._LOOP_TRIES) are off here: the solvers are compared on
the base path's homotopy. The 60 s time limit of the attitude stage holds for all.
"""

from __future__ import annotations

import argparse
import functools
import json
import logging
import math
import sys
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import free_floating as ff  # noqa: E402
from detours import colliding_pairs  # noqa: E402
from machine import describe_machine  # noqa: E402

import smsrs_plan.planning.attitude.smooth as smooth  # noqa: E402
import smsrs_plan.planning.pipeline as pipeline  # noqa: E402
from smsrs_plan.model.rotations import rotvec_to_matrix  # noqa: E402
from smsrs_plan.planning.attitude.magnus import compile_attitude_model  # noqa: E402
from smsrs_plan.planning.attitude.problem import Iterate, min_clearance  # noqa: E402
from smsrs_plan.planning.attitude.solver import SQP, QPStep  # noqa: E402
from smsrs_plan.planning.pipeline import PlanningError, plan  # noqa: E402

log = logging.getLogger("smsrs_plan.attitude")
_PRINT = False
_RHO = 0.1  # the SQP's first damping (a share of the time Hessian's diagonal)


def nnls_qp_step(K, g, J, e, C, f, lo, hi, x, penalty=0.0) -> QPStep:
    """min ½δᵀKδ + gᵀδ  s.t.  Jδ = e,  Cδ ≥ f,  lo ≤ x + δ ≤ hi: the former step.

    The equality rows are eliminated in closed form; the inequalities through their dual, a
    non-negative least-squares problem (scipy's nnls) on the rows in play: the rows C, and the
    bounds the answer would violate (added until none is), with ridges where the rows are
    (nearly) dependent. It always answers, also when the rows admit no δ (``penalty`` unused)."""
    from scipy.linalg import cho_factor, cho_solve
    from scipy.optimize import nnls

    eye = np.eye(len(g))
    C_lin, b_lin = np.vstack([eye, -eye]), np.r_[lo, -hi]
    factor = cho_factor(K)

    def kinv(Y):
        return cho_solve(factor, Y)

    ZJ = kinv(J.T)
    SJJ = J @ ZJ
    # a ridge keeps the step finite where the path cannot turn the base about some axis
    SJJ = SJJ + 1e-12 * (np.trace(SJJ) + 1e-300) * np.eye(len(SJJ))
    kg = kinv(g)
    eta = np.linalg.solve(SJJ, e + J @ kg)
    d0 = -kg + ZJ @ eta
    scale = np.abs(b_lin) + 1e-3
    active = np.flatnonzero(C_lin @ (x + d0) - b_lin < 0.0)
    d, mu = d0, np.zeros(len(C))
    for _ in range(10):
        Ca = np.vstack([C, C_lin[active]])
        fa = np.r_[f, b_lin[active] - C_lin[active] @ x]
        if len(Ca) == 0:
            break
        qv = Ca @ d0 - fa
        if np.all(qv >= 0):
            d, mu = d0, np.zeros(len(Ca))
        else:
            ZC = kinv(Ca.T)
            SCJ = Ca @ ZJ
            T = np.linalg.solve(SJJ, SCJ.T)
            Q = Ca @ ZC - SCJ @ T
            Q = Q + 1e-10 * (np.trace(Q) / len(Q) + 1e-30) * np.eye(len(Q))
            L = np.linalg.cholesky(Q)
            mu, _ = nnls(L.T, -np.linalg.solve(L, qv), maxiter=50 * len(Q))
            d = d0 + ZC @ mu - ZJ @ (T @ mu)
            eta = eta - T @ mu
        add = np.setdiff1d(np.flatnonzero(C_lin @ (x + d) - b_lin < -1e-12 * scale), active)
        if add.size == 0:
            break
        active = np.union1d(active, add)
    return QPStep(d, eta, mu[: len(C)])


class _Fn(ca.Callback):
    """A CasADi function evaluated by Python: dense inputs and outputs of the given shapes and
    names; ``jacobian``: a factory of its Jacobian function, when CasADi asks for one."""

    def __init__(self, name, fn, shapes_in, shapes_out, names_in, names_out, jacobian=None):
        ca.Callback.__init__(self)
        self.fn, self.shapes_in, self.shapes_out = fn, shapes_in, shapes_out
        self.names_in, self.names_out, self.jac = names_in, names_out, jacobian
        self.keep: list = []  # the Jacobian callbacks must outlive CasADi's use of them
        self.construct(name, {})

    def get_n_in(self):
        return len(self.shapes_in)

    def get_n_out(self):
        return len(self.shapes_out)

    def get_name_in(self, i):
        return self.names_in[i]

    def get_name_out(self, i):
        return self.names_out[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(*self.shapes_in[i])

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(*self.shapes_out[i])

    def has_jacobian(self):
        return self.jac is not None

    def get_jacobian(self, name, inames, onames, opts):
        f = self.jac(name, inames, onames)
        self.keep.append(f)
        return f

    def eval(self, args):
        return self.fn(*[np.asarray(a) for a in args])


class _Deadline(Exception):
    pass


class _NoStart(Exception):
    pass


class NlpsolSolver:
    """CasADi's ``sqpmethod`` or ``feasiblesqpmethod`` (``method``) on the problem of the SQP,
    with its homotopy, Hessian model and rows: the goal is approached in stages, each an NLP
    whose attitude rows ask at most ``turn`` of the error (10 deg first, doubled after a stage
    that solves, halved after one that does not); objective the time surrogate with the Hessian
    model ``H_T + ρ W`` (ρ the SQP's first damping, fixed), the clearance rows in play at the
    stage's start (the same growing set: watched within the band, kept once seen), the joint
    limits as bounds; the polish is one NLP of least W-norm change under the same rows. The QP
    inside is DAQP, as the project's SQP has. Same interface as :class:`~.solver.SQP`."""

    def __init__(self, problem, *, turn_rad: float, method: str = "sqpmethod"):
        self.pb, self.turn0, self.method = problem, turn_rad, method
        self.nv = problem.x_base.size
        self.iterations = self.evaluations = 0
        self.history: list = []
        self._last: Iterate | None = None

    def _at(self, x) -> Iterate:
        x = np.asarray(x, float).ravel()
        if self._last is None or not np.array_equal(self._last.x, x):
            if time.perf_counter() > self._deadline:
                raise _Deadline
            self.evaluations += 1
            self._last = self.pb.evaluate(x)
        return self._last

    def _functions(self, k, q, x_ref, rho, polish: bool) -> dict:
        """The NLP's functions for the rows (k, q): objective, rows, derivatives, Hessian."""
        pb, nv, ng = self.pb, self.nv, 3 + k.size
        W = pb.W

        def obj(x):
            if polish:
                dx = x.ravel() - x_ref
                return 0.5 * float(dx @ W @ dx), W @ dx
            it = self._at(x)
            return it.T, it.gT

        def rows(x):
            it = self._at(x)
            return np.r_[it.r, it.c[k, q]], np.vstack([it.J, pb.clearance.jacobian(k, q, it.Gc)])

        def hess(x, p, lf, lg):
            H = W if polish else self._at(x).HT + rho * W
            return [float(lf.ravel()[0]) * H]

        X, P = (nv, 1), (0, 1)

        def jac_nlp(name, inames, onames):
            def fn(x, p, f, g):
                return [obj(x)[1][None, :], np.zeros((1, 0)), rows(x)[1], np.zeros((ng, 0))]

            return _Fn(name, fn, [X, P, (1, 1), (ng, 1)], [(1, nv), (1, 0), (ng, nv), (ng, 0)],
                       inames, onames)  # fmt: skip

        io = ["x", "p"]
        return {
            "nlp": _Fn(
                "nlp",
                lambda x, p: [obj(x)[0], rows(x)[0]],
                [X, P],
                [(1, 1), (ng, 1)],
                io,
                ["f", "g"],
                jacobian=jac_nlp,
            ),  # fmt: skip
            "jac_fg": _Fn(
                "nlp_jac_fg",
                lambda x, p: [obj(x)[0], obj(x)[1][None, :], *rows(x)],
                [X, P],
                [(1, 1), (1, nv), (ng, 1), (ng, nv)],
                io,
                ["f", "grad_f_x", "g", "jac_g_x"],
            ),  # fmt: skip
            "f": _Fn("nlp_f", lambda x, p: [obj(x)[0]], [X, P], [(1, 1)], io, ["f"]),
            "g": _Fn("nlp_g", lambda x, p: [rows(x)[0]], [X, P], [(ng, 1)], io, ["g"]),
            "grad_f": _Fn(
                "nlp_grad_f", lambda x, p: [obj(x)[1]], [X, P], [(nv, 1)], io, ["grad_f_x"]
            ),  # fmt: skip
            "jac_g": _Fn(
                "nlp_jac_g", lambda x, p: [rows(x)[1]], [X, P], [(ng, nv)], io, ["jac_g_x"]
            ),  # fmt: skip
            "hess_lag": _Fn(
                "nlp_hess_l",
                hess,
                [X, P, (1, 1), (ng, 1)],
                [(nv, nv)],
                ["x", "p", "lam_f", "lam_g"],
                ["hess_gamma_x_x"],
            ),  # fmt: skip
        }

    def _solve(self, x0, k, q, rho, polish: bool, max_iter: int):
        fns = self._functions(k, q, np.asarray(x0, float).copy(), rho, polish)
        quiet = {"print_header": _PRINT, "print_iteration": _PRINT, "print_status": False}
        opts = {
            **quiet, "print_time": False, "calc_lam_p": False, "error_on_fail": False,
            "qpsol": "daqp", "max_iter": max_iter, "hess_lag": fns["hess_lag"],
            "qpsol_options": {"error_on_fail": False, "daqp": {"primal_tol": 1e-9}},
            "tol_pr": 1e-10, "tol_du": 1e-4,
        }  # fmt: skip
        if self.method == "sqpmethod":
            opts.update(jac_fg=fns["jac_fg"], max_iter_ls=20, second_order_corrections=True)
        else:
            opts.update(f=fns["f"], g=fns["g"], grad_f=fns["grad_f"], jac_g=fns["jac_g"],
                        init_feasible=True)  # fmt: skip
        S = ca.nlpsol("attitude_nlp", self.method, fns["nlp"], opts)
        h = self.pb.clearance.h
        lbg = np.r_[np.zeros(3), np.full(k.size, h)]
        ubg = np.r_[np.zeros(3), np.full(k.size, np.inf)]
        try:
            sol = S(x0=x0, lbx=self.pb.lo, ubx=self.pb.hi, lbg=lbg, ubg=ubg)
        except RuntimeError:  # a callback raised: the deadline (or a failed evaluation)
            if time.perf_counter() > self._deadline:
                raise _Deadline from None
            return np.asarray(x0, float), False
        stats = S.stats()
        self.iterations += int(stats.get("iter_count", 0))
        if stats.get("return_status") == "No_Feasible_Initialization":
            raise _NoStart  # a stage starts where its attitude rows do not hold, by construction
        log.debug(f"{self.method}: {stats.get('return_status')} after {stats.get('iter_count')} "
                  f"iterations, {k.size} clearance rows, polish {polish}")  # fmt: skip
        return np.asarray(sol["x"]).ravel(), bool(stats.get("success", False))

    def run(self, x, *, tol_rad, optimise, max_iterations, deadline):
        pb, rows = self.pb, self.pb.clearance
        G = pb.G.copy()
        it = self._at_any(x)
        self._deadline = deadline
        try:
            rho = _RHO * float(np.max(np.diag(it.HT))) / float(np.max(np.diag(pb.W)))
            turn, start = (self.turn0 if optimise else math.pi), self.iterations
            while self.iterations - start < max_iterations:
                if it.r_norm <= tol_rad and min_clearance(it.c) >= rows.h - 1e-6:
                    return it, "converged"
                beta = min(1.0, turn / it.r_norm) if it.r_norm > 0 else 1.0
                pb.G = G @ rotvec_to_matrix((1.0 - beta) * it.r)  # the stage's goal
                self._last = None
                rows.watch(it.c, rows.band)
                k, q = rows.in_play(it.c)
                floor = min(rows.margin, min_clearance(it.c))
                x_new, solved = self._solve(it.x, k, q, rho, not optimise, 60)
                pb.G = G
                self._last = None
                new = self._at(x_new)
                ok = solved and min_clearance(new.c) >= floor
                self.history.append((not optimise, it.r_norm, new.r_norm, it.T, new.T,
                                     min_clearance(new.c), ok))  # fmt: skip
                rows.watch(new.c, rows.band / 2)
                if ok:
                    it, turn = new, min(2 * turn, math.pi)
                else:
                    turn /= 2
                    if turn < math.radians(0.01):
                        return it, "stalled"
            return it, "iterations"
        except _NoStart:  # feasiblesqpmethod needs a start that meets the rows
            pb.G = G
            self._last = None
            return self._at_any(it.x), "stalled"
        except _Deadline:  # the last stage solved is the answer
            pb.G = G
            self._last = None
            return self._at_any(it.x), "time"

    def _at_any(self, x) -> Iterate:
        self._deadline = math.inf
        return self._at(x)


SOLVERS = {
    "sqp+daqp": SQP,
    "sqp+nnls": functools.partial(SQP, qp=nnls_qp_step),
    "sqpmethod": functools.partial(NlpsolSolver, method="sqpmethod"),
    "feasiblesqpmethod": functools.partial(NlpsolSolver, method="feasiblesqpmethod"),
}


class _with_solver:
    """Within: the pipeline's smooth_attitude_path solves with ``solver``."""

    def __init__(self, solver):
        self.solver = solver

    def __enter__(self):
        self.saved = pipeline.smooth_attitude_path
        saved, solver = self.saved, self.solver
        pipeline.smooth_attitude_path = lambda *a, **k: saved(*a, solver=solver, **k)

    def __exit__(self, *exc):
        pipeline.smooth_attitude_path = self.saved


def _jobs(chain, args, folder: Path) -> list:
    """The free-floating benchmark's rows: current -> cases (keep, and target), random pairs,
    pairs turning more than 150 deg free, detours (as benchmarks/free_floating.py draws them)."""
    jobs = []
    for c in filter(None, args.cases.split(",")):
        jobs += [(f"current->{c}", "current", c, "keep"), (f"current->{c}", "current", c, "target")]
    states = ff.random_states(chain, 2 * args.pairs, args.seed)
    for k in range(args.pairs):
        s = ff.write_state(folder, f"s{k}", states[2 * k], "smsrs9")
        g = ff.write_state(folder, f"g{k}", states[2 * k + 1], "smsrs9")
        jobs.append((f"random {k + 1}", s, g, "keep"))
    for k, (q0, q1) in enumerate(ff.large_turn_pairs(chain, args.large, args.seed)):
        jobs.append((f"large {k + 1}", ff.write_state(folder, f"ls{k}", q0, "smsrs9"),
                     ff.write_state(folder, f"lg{k}", q1, "smsrs9"), "keep"))  # fmt: skip
    for k, (q0, q1, _) in enumerate(colliding_pairs(chain, args.detours, args.seed, 0.02)):
        jobs.append((f"detour {k + 1}", ff.write_state(folder, f"ds{k}", q0, "smsrs9"),
                     ff.write_state(folder, f"dg{k}", q1, "smsrs9"), "keep"))  # fmt: skip
    return jobs


def _row(chain, label, start, goal, mode, names) -> dict:
    row = {"pair": label, "mode": mode}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free = plan(start, goal, chain=chain, base_attitude="free")
        fl = free.free_floating
        row["free_turn_deg"] = ff.rotation_angle_deg(fl.R_start.T @ fl.R_final)
        row["free_duration_s"] = float(free.trajectory.duration_s)
        if mode == "keep":
            R_goal = fl.R_start
        else:
            R_goal, _ = ff.target_attitude(chain, free.goal.case, free.q_goal_rad)
        for name in names:
            t = time.perf_counter()
            try:
                with _with_solver(SOLVERS[name]):
                    res = plan(start, goal, chain=chain, base_attitude=mode)
                row[name] = ff.check_new(chain, res, R_goal)
            except PlanningError as err:
                row[name] = {"success": False, "message": str(err)}
            row[name]["wall_s"] = time.perf_counter() - t
    return row


def _fmt(row, names) -> str:
    out = f"{row['pair'] + ' ' + row['mode']:<22}{row['free_turn_deg']:>7.1f}"
    for name in names:
        r = row[name]
        if "planning_s" in r:
            ratio = r["duration_s"] / row["free_duration_s"]
            out += f" | {'ok' if r['success'] else 'NO':>2} {r['planning_s']:6.2f} {ratio:5.2f}"
        else:
            out += f" | -- {r['wall_s']:6.2f}   -- "
    return out


def _summary(rows, names) -> list[str]:
    lines = []
    for name in names:
        done = [r[name] | {"free": r["free_duration_s"]} for r in rows if "planning_s" in r[name]]
        ok = [r for r in done if r["success"]]
        line = f"{name}: {len(ok)}/{len(rows)} successes"
        if ok:
            t = [r["planning_s"] for r in ok]
            d = [r["duration_s"] / r["free"] for r in ok]
            line += (
                f"; planning time median {np.median(t):.2f} s, max {max(t):.2f} s; duration / "
                f"free median {np.median(d):.2f}, max {max(d):.2f}; largest end error "
                f"{max(r['error_deg'] for r in ok):.1e} deg"
            )
        failed = [r["pair"] + " " + r["mode"] for r in rows if not r[name]["success"]]
        if failed:
            line += "; failed: " + ", ".join(failed[:12]) + (" ..." if len(failed) > 12 else "")
        lines.append(line)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", default="case1,case2,case3")
    parser.add_argument("--large", type=int, default=6)
    parser.add_argument("--detours", type=int, default=4)
    parser.add_argument("--solvers", default=",".join(SOLVERS), help="comma-separated")
    parser.add_argument("--json")
    args = parser.parse_args()
    names = args.solvers.split(",")
    # the solvers on the base path's homotopy only (the looped restarts of a failed attempt are
    # the entry's, for small chains; none of these rows needs them with the SQP)
    smooth._LOOP_TRIES = 0
    chain = ff.load_chain("smsrs9")
    print(describe_machine(), flush=True)
    print(f"attitude model: {compile_attitude_model(chain, compile=True)}", flush=True)
    print(f"{'pair':<22}{'free':>7}" + "".join(f" | {n[:17]:<17}" for n in names), flush=True)
    print(f"{'':<22}{'turn°':>7}" + " | ok plan s x free" * len(names), flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, start, goal, mode in _jobs(chain, args, Path(tmp)):
            rows.append(_row(chain, label, start, goal, mode, names))
            print(_fmt(rows[-1], names), flush=True)
    for mode in ("keep", "target"):
        print(f"-- {mode}", flush=True)
        for line in _summary([r for r in rows if r["mode"] == mode], names):
            print(line, flush=True)
    print(f"-- all {len(rows)} rows", flush=True)
    for line in _summary(rows, names):
        print(line, flush=True)
    print(describe_machine(), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
