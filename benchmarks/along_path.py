"""Smooth paths timed along themselves (planning/along_path.py) against the straight motion and toppra.

    .venv/bin/python benchmarks/along_path.py [--pairs 10] [--seed 0] [--dt 0.1] [--attitude]
        [--json out.json]

For --pairs seeded random pairs of collision-free states of smsrs9 (uniform within +-60 deg per
joint, every pair of modules at least 1 cm apart) and for each of these path families between
them (amplitudes in degrees, harmonics drawn from --seed):

- straight: the straight segment (no harmonics)
- harm3: three sine harmonics on every joint, N(0, 3 deg)
- harm10: the same, N(0, 10 deg)
- loops: on three random joints only, 15 deg sin(pi s) on one and 15 deg sin(2 pi s) on the
  next (closed loops in pairs of joints: what turns a free-floating base at no net motion)
- bump: a local bump of 15 deg on three joints over s in 0.5 +- 0.08 (C4, straight elsewhere)
- spline: a clamped quintic B-spline with 12 control points, the straight segment's (at the
  Greville abscissae) moved by N(0, 5 deg) except the two at each end (so it starts and ends
  along the straight segment), bounds from the control points of its derivatives

each path is timed by `plan_along_path` with method "pieces" (the default) and "global", and
put beside two references on the same pair: the straight segment's phase-synchronised
rest-to-rest ruckig motion (`trajectory.plan_trajectory`, the free motion when the straight
segment is collision-free: `rest_to_rest_duration_s`), and, when installed (`pip install -e
".[peers]"`), toppra on the same path (velocity and acceleration limits only: toppra has no jerk
limit, so it is a bound of sorts, not a peer). Every timed answer is checked here,
independently of the module: the chain-rule joint rates at 20 times the sample rate and at
every switch of the profile of s, and the finite differences of the written samples, against
the chain's limits (the largest ratio is printed: <= 1 is within every limit); the planning
time is the wall time of `plan_along_path(..., check=False)`; the certified timed check
(`check_timed`, margin 5 mm) is timed on its own. With --attitude, the base attitude integrated
along the executed samples (cubic Hermite between them) is compared with a fine integration
along the path itself (8001 points).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine

from smsrs_plan import load_chain
from smsrs_plan.model.kinematics import pair_clearances_m
from smsrs_plan.planning.attitude.physics import base_poses, rotation_angle_deg
from smsrs_plan.planning.motion_check import check_timed
from smsrs_plan.planning.timing.along_path import joint_state, plan_along_path
from smsrs_plan.planning.timing.joint_path import HarmonicPath

FAMILIES = ("straight", "harm3", "harm10", "loops", "bump", "spline")


class BumpPath:
    """Straight segment plus ``c (1 − x²)⁵``, ``x = (s − centre)/width``, on ``|x| < 1`` (C⁴);
    the JointPath protocol with exact bounds up to order 5."""

    max_derivative_order = 5

    def __init__(self, q0, q1, c, centre=0.5, width=0.08):
        self.q_start_rad, self.q_goal_rad = np.asarray(q0, float), np.asarray(q1, float)
        self.c, self.centre, self.width = np.asarray(c, float), centre, width
        self.poly = np.polynomial.Polynomial([1.0, 0.0, -1.0]) ** 5
        self.peaks = []
        for order in range(6):
            d = self.poly.deriv(order)
            x = np.r_[-1.0, 1.0, [r.real for r in d.deriv().roots() if abs(r.imag) < 1e-12]]
            self.peaks.append(float(np.abs(d(x[np.abs(x) <= 1])).max()))

    def __call__(self, s, order=0):
        s = np.atleast_1d(np.asarray(s, float))
        x = (s - self.centre) / self.width
        bump = np.where(np.abs(x) < 1, self.poly.deriv(order)(x), 0.0) / self.width**order
        out = np.outer(bump, self.c)
        if order == 0:
            out += self.q_start_rad + np.outer(s, self.q_goal_rad - self.q_start_rad)
        elif order == 1:
            out += self.q_goal_rad - self.q_start_rad
        return out

    def derivative_bound(self, order):
        bound = self.peaks[order] / self.width**order * np.abs(self.c)
        if order == 0:
            return bound + np.maximum(np.abs(self.q_start_rad), np.abs(self.q_goal_rad))
        if order == 1:
            return bound + np.abs(self.q_goal_rad - self.q_start_rad)
        return bound


class QuinticSpline:
    """A clamped quintic B-spline ``q(s) = Σ P_i B_i(s)`` on uniform knots; derivative bounds
    from the control points of the derivative splines (convex hull), orders 0 to 5."""

    max_derivative_order = 5

    def __init__(self, P: np.ndarray) -> None:
        from scipy.interpolate import BSpline

        degree = 5
        interior = np.linspace(0.0, 1.0, len(P) - degree + 1)[1:-1]
        knots = np.r_[np.zeros(degree + 1), interior, np.ones(degree + 1)]
        self.spline = BSpline(knots, np.asarray(P, float), degree)
        self.q_start_rad, self.q_goal_rad = np.asarray(P[0], float), np.asarray(P[-1], float)
        self.bounds = [np.abs(P).max(axis=0)] + [
            np.abs(self.spline.derivative(o).c).max(axis=0) for o in range(1, degree + 1)
        ]

    @staticmethod
    def greville(n_control: int) -> np.ndarray:
        degree = 5
        interior = np.linspace(0.0, 1.0, n_control - degree + 1)[1:-1]
        knots = np.r_[np.zeros(degree + 1), interior, np.ones(degree + 1)]
        return np.array([knots[i + 1 : i + degree + 1].mean() for i in range(n_control)])

    def __call__(self, s, order=0):
        return self.spline(np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, 1.0), nu=order)

    def derivative_bound(self, order):
        return self.bounds[order]


def random_states(chain, count: int, seed: int, amplitude_deg: float = 60.0) -> list[np.ndarray]:
    rng = np.random.default_rng([seed, 99])
    lim = math.radians(amplitude_deg)
    out = []
    while len(out) < count:
        q = rng.uniform(np.maximum(chain.q_min_rad, -lim), np.minimum(chain.q_max_rad, lim))
        if pair_clearances_m(chain, q).min() > 0.01:
            out.append(q)
    return out


def make_path(family: str, q0: np.ndarray, q1: np.ndarray, rng: np.random.Generator):
    n = q0.size
    if family == "straight":
        return HarmonicPath(q0, q1, np.zeros((0, n)))
    if family in ("harm3", "harm10"):
        sigma = math.radians(3.0 if family == "harm3" else 10.0)
        return HarmonicPath(q0, q1, sigma * rng.standard_normal((3, n)))
    if family == "spline":
        g = QuinticSpline.greville(12)
        P = q0 + np.outer(g, q1 - q0)
        P[2:-2] += math.radians(5.0) * rng.standard_normal((8, n))
        return QuinticSpline(P)
    joints = rng.choice(n, 3, replace=False)
    if family == "loops":
        C = np.zeros((2, n))
        C[0, joints[0]] = C[1, joints[1]] = math.radians(15.0)
        C[0, joints[2]] = -math.radians(15.0)
        return HarmonicPath(q0, q1, C)
    c = np.zeros(n)
    c[joints] = math.radians(15.0) * np.array([1.0, -1.0, 1.0])
    return BumpPath(q0, q1, c)


def toppra_duration(path, chain) -> float | None:
    """toppra along the same path (velocity and acceleration limits; no jerk limit)."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    from toppra.interpolator import AbstractGeometricPath

    ta.setup_logging("WARNING")

    class Path_(AbstractGeometricPath):
        def __call__(self, x, order=0):
            out = path(np.atleast_1d(np.asarray(x, float)), order)
            return out[0] if np.ndim(x) == 0 else out

        @property
        def dof(self):
            return chain.n_joints

        @property
        def path_interval(self):
            return np.array([0.0, 1.0])

    v, a = chain.velocity_max_rad_s, chain.acceleration_max_rad_s2
    inst = algo.TOPPRA(
        [
            constraint.JointVelocityConstraint(np.c_[-v, v]),
            constraint.JointAccelerationConstraint(np.c_[-a, a]),
        ],
        Path_(),
        parametrizer="ParametrizeConstAccel",
        gridpoints=np.linspace(0.0, 1.0, 2001),
    )
    traj = inst.compute_trajectory()
    return None if traj is None else float(traj.duration)


def limit_ratio(path, res, chain) -> float:
    """The largest |rate| / limit over the chain-rule rates at 20x the sample rate and at every
    switch of the profile of s (and just before), and over the samples' finite differences."""
    v, a, j = chain.velocity_max_rad_s, chain.acceleration_max_rad_s2, chain.jerk_max_rad_s3
    if res.duration_s == 0:
        return 0.0
    switches = res.s_profile._t
    t = np.r_[
        np.linspace(0.0, res.duration_s, 20 * res.t_s.size),
        switches,
        np.maximum(switches - 1e-9, 0.0),
    ]
    _, V, A, J = joint_state(path, *res.s_profile(t))
    dt = np.diff(res.t_s)[:, None]
    ratios = [
        np.abs(V) / v,
        np.abs(A) / a,
        np.abs(J) / j,
        np.abs(res.qd_rad_s) / v,
        np.abs(res.qdd_rad_s2) / a,
        np.abs(res.qddd_rad_s3) / j,
        np.abs(np.diff(res.q_rad, axis=0)) / dt / v,
        np.abs(np.diff(res.qd_rad_s, axis=0)) / dt / a,
    ]
    return float(max(r.max() for r in ratios))


def attitude_error_deg(path, res, chain) -> float:
    fine = base_poses(chain, path(np.linspace(0.0, 1.0, 8001)))
    executed = base_poses(chain, res.q_rad, qd_rad_s=res.qd_rad_s, t_s=res.t_s)
    return rotation_angle_deg(fine.R[-1].T @ executed.R[-1])


def run_pair(label: str, q0, q1, chain, rng, args, with_toppra: bool) -> list[dict]:
    rows = []
    for family in FAMILIES:
        path = make_path(family, q0, q1, rng)
        row: dict = {"pair": label, "family": family}
        t = time.perf_counter()
        res = plan_along_path(path, chain, dt_s=args.dt, check=False)
        row["time_s"] = time.perf_counter() - t
        row["method"] = res.method
        row["duration_s"] = res.duration_s
        row["straight_s"] = res.rest_to_rest_duration_s
        t = time.perf_counter()
        glob = plan_along_path(path, chain, dt_s=args.dt, method="global", check=False)
        row["global_time_s"] = time.perf_counter() - t
        row["global_s"] = glob.duration_s
        row["limit_ratio"] = max(limit_ratio(path, res, chain), limit_ratio(path, glob, chain))
        row["toppra_s"] = toppra_duration(path, chain) if with_toppra else None
        t = time.perf_counter()
        chk = check_timed(
            chain,
            lambda x, res=res, path=path: joint_state(
                path, *res.s_profile(np.minimum(np.atleast_1d(x), res.duration_s))
            )[:2],
            res.duration_s,
            dt_s=args.dt,
            clearance_margin_m=0.005,
        )
        row["check_time_s"] = time.perf_counter() - t
        row["certified"] = bool(chk.success)
        row["within_joint_limits"] = bool(res.within_joint_limits)
        kinds = [p["binding"] for p in res.pieces]
        row["binding"] = max(set(kinds), key=kinds.count) if kinds else "-"
        if args.attitude:
            row["attitude_error_deg"] = attitude_error_deg(path, res, chain)
        rows.append(row)
        print(format_row(row), flush=True)
    return rows


def format_row(r: dict) -> str:
    tp = r["toppra_s"]
    by_tp = f"{r['duration_s'] / tp:.3f}" if tp else "-"
    glob_tp = f"{r['global_s'] / tp:.3f}" if tp else "-"
    att = f"{r['attitude_error_deg']:>9.1e}" if "attitude_error_deg" in r else f"{'-':>9}"
    return (
        f"{r['pair']:<10}{r['family']:<9}{r['duration_s']:>8.2f}{r['global_s']:>8.2f}"
        f"{r['straight_s']:>8.2f}{(f'{tp:.2f}' if tp else '-'):>8}"
        f"{r['duration_s'] / r['straight_s']:>8.3f}"
        f"{by_tp:>8}{glob_tp:>8}"
        f"{r['time_s'] * 1e3:>8.0f}{r['check_time_s'] * 1e3:>8.0f}"
        f"{r['limit_ratio']:>14.10f}{'yes' if r['certified'] else 'no':>6}"
        f"{att}  {r['binding']}"
    )


HEADER = (
    f"{'pair':<10}{'family':<9}{'pieces':>8}{'global':>8}{'straight':>8}{'toppra':>8}"
    f"{'/str':>8}{'/toppra':>8}{'glob/tp':>8}{'ms':>8}{'chk ms':>8}{'limit ratio':>14}"
    f"{'cert':>6}{'att err':>9}  binding"
)


def summary(rows: list[dict]) -> list[str]:
    out = []
    for family in FAMILIES:
        fr = [r for r in rows if r["family"] == family]
        if not fr:
            continue
        line = (
            f"{family:<9} {len(fr)} paths: pieces / straight rest-to-rest median "
            f"{statistics.median(r['duration_s'] / r['straight_s'] for r in fr):.3f} "
            f"(max {max(r['duration_s'] / r['straight_s'] for r in fr):.3f}); "
            f"pieces / global median {statistics.median(r['duration_s'] / r['global_s'] for r in fr):.3f}"
        )
        tp = [r for r in fr if r["toppra_s"]]
        if tp:
            line += (
                f"; pieces / toppra median "
                f"{statistics.median(r['duration_s'] / r['toppra_s'] for r in tp):.3f} "
                f"(max {max(r['duration_s'] / r['toppra_s'] for r in tp):.3f}), global / toppra "
                f"median {statistics.median(r['global_s'] / r['toppra_s'] for r in tp):.3f}"
            )
        out.append(line)
    times = [r["time_s"] for r in rows]
    out.append(
        f"all {len(rows)} paths: largest limit ratio {max(r['limit_ratio'] for r in rows):.10f} "
        f"(<= 1: within every limit); planning time median {statistics.median(times) * 1e3:.0f} ms"
        f" (max {max(times) * 1e3:.0f} ms), method 'global' median "
        f"{statistics.median(r['global_time_s'] for r in rows) * 1e3:.0f} ms; timed check median "
        f"{statistics.median(r['check_time_s'] for r in rows) * 1e3:.0f} ms, certified "
        f"{sum(r['certified'] for r in rows)}/{len(rows)} (margin 5 mm); fell back to 'global' "
        f"{sum(r['method'] != 'pieces' for r in rows)}; paths inside the joint limits "
        f"{sum(r['within_joint_limits'] for r in rows)}/{len(rows)}"
    )
    att = [r["attitude_error_deg"] for r in rows if "attitude_error_deg" in r]
    if att:
        out.append(
            f"base attitude along the samples vs along the path: median {statistics.median(att):.1e}"
            f" deg, max {max(att):.1e} deg"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dt", type=float, default=0.1)
    parser.add_argument("--attitude", action="store_true")
    parser.add_argument("--json")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    try:
        import toppra  # noqa: F401

        with_toppra = True
    except ImportError:
        with_toppra = False
    chain = load_chain("smsrs9")
    print(describe_machine(), flush=True)
    print(
        "durations in s (pieces: the default method; straight: rest-to-rest ruckig along the "
        "straight segment; toppra: velocity and acceleration limits only"
        + ("" if with_toppra else ", not installed")
        + "), planning and check times in ms",
        flush=True,
    )
    print(HEADER, flush=True)
    states = random_states(chain, 2 * args.pairs, args.seed)
    rng = np.random.default_rng([args.seed, 7])
    rows = []
    for k in range(args.pairs):
        rows += run_pair(
            f"random {k + 1}", states[2 * k], states[2 * k + 1], chain, rng, args, with_toppra
        )
    for line in summary(rows):
        print(line, flush=True)
    print(describe_machine(), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
