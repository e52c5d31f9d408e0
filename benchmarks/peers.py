"""`fast` against Drake and pinocchio on the same random reachable targets, interleaved.

    .venv/bin/pip install -e ".[peers]"      # drake, pin (pinocchio); optional
    .venv/bin/python benchmarks/peers.py [--n 200] [--seed 0] [--sets a4-b4,base-a4-b4]
        [--starts 10] [--solvers fast,fast-compiled,...] [--json out/peers.json]

Targets: per set, ``--n`` uniform configurations inside the joint limits kept when collision-free
(as benchmarks/random_targets.py makes them); the poses of the set's modules there become the
task (kind pose): set ``a4-b4`` is the pose of b4 relative to a4, set ``base-a4-b4`` the poses
of a4 and b4 relative to the base (the project's task pairs of those modules).

Solvers, each in its own long-lived process (started, warmed up on one target, then fed the
targets), called one after the other per target in a shuffled order (seeded), so that the noise
of a shared machine hits all of them alike; each times its own solve, from the target poses to
joint angles, including building its problem:

- ``fast``: ``solve_ik(make_case(...), method="fast", seed=i)``, the default (its
  Levenberg-Marquardt residual and batched fitness as compiled C when their libraries are
  already in the cache, else the CasADi VM; it never compiles: ``compiled="cached"``);
  ``fast-vm``: the same with ``compiled=False`` (the CasADi VM: what the default does on a
  machine whose cache is empty); ``fast-compiled``: ``compiled=True`` (compiled C, built in the
  warm-up if not cached). All three give the same answers bit for bit;
- ``drake-snopt-costs``: Drake ``InverseKinematics``, SNOPT, relative position and orientation
  as costs (``AddPositionCost``, ``AddOrientationCost``) and the minimum-distance constraint
  (``AddMinimumDistanceLowerBoundConstraint``, sphere geometry of every module);
- ``drake-snopt-constraints``: the same with the task as constraints (``AddPositionConstraint``,
  ``AddOrientationConstraint`` with zero tolerance);
- ``pinocchio-dls``: pinocchio forward kinematics and frame Jacobians in a damped least-squares
  loop on the SE(3) log error of each pair (``log6``, ``Jlog6``), with a row per module pair
  closer than ``CLEARANCE_ACTIVE_M`` pushing it back out, joint limits by clipping.

The peers restart from a new seeded uniform start (up to ``--starts``) until their answer
passes their own check; ``fast`` does its own multistart. Every answer is re-checked here twice,
independently of the solver: by the project's paper fitness (``model.fitness``) and by a
plain-numpy forward kinematics of the chain written for this script (modified D-H, Eq. 3)
computing the same fitness, the joint limits and every module pair's sphere clearance. An answer
succeeds at a tolerance when both fitness values are at most it, it is inside the limits and
collision-free. Prints per set and solver: success at 1e-6 and 1e-10, median / p90 / p99 wall
time, median / p99 CPU time of the solver's process (steadier on a shared machine), and the
ratio of each solver's median and p99 to fast's, for both. A peer that cannot be imported is
reported as such and the rest run.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

SETS = {"a4-b4": ("a4", "b4"), "base-a4-b4": ("base", "a4", "b4")}
TOLS = (1e-6, 1e-10)
MARGIN_M = 1e-5  # the peers keep every pair at least this far apart
CLEARANCE_ACTIVE_M = 0.02  # pinocchio: pairs closer than this get a collision row


# --- the independent check: plain numpy, modified D-H (Eq. 3) -------------------------------


def _dh(alpha, a, theta, d):
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def numpy_module_poses(chain, q_rad) -> dict[str, np.ndarray]:
    """Pose of every module in the base frame, by plain numpy (not the project's CasADi model)."""
    frames, k = {}, 0
    for side, rows in (("a", chain.rows_a), ("b", chain.rows_b)):
        T = np.eye(4)
        link = [T]
        for row in rows:
            theta = row.theta_offset_rad + (0.0 if row.fixed else q_rad[k])
            k += 0 if row.fixed else 1
            T = T @ _dh(row.alpha_rad, row.a_m, theta, row.d_m)
            link.append(T)
        frames[side] = link
    return {
        m.name: (np.eye(4) if m.side == "base" else frames[m.side][m.link]) for m in chain.modules
    }


def numpy_check(chain, pairs, kind, q_rad) -> dict:
    """Paper fitness (Eqs. 5-9, 16), limits and sphere clearances of ``q_rad``, by plain numpy."""
    T = numpy_module_poses(chain, q_rad)
    f = 0.0
    for inner, outer, T_des in pairs:
        T_rel = np.linalg.solve(T[inner], T[outer])
        f_p = np.linalg.norm(T_rel[:3, 3] - T_des[:3, 3]) / np.linalg.norm(T_des[:3, 3])
        f_R = np.linalg.norm(T_rel[:3, :3] - T_des[:3, :3]) / np.linalg.norm(T_des[:3, :3])
        eps = 0.7 * math.exp(-f_R) + 0.3
        f += {"pose": eps * f_p + (1 - eps) * f_R, "position": f_p, "attitude": f_R}[kind]
    names = [m.name for m in chain.modules]
    radius = {m.name: m.radius_m for m in chain.modules}
    clearance = min(
        np.linalg.norm(T[a][:3, 3] - T[b][:3, 3]) - radius[a] - radius[b]
        for i, a in enumerate(names)
        for b in names[i + 1 :]
    )
    inside = bool(
        np.all(q_rad >= chain.q_min_rad - 1e-9) and np.all(q_rad <= chain.q_max_rad + 1e-9)
    )
    return {"fitness_numpy": float(f), "min_clearance_m": float(clearance), "within_limits": inside}


# --- targets ---------------------------------------------------------------------------------


def make_targets(chain, modules, n, seed):
    from random_targets import random_configuration

    from smsrs_plan import make_case, module_poses

    rng = np.random.default_rng([seed, 7])
    index = {m: i for i, m in enumerate(chain.module_names)}
    out = []
    for _ in range(n):
        q = random_configuration(chain, rng)
        T = module_poses(chain, q)
        targets = {m: T[index[m]] for m in modules}
        case = make_case(targets, "pose", chain=chain)
        pairs = [(p.inner, p.outer, p.T_desired) for p in case.pairs_on(chain)]
        out.append({"targets": targets, "pairs": pairs})
    return out


# --- solvers (each runs in its own process) --------------------------------------------------


class FastSolver:
    name = "fast"
    compiled = None  # the default: compiled C if cached, else the CasADi VM

    def __init__(self, chain, options):
        self.chain = chain

    def solve(self, target, seed):
        from smsrs_plan import make_case, solve_ik

        case = make_case(target["targets"], "pose", chain=self.chain)
        res = solve_ik(case, self.chain, method="fast", seed=seed, compiled=self.compiled)
        return res.q_rad, 1


class FastVM(FastSolver):
    name = "fast-vm"
    compiled = False  # the CasADi virtual machine, whatever the cache holds


class FastCompiled(FastSolver):
    name = "fast-compiled"
    compiled = True  # the LM residual/Jacobian as compiled C (built in the warm-up, cached)


class _DrakeBase:
    def __init__(self, chain, options):
        from pydrake.geometry import SceneGraph, Sphere  # noqa: F401
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
        from pydrake.multibody.tree import FixedOffsetFrame, RevoluteJoint, SpatialInertia
        from pydrake.solvers import SnoptSolver
        from pydrake.systems.framework import DiagramBuilder

        self.chain, self.starts = chain, options["starts"]
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
        world = plant.world_body()
        frames = {}
        k = 0
        for side, rows in (("a", chain.rows_a), ("b", chain.rows_b)):
            body, offset = world, np.eye(4)
            link = [(body, offset)]
            for r, row in enumerate(rows):
                if row.fixed:
                    offset = offset @ _dh(row.alpha_rad, row.a_m, row.theta_offset_rad, row.d_m)
                else:
                    X = offset @ _dh(row.alpha_rad, row.a_m, row.theta_offset_rad, row.d_m)
                    parent = plant.AddFrame(
                        FixedOffsetFrame(
                            f"{side}{r}_joint_frame", body.body_frame(), RigidTransform(X)
                        )
                    )
                    child = plant.AddRigidBody(
                        f"{side}{r}_link", SpatialInertia.SolidSphereWithMass(1.0, 0.1)
                    )
                    joint = plant.AddJoint(
                        RevoluteJoint(f"q{side}{k}", parent, child.body_frame(), [0.0, 0.0, 1.0])
                    )
                    joint.set_position_limits([row.q_min_rad], [row.q_max_rad])
                    body, offset = child, np.eye(4)
                    k += 1
                link.append((body, offset))
            frames[side] = link
        friction = CoulombFriction(0.5, 0.5)
        self.frame = {}
        for m in chain.modules:
            body, offset = (world, np.eye(4)) if m.side == "base" else frames[m.side][m.link]
            self.frame[m.name] = plant.AddFrame(
                FixedOffsetFrame(m.name, body.body_frame(), RigidTransform(offset))
            )
            plant.RegisterCollisionGeometry(
                body, RigidTransform(offset), Sphere(m.radius_m), m.name, friction
            )
        plant.Finalize()
        self.diagram = builder.Build()
        self.plant = plant
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyContextFromRoot(self.context)
        self.RigidTransform, self.RotationMatrix = RigidTransform, RotationMatrix
        self.solver = SnoptSolver()
        self.lo, self.hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        # the joint order of the plant is the order the joints were added: the project's order
        assert plant.num_positions() == chain.n_joints

    def solve(self, target, seed):
        from pydrake.multibody.inverse_kinematics import InverseKinematics
        from pydrake.solvers import SolverOptions

        rng = np.random.default_rng([seed, 11])
        options = SolverOptions()
        sid = self.solver.solver_id()
        options.SetOption(sid, "Major feasibility tolerance", 1e-12)
        options.SetOption(sid, "Major optimality tolerance", 1e-12)
        for start in range(1, self.starts + 1):  # noqa: B007 (returned after the loop)
            ik = InverseKinematics(self.plant, self.plant_context)
            for inner, outer, T_des in target["pairs"]:
                self.add_task(ik, self.frame[inner], self.frame[outer], T_des)
            ik.AddMinimumDistanceLowerBoundConstraint(MARGIN_M, 0.1)
            prog = ik.prog()
            q0 = self.lo + (self.hi - self.lo) * rng.random(self.lo.size)
            result = self.solver.Solve(prog, q0, options)
            # SNOPT may leave a joint a hair (beyond 1e-9 rad) outside its limits: clipped, as
            # the project clips its own IPOPT answers
            q = np.clip(result.GetSolution(ik.q()), self.lo, self.hi)
            if result.is_success() and self.own_check(target, q):
                break
        return q, start

    def own_check(self, target, q):
        self.plant.SetPositions(self.plant_context, q)
        for inner, outer, T_des in target["pairs"]:
            X = self.plant.CalcRelativeTransform(
                self.plant_context, self.frame[inner], self.frame[outer]
            )
            if np.max(np.abs(X.GetAsMatrix4() - T_des)) > 1e-6:  # what the orientation
                # constraint can give: it bounds 1 − cos θ, so θ ~ √tolerance
                return False
        return True


class DrakeCosts(_DrakeBase):
    name = "drake-snopt-costs"

    def add_task(self, ik, A, B, T_des):
        ik.AddPositionCost(A, T_des[:3, 3], B, np.zeros(3), np.eye(3))
        ik.AddOrientationCost(A, self.RotationMatrix(T_des[:3, :3]), B, self.RotationMatrix(), 1.0)


class DrakeConstraints(_DrakeBase):
    name = "drake-snopt-constraints"

    def add_task(self, ik, A, B, T_des):
        p = T_des[:3, 3]
        ik.AddPositionConstraint(B, np.zeros(3), A, p, p)
        ik.AddOrientationConstraint(
            A, self.RotationMatrix(T_des[:3, :3]), B, self.RotationMatrix(), 0.0
        )


class PinocchioDLS:
    name = "pinocchio-dls"

    def __init__(self, chain, options):
        import pinocchio as pin

        self.pin, self.chain, self.starts = pin, chain, options["starts"]
        model = pin.Model()
        frames = {}
        for side, rows in (("a", chain.rows_a), ("b", chain.rows_b)):
            joint, offset = 0, np.eye(4)
            link = [(joint, offset)]
            for r, row in enumerate(rows):
                X = offset @ _dh(row.alpha_rad, row.a_m, row.theta_offset_rad, row.d_m)
                if row.fixed:
                    offset = X
                else:
                    joint = model.addJoint(
                        joint,
                        pin.JointModelRZ(),
                        pin.SE3(X[:3, :3], X[:3, 3]),
                        f"{side}{r}",
                        np.array([1e3]),
                        np.array([1e3]),
                        np.array([row.q_min_rad]),
                        np.array([row.q_max_rad]),
                    )
                    model.appendBodyToJoint(
                        joint, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity()
                    )
                    offset = np.eye(4)
                link.append((joint, offset))
            frames[side] = link
        self.fid = {}
        for m in chain.modules:
            joint, offset = (0, np.eye(4)) if m.side == "base" else frames[m.side][m.link]
            self.fid[m.name] = model.addFrame(
                pin.Frame(
                    m.name, joint, pin.SE3(offset[:3, :3], offset[:3, 3]), pin.FrameType.OP_FRAME
                )
            )
        self.model, self.data = model, model.createData()
        names = [m.name for m in chain.modules]
        self.radius = {m.name: m.radius_m for m in chain.modules}
        self.pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
        self.lo, self.hi = model.lowerPositionLimit, model.upperPositionLimit
        assert model.nq == chain.n_joints

    def solve(self, target, seed, max_iter=200, damping=1e-8):
        pin, model, data = self.pin, self.model, self.data
        rng = np.random.default_rng([seed, 13])
        des = [
            (self.fid[i], self.fid[o], pin.SE3(T[:3, :3], T[:3, 3])) for i, o, T in target["pairs"]
        ]
        LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for start in range(1, self.starts + 1):  # noqa: B007 (returned after the loop)
            q = self.lo + (self.hi - self.lo) * rng.random(model.nq)
            for _ in range(max_iter):
                pin.forwardKinematics(model, data, q)
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                errs, rows = [], []
                for fi, fo, M_des in des:
                    Mi, Mo = data.oMf[fi], data.oMf[fo]
                    M_err = M_des.actInv(Mi.actInv(Mo))  # M_des⁻¹ · (Mi⁻¹ Mo), in the outer frame
                    e = pin.log6(M_err).vector
                    Ji = pin.getFrameJacobian(model, data, fi, pin.ReferenceFrame.LOCAL)
                    Jo = pin.getFrameJacobian(model, data, fo, pin.ReferenceFrame.LOCAL)
                    J_rel = Jo - Mi.actInv(Mo).toActionMatrixInverse() @ Ji
                    errs.append(e)
                    rows.append(pin.Jlog6(M_err) @ J_rel)
                task_err = float(np.linalg.norm(np.concatenate(errs)))
                clear_rows, clear_err = [], []
                for a, b in self.pairs:
                    pa, pb = data.oMf[self.fid[a]].translation, data.oMf[self.fid[b]].translation
                    d = np.linalg.norm(pa - pb)
                    c = d - self.radius[a] - self.radius[b]
                    if c < CLEARANCE_ACTIVE_M:
                        n = (pa - pb) / d
                        Ja = pin.getFrameJacobian(model, data, self.fid[a], LWA)[:3]
                        Jb = pin.getFrameJacobian(model, data, self.fid[b], LWA)[:3]
                        clear_rows.append((n @ (Ja - Jb))[None, :])
                        clear_err.append(
                            [c - CLEARANCE_ACTIVE_M]
                        )  # push out to the active distance
                if task_err < 1e-13 and not clear_rows:
                    break
                J = np.vstack(rows + clear_rows)
                e = np.concatenate(errs + [np.array(v) for v in clear_err])
                v = -J.T @ np.linalg.solve(J @ J.T + damping * np.eye(J.shape[0]), e)
                q = np.clip(q + v, self.lo, self.hi)
            if task_err < 1e-10 and not clear_rows:
                break
        return q, start


SOLVERS = {
    "fast": FastSolver,
    "fast-vm": FastVM,
    "fast-compiled": FastCompiled,
    "drake-snopt-costs": DrakeCosts,
    "drake-snopt-constraints": DrakeConstraints,
    "pinocchio-dls": PinocchioDLS,
}


def _worker(name, options, conn):
    warnings.simplefilter("ignore")
    from smsrs_plan import load_chain

    try:
        solver = SOLVERS[name](load_chain(), options)
    except ImportError as err:
        conn.send(("unavailable", f"{type(err).__name__}: {err}"))
        return
    conn.send(("ready", None))
    while True:
        msg = conn.recv()
        if msg is None:
            return
        target, seed = msg
        t0, c0 = time.perf_counter(), time.process_time()
        q, starts = solver.solve(target, seed)
        conn.send(
            (time.perf_counter() - t0, time.process_time() - c0, np.asarray(q, float), starts)
        )


def percentile(t, p):
    return float(np.percentile(t, p)) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="targets per set (default 200)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sets", default=",".join(SETS))
    parser.add_argument("--solvers", default=",".join(SOLVERS))
    parser.add_argument("--starts", type=int, default=10, help="peers' restarts at most")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from smsrs_plan import load_chain, make_case
    from smsrs_plan.model.fitness import build_fitness

    chain = load_chain()
    print(f"machine: {describe_machine()}")
    options = {"starts": args.starts}
    ctx = mp.get_context("spawn")
    workers = {}
    for name in args.solvers.split(","):
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker, args=(name, options, child), daemon=True)
        proc.start()
        status, detail = parent.recv()
        if status == "unavailable":
            print(f"{name}: not installed here ({detail}); skipped (pip install -e '.[peers]')")
            proc.join()
            continue
        workers[name] = (proc, parent)
    from importlib import metadata

    versions = []
    for package in ("drake", "pin", "casadi"):
        try:
            versions.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{package} not installed")
    print("versions: " + ", ".join(versions))
    rng = np.random.default_rng([args.seed, 5])
    report = {"machine": describe_machine(), "sets": {}}
    for set_name in args.sets.split(","):
        modules = SETS[set_name]
        targets = make_targets(chain, modules, args.n + 1, args.seed)
        rows = {name: [] for name in workers}
        for i, target in enumerate(targets):
            order = list(workers)
            rng.shuffle(order)
            for name in order:
                workers[name][1].send((target, args.seed + i))
                wall, cpu, q, starts = workers[name][1].recv()
                if i == 0:
                    continue  # warm-up: every solver builds what it caches on this one
                case = make_case(target["targets"], "pose", chain=chain)
                fitness = build_fitness(case, chain, compiled=False)
                check = numpy_check(chain, target["pairs"], "pose", q)
                rows[name].append(
                    {
                        "wall_s": wall,
                        "cpu_s": cpu,
                        "starts": int(starts),
                        "fitness": fitness(q),
                        **check,
                    }
                )
        print(
            f"\nset {set_name} (pose of {', '.join(f'{a}->{b}' for a, b, _ in targets[0]['pairs'])}),"
            f" {args.n} targets, seed {args.seed}"
        )
        print(
            "| solver | success 1e-6 | success 1e-10 | wall median / p90 / p99 (ms) "
            "| CPU median / p99 (ms) | wall median, p99 / fast | CPU median, p99 / fast "
            "| worst fitness | starts (mean) |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        summary = {}
        for name, rs in rows.items():
            t = np.array([r["wall_s"] for r in rs])
            c = np.array([r["cpu_s"] for r in rs])
            ok = {
                tol: sum(
                    max(r["fitness"], r["fitness_numpy"]) <= tol
                    and r["min_clearance_m"] > 0
                    and r["within_limits"]
                    for r in rs
                )
                for tol in TOLS
            }
            summary[name] = {
                "median_ms": percentile(t, 50),
                "p90_ms": percentile(t, 90),
                "p99_ms": percentile(t, 99),
                "cpu_median_ms": percentile(c, 50),
                "cpu_p99_ms": percentile(c, 99),
                "success": {str(k): v for k, v in ok.items()},
                "worst_fitness": max(max(r["fitness"], r["fitness_numpy"]) for r in rs),
                "starts_mean": float(np.mean([r["starts"] for r in rs])),
            }
        base = summary.get("fast")
        for name, s in summary.items():
            ratio = (
                f"{s['median_ms'] / base['median_ms']:.2f}, {s['p99_ms'] / base['p99_ms']:.2f} | "
                f"{s['cpu_median_ms'] / base['cpu_median_ms']:.2f}, "
                f"{s['cpu_p99_ms'] / base['cpu_p99_ms']:.2f}"
                if base
                else "- | -"
            )
            print(
                f"| {name} | {s['success']['1e-06']}/{args.n} | {s['success']['1e-10']}/{args.n} "
                f"| {s['median_ms']:.1f} / {s['p90_ms']:.1f} / {s['p99_ms']:.1f} "
                f"| {s['cpu_median_ms']:.1f} / {s['cpu_p99_ms']:.1f} | {ratio} "
                f"| {s['worst_fitness']:.1e} | {s['starts_mean']:.2f} |"
            )
        report["sets"][set_name] = {"summary": summary, "rows": rows}
    for proc, conn in workers.values():
        conn.send(None)
        proc.join(timeout=10)
    print(f"\nmachine after: {describe_machine()}")
    if args.json:
        from smsrs_plan.writing import write_atomic

        write_atomic(args.json, json.dumps(report, indent=1, default=float))


if __name__ == "__main__":
    main()
