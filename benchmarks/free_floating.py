"""Free-floating reconfiguration: how far the base turns with `free`, and what `keep` costs, with
the smooth base-attitude path (planning/attitude/, timed by planning/along_path.py) beside
today's former route (free_floating.attitude_path: IPOPT over the knots of a piecewise straight
path, timed rest to rest), on the same pairs in one run.

    .venv/bin/python benchmarks/free_floating.py [--pairs 40] [--seed 0] [--old-pairs 0]
        [--large 6] [--detours 4] [--target] [--chain FILE] [--json out.json]
        [--bands 1,0.2] [--wheels 2:0.2,10:0.5] [--no-keep]

Pairs: current -> case1/case2/case3 (smsrs9 only; --cases), --pairs random pairs of collision-free
states (drawn from --seed, each state uniform within +-60 deg per joint, rejected until every pair
of modules keeps 10 mm), --large pairs whose straight free motion turns the base more than 150 deg
(states uniform in the joint limits, seeded, the straight segment certified), --detours pairs
whose straight segment collides (seeded, as benchmarks/detours.py draws them; the free plan is an
OMPL detour). Each pair is planned with `plan()` free and with base_attitude keep (and target for
the cases with --target), and with today's route for the first --old-pairs pairs (minutes each).

Per row: the base attitude change with free; the keep motion's final attitude error, integrated
again here along the executed trajectory's samples and rates (base_poses, 8 substeps); the
planning time of the keep stage (in-process, figures excluded: the smooth path and its timing,
`timing_s["attitude"]`) and of today's (its IPOPT path and rest-to-rest trajectory); keep/free
duration (the executed trajectories) for the new and today's; whether the new motion is
non-stop (the path parameter's speed stays above zero between the ends); and success: end error
<= 0.01 deg, the executed motion certified collision-free by its timed check with the plan's
margin, the smooth path certified again here (check_timed with s as its time) and inside the
joint limits at every s (its control points are), and every sample inside the limits.

With --bands (default 1: degrees), every keep row is planned with --base-attitude hold at each
band too: the largest excursion of the base from its start attitude, certified over the path
(hold's own certify_band) and re-integrated here along the executed samples (base_poses, 8
substeps), the end error, the planning time of the attitude stage (wall and processor time:
the machine may be loaded) and hold/free duration; keep's largest excursion is put beside. With
--wheels (e.g. 2:0.2,10:0.5: momentum N m s : torque N m), the same pair on the chain with those
reaction wheels (attitude_control), hold: their peak momentum and torque and the duration.

The first plan of a new chain compiles the attitude model to C (minutes, once per machine: the
cache of model/compiled.py) when --compile is given; without it the CasADi VM runs until the
library is cached. The compilation is excluded from the planning times (warm-up).
"""

import argparse
import json
import math
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from detours import colliding_pairs  # noqa: E402
from former_attitude import attitude_path  # noqa: E402
from machine import describe_machine  # noqa: E402

from smsrs_plan import load_chain  # noqa: E402
from smsrs_plan.model.kinematics import pair_clearances_m  # noqa: E402
from smsrs_plan.planning.attitude.magnus import compile_attitude_model  # noqa: E402
from smsrs_plan.planning.attitude.physics import (  # noqa: E402
    base_poses,
    free_floating_report,
    rotation_angle_deg,
    target_attitude,
)
from smsrs_plan.planning.attitude.smooth import certify_spline  # noqa: E402
from smsrs_plan.planning.motion_check import check_path, check_segment  # noqa: E402
from smsrs_plan.planning.pipeline import PlanningError, plan  # noqa: E402
from smsrs_plan.planning.timing.trajectory import plan_trajectory  # noqa: E402

TOL_DEG = 0.01
ROOT = Path(__file__).resolve().parents[1]


def random_states(chain, count: int, seed: int, amplitude_deg: float = 60.0) -> list[np.ndarray]:
    rng = np.random.default_rng([seed, 99])
    lim = math.radians(amplitude_deg)
    out = []
    while len(out) < count:
        q = rng.uniform(np.maximum(chain.q_min_rad, -lim), np.minimum(chain.q_max_rad, lim))
        if pair_clearances_m(chain, q).min() > 0.01:
            out.append(q)
    return out


def large_turn_pairs(chain, count: int, seed: int, turn_deg: float = 150.0, margin_m=0.005):
    """Pairs of states uniform in the joint limits whose straight segment is certified and turns
    the base by more than ``turn_deg`` (free)."""
    rng = np.random.default_rng([seed, 150])
    lo, hi = chain.q_min_rad, chain.q_max_rad
    s = np.linspace(0.0, 1.0, 201)[:, None]
    out = []
    while len(out) < count:
        q0, q1 = lo + (hi - lo) * rng.random(lo.size), lo + (hi - lo) * rng.random(lo.size)
        if min(pair_clearances_m(chain, q0).min(), pair_clearances_m(chain, q1).min()) < 0.02:
            continue
        if rotation_angle_deg(base_poses(chain, q0 + s * (q1 - q0)).R[-1]) <= turn_deg:
            continue
        if check_segment(chain, q0, q1, clearance_margin_m=margin_m).success:
            out.append((q0, q1))
    return out


def repeated_chain(folder: Path, modules: int) -> Path:
    """smsrs9 with each side's assembly repeated: ``modules`` = 2·k + 1 modules, k per side
    (the rows, limits, masses and radii of smsrs9), written as JSON in ``folder``."""
    import tomllib

    per_side = (modules - 1) // 2
    if modules != 2 * per_side + 1 or per_side < 1:
        raise SystemExit("--modules must be odd and at least 3")
    root = Path(__file__).resolve().parents[1]
    doc = tomllib.loads((root / "cases" / "smsrs9.toml").read_text())
    rows_a, rows_b = doc["side_a"][:3], doc["side_b"]
    doc["side_a"] = [dict(r) for _ in range(per_side) for r in rows_a]
    doc["side_b"] = [dict(rows_b[0])] + [dict(r) for _ in range(per_side) for r in rows_b[1:4]]
    proto = {m["side"]: m for m in doc["modules"]}
    mods = [proto["base"]]
    for k in range(1, per_side + 1):
        mods.append({**proto["a"], "name": f"a{k}", "link": 3 * k})
        mods.append({**proto["b"], "name": f"b{k}", "link": 1 + 3 * k})
    doc["modules"] = mods
    doc["name"] = f"smsrs{modules}"
    path = folder / f"smsrs{modules}.json"
    path.write_text(json.dumps(doc))
    return path


def write_state(folder: Path, name: str, q: np.ndarray, chain_ref: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(
        f'chain = "{chain_ref}"\nq_deg = [' + ", ".join(f"{v:.12g}" for v in np.degrees(q)) + "]\n"
    )
    return path


def non_stop(tr) -> bool:
    """The path parameter's speed stays above zero between the two ends (along-path)."""
    sd = np.asarray(tr.get("sd_1_s", []), float)
    if sd.size < 3:
        return False
    s = np.asarray(tr.s, float)
    inside = (s > 1e-9) & (s < 1 - 1e-9)
    return bool(inside.any() and sd[inside].min() > 0)


def check_new(chain, res, R_goal) -> dict:
    """Everything re-checked here for a keep/target PlanResult."""
    tr = res.trajectory
    again = base_poses(chain, tr.q_rad, qd_rad_s=tr.qd_rad_s, t_s=tr.t_s, substeps=8)
    R0 = res.free_floating.R_start
    R_end = R0 @ again.R[0].T @ again.R[-1]
    ap = res.free_floating.attitude_path
    path_check = certify_spline(chain, ap.path, clearance_margin_m=res.options.clearance_margin_m)
    lo, hi = ap.path.range_rad()
    inside = bool(
        np.all(lo >= chain.q_min_rad)
        and np.all(hi <= chain.q_max_rad)
        and np.all(tr.q_rad >= chain.q_min_rad - 1e-12)
        and np.all(tr.q_rad <= chain.q_max_rad + 1e-12)
    )
    err = rotation_angle_deg(R_goal.T @ R_end)
    return {
        "error_deg": err,
        "certified": bool(res.check.success and path_check.success),
        "within_limits": inside,
        "non_stop": non_stop(tr),
        "duration_s": float(tr.duration_s),
        "planning_s": float(res.timing_s["attitude"]),
        "planning_cpu_s": float(res.timing_s["attitude_cpu"]),
        "iterations": int(ap.iterations),
        "success": bool(err <= TOL_DEG and res.check.success and path_check.success and inside),
    }


def check_hold(chain, res) -> dict:
    """A hold PlanResult re-checked here: the largest excursion re-integrated along the executed
    samples, the end error, certification, limits; its attitude stage's wall and CPU time."""
    tr, ff = res.trajectory, res.free_floating
    again = base_poses(chain, tr.q_rad, qd_rad_s=tr.qd_rad_s, t_s=tr.t_s, substeps=8,
                       held=bool(ff.get("held")))  # fmt: skip
    ap = ff.attitude_path
    band = ap.get("band")
    out = {
        "excursion_deg": float(again.attitude_change_deg.max()),
        "certified_deg": math.degrees(band.bound_rad) if band is not None else math.nan,
        "error_deg": float(again.attitude_change_deg[-1]),
        "certified": bool(res.check.success),
        "duration_s": float(tr.duration_s),
        "planning_s": float(res.timing_s["attitude"]),
        "planning_cpu_s": float(res.timing_s["attitude_cpu"]),
    }
    if ff.get("held"):
        out.update(
            momentum_peak_N_m_s=float(np.linalg.norm(ff.wheel_momentum_N_m_s, axis=1).max()),
            torque_peak_N_m=float(np.linalg.norm(ff.wheel_torque_N_m, axis=1).max()),
            path=ap.kind,
        )
    out["success"] = bool(out["certified"] and out["error_deg"] <= TOL_DEG)
    return out


def hold_rows(row, start, goal, chain, *, bands, wheel_jobs) -> None:
    """row["hold"][band] and row["wheels"][label]: hold at each band, and on each wheel chain."""
    row["hold"], row["wheels"] = {}, {}
    for band in bands:
        try:
            res = plan(start, goal, chain=chain, base_attitude="hold",
                       attitude_band_rad=math.radians(band))  # fmt: skip
            row["hold"][band] = check_hold(chain, res)
        except PlanningError as err:
            row["hold"][band] = {"success": False, "message": str(err)}
    for label, (w_chain, w_start, w_goal) in wheel_jobs.items():
        try:
            res = plan(w_start, w_goal, chain=w_chain, base_attitude="hold")
            row["wheels"][label] = check_hold(w_chain, res)
        except PlanningError as err:
            row["wheels"][label] = {"success": False, "message": str(err)}


def with_wheels(folder: Path, chain, momentum: float, torque: float) -> Path:
    """A copy of the chain file with reaction wheels (attitude_control) in ``folder``."""
    src = Path(chain.source)
    doc = {"json": None}
    if src.suffix == ".json":
        doc = json.loads(src.read_text())
        doc["attitude_control"] = {"momentum_max_N_m_s": momentum, "torque_max_N_m": torque}
        out = folder / f"{chain.name}_w{momentum:g}.json"
        out.write_text(json.dumps(doc))
        return out
    text = src.read_text().replace(
        "[[modules]]",
        f"[attitude_control]\nmomentum_max_N_m_s = {momentum!r}\ntorque_max_N_m = {torque!r}\n\n"
        "[[modules]]",
        1,
    )
    out = folder / f"{chain.name}_w{momentum:g}.toml"
    out.write_text(text)
    return out


def retarget(doc, chain_path: Path, folder: Path, tag: str) -> Path:
    """A copy of a state or case file (a bundled name or a path) naming ``chain_path``."""
    src = Path(doc) if not isinstance(doc, str) or "/" in doc else ROOT / "cases" / f"{doc}.toml"
    lines = [f'chain = "{chain_path}"' if line.startswith("chain =") else line
             for line in src.read_text().splitlines()]  # fmt: skip
    out = folder / f"{src.stem}_{tag}.toml"
    out.write_text("\n".join(lines) + "\n")
    return out


def old_route(chain, free, R_goal, margin: float) -> dict:
    """Today's keep/target stage: IPOPT knots (free_floating.attitude_path), rest to rest."""
    R0 = free.free_floating.R_start
    t = time.perf_counter()
    ap = attitude_path(
        chain, free.q_start_rad, free.q_goal_rad, R_start=R0, R_goal=R_goal,
        margin_m=max(1e-3, margin), clearance_margin_m=margin,
    )  # fmt: skip
    if not ap.success:
        return {"planning_s": time.perf_counter() - t, "success": False, "message": ap.message}
    traj = plan_trajectory(ap.waypoints_rad, chain, dt_s=free.options.dt_s)
    report = free_floating_report(chain, traj, R0=R0)
    planning = time.perf_counter() - t
    again = base_poses(chain, traj.q_rad, qd_rad_s=traj.qd_rad_s, t_s=traj.t_s, substeps=8)
    err = rotation_angle_deg(R_goal.T @ (R0 @ again.R[-1]))
    certified = check_path(chain, ap.waypoints_rad, clearance_margin_m=margin).success
    del report
    return {
        "planning_s": planning,
        "error_deg": err,
        "duration_s": float(traj.duration_s),
        "success": bool(err <= TOL_DEG and certified),
    }


def run_row(label, start, goal, chain, *, mode: str, old: bool, turns=(10.0,), bands=(),
            wheel_jobs=None, keep=True) -> dict:  # fmt: skip
    row = {"pair": label, "mode": mode}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        free = plan(start, goal, chain=chain, base_attitude="free")
        row["free_planning_s"] = time.perf_counter() - t
        ff = free.free_floating
        row["free_turn_deg"] = rotation_angle_deg(ff.R_start.T @ ff.R_final)
        row["free_duration_s"] = float(free.trajectory.duration_s)
        row["free_detour"] = not free.direct
        if mode == "keep":
            R_goal = ff.R_start
        else:
            R_goal, _ = target_attitude(chain, free.goal.case, free.q_goal_rad)
        row["goal_turn_deg"] = rotation_angle_deg(R_goal.T @ ff.R_final)
        row["free_excursion_deg"] = float(ff.poses.attitude_change_deg.max())
        try:
            if not keep:
                raise PlanningError("keep not run (--no-keep)")
            with attitude_turns(turns):
                res = plan(start, goal, chain=chain, base_attitude=mode)
            row["new"] = check_new(chain, res, R_goal)
            row["new"]["excursion_deg"] = float(res.free_floating.poses.attitude_change_deg.max())
        except PlanningError as err:
            row["new"] = {"success": False, "message": str(err)}
        if mode == "keep" and (bands or wheel_jobs):
            hold_rows(row, start, goal, chain, bands=bands, wheel_jobs=wheel_jobs or {})
        if old:
            row["old"] = old_route(chain, free, R_goal, free.options.clearance_margin_m)
    return row


class attitude_turns:
    """Within: the pipeline's smooth_attitude_path runs one homotopy per first turn given."""

    def __init__(self, turns):
        self.turns = tuple(turns)

    def __enter__(self):
        import smsrs_plan.planning.pipeline as pipeline

        self.saved = pipeline.smooth_attitude_path
        saved, turns = self.saved, self.turns

        def patched(*args, **kwargs):
            return saved(*args, turns_deg=turns, **kwargs)

        pipeline.smooth_attitude_path = patched

    def __exit__(self, *exc):
        import smsrs_plan.planning.pipeline as pipeline

        pipeline.smooth_attitude_path = self.saved


def fmt_row(r: dict) -> str:
    n, o = r["new"], r.get("old")
    label = f"{r['pair']} {r['mode']}"
    head = f"{label:<22}{r['free_turn_deg']:>8.1f}{'d' if r['free_detour'] else ' '}"
    if "error_deg" in n:
        new = (
            f"{n['error_deg']:>10.1e}{n['planning_s']:>9.2f}"
            f"{n['duration_s'] / r['free_duration_s']:>8.2f}"
            f"{'  yes' if n['non_stop'] else '   no'}{'  yes' if n['success'] else '   NO'}"
        )
    else:
        new = f"  FAILED: {n['message']}"
    if o is None:
        old = ""
    elif "error_deg" in o:
        old = (
            f"   | {o['planning_s']:>8.1f}{o['duration_s'] / r['free_duration_s']:>7.2f}"
            f"{o['error_deg']:>10.1e}{'  yes' if o['success'] else '   NO'}"
        )
    else:
        old = f"   | {o['planning_s']:>8.1f}  failed: {o['message'][:80]}"
    return head + new + old


def fmt_hold(r: dict) -> str:
    """The hold and wheel columns of a row (second line)."""
    parts = []
    keep = r["new"].get("excursion_deg")
    parts.append(f"keep excursion {keep:.1f}" if keep is not None else "keep -")
    for band, h in r.get("hold", {}).items():
        if "excursion_deg" in h:
            parts.append(
                f"hold {band:g}: {h['certified_deg']:.3f}/{h['excursion_deg']:.3f} deg, end "
                f"{h['error_deg']:.1e}, {h['planning_s']:.2f} s ({h['planning_cpu_s']:.2f} cpu), "
                f"x{h['duration_s'] / r['free_duration_s']:.2f}{'' if h['success'] else ' NO'}"
            )
        else:
            parts.append(f"hold {band:g}: FAILED {h['message'][:90]}")
    for label, w in r.get("wheels", {}).items():
        if "momentum_peak_N_m_s" in w:
            parts.append(
                f"wheels {label}: h {w['momentum_peak_N_m_s']:.2f} N m s, tau "
                f"{w['torque_peak_N_m']:.3f} N m, {w['duration_s']:.1f} s "
                f"(x{w['duration_s'] / r['free_duration_s']:.2f}, {w['path']})"
            )
        else:
            parts.append(f"wheels {label}: FAILED {w.get('message', '')[:90]}")
    return "    " + "; ".join(parts)


def hold_summary(rows: list[dict]) -> list[str]:
    """Summary lines of the hold and wheel columns."""
    rs = [r for r in rows if r.get("hold") or r.get("wheels")]
    if not rs:
        return []
    lines = []
    keep = [r["new"]["excursion_deg"] for r in rs if "excursion_deg" in r["new"]]
    if keep:
        cpu = [r["new"]["planning_cpu_s"] for r in rs if "planning_cpu_s" in r["new"]]
        lines.append(
            f"keep: largest excursion median {np.median(keep):.1f} deg, max {max(keep):.1f} deg; "
            f"planning cpu median {np.median(cpu):.2f} s, max {max(cpu):.2f} s"
        )
    for band in rs[0].get("hold", {}):
        hs = [r["hold"][band] for r in rs]
        ok = [h for h in hs if h["success"] and h["excursion_deg"] <= band]
        done = [(r, r["hold"][band]) for r in rs if "excursion_deg" in r["hold"][band]]
        if not done:
            lines.append(f"hold {band:g} deg: 0/{len(hs)} held")
            continue
        t = [h["planning_s"] for _, h in done]
        cpu = [h["planning_cpu_s"] for _, h in done]
        ratio = [h["duration_s"] / r["free_duration_s"] for r, h in done]
        lines.append(
            f"hold {band:g} deg: {len(ok)}/{len(hs)} held (certified and re-integrated within the "
            f"band, end <= {TOL_DEG:g} deg); largest excursion certified "
            f"{max(h['certified_deg'] for _, h in done):.3f} deg, re-integrated "
            f"{max(h['excursion_deg'] for _, h in done):.3f} deg; largest end error "
            f"{max(h['error_deg'] for _, h in done):.1e} deg; planning median {np.median(t):.2f} s "
            f"(cpu {np.median(cpu):.2f} s), max {max(t):.2f} s (cpu {max(cpu):.2f} s); hold/free "
            f"duration median {np.median(ratio):.2f}, max {max(ratio):.2f}"
        )
    for label in rs[0].get("wheels", {}):
        ws = [(r, r["wheels"][label]) for r in rs if "momentum_peak_N_m_s" in r["wheels"][label]]
        if not ws:
            continue
        ratio = [w["duration_s"] / r["free_duration_s"] for r, w in ws]
        lines.append(
            f"wheels {label}: {len(ws)}/{len(rs)} planned; peak momentum max "
            f"{max(w['momentum_peak_N_m_s'] for _, w in ws):.2f} N m s, torque max "
            f"{max(w['torque_peak_N_m'] for _, w in ws):.3f} N m; duration x free median "
            f"{np.median(ratio):.2f}, max {max(ratio):.2f}; straight chosen on "
            f"{sum(w['path'] == 'straight' for _, w in ws)}"
        )
    return lines


def summary(rows: list[dict]) -> list[str]:
    lines = []
    for mode in sorted({r["mode"] for r in rows}):
        rs = [r for r in rows if r["mode"] == mode]
        ok = [r for r in rs if r["new"]["success"]]
        done = [r for r in rs if "planning_s" in r["new"]]
        lines.append(
            f"{mode}: new {len(ok)}/{len(rs)} successes"
            + (
                f"; planning time median {np.median([r['new']['planning_s'] for r in done]):.2f}"
                f" s, max {max(r['new']['planning_s'] for r in done):.2f} s; keep/free duration "
                f"median {np.median([r['new']['duration_s'] / r['free_duration_s'] for r in done]):.2f}"
                f", max {max(r['new']['duration_s'] / r['free_duration_s'] for r in done):.2f}; "
                f"largest end error {max(r['new']['error_deg'] for r in done):.1e} deg; non-stop "
                f"{sum(r['new']['non_stop'] for r in done)}/{len(done)}"
                if done
                else ""
            )
        )
        large = [r for r in rs if r["free_turn_deg"] > 150]
        if large:
            lines.append(
                f"{mode}: pairs with a free turn > 150 deg: "
                f"{sum(r['new']['success'] for r in large)}/{len(large)} successes"
            )
        olds = [r for r in rs if "old" in r]
        if olds:
            oks = [r for r in olds if r["old"]["success"]]
            t_new = [r["new"].get("planning_s", math.nan) for r in olds]
            t_old = [r["old"]["planning_s"] for r in olds]
            line = (
                f"{mode}: today's on the first {len(olds)}: {len(oks)}/{len(olds)} successes; "
                f"planning time median {np.median(t_old):.1f} s, max {max(t_old):.1f} s "
                f"(new on the same pairs: median {np.nanmedian(t_new):.2f} s)"
            )
            if oks:
                line += (
                    f"; duration median x{np.median([r['old']['duration_s'] / r['free_duration_s'] for r in oks]):.2f}"
                    " of free"
                )
            lines.append(line)
    return lines


def run_jobs(jobs, rows, chain, wheel_chains, tmp: Path, args, turns, bands) -> None:
    """Each job's row (free, keep, hold at the bands, the wheel chains), printed as it ends."""
    for k, (label, start, goal, mode) in enumerate(jobs):
        old = mode == "keep" and sum("old" in r for r in rows) < args.old_pairs
        wheel_jobs = {
            name: (load_chain(path), retarget(start, path, tmp, f"w{k}{i}s"),
                   retarget(goal, path, tmp, f"w{k}{i}g"))
            for i, (name, path) in enumerate(wheel_chains.items())
        }  # fmt: skip
        r = run_row(label, start, goal, chain, mode=mode, old=old, turns=turns, bands=bands,
                    wheel_jobs=wheel_jobs, keep=not args.no_keep)  # fmt: skip
        rows.append(r)
        print(fmt_row(r), flush=True)
        if r.get("hold") or r.get("wheels"):
            print(fmt_hold(r), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", default="case1,case2,case3")
    parser.add_argument("--large", type=int, default=6, help="pairs turning > 150 deg free")
    parser.add_argument("--detours", type=int, default=4, help="pairs whose segment collides")
    parser.add_argument(
        "--old-pairs", type=int, default=0, help="today's route on the first N keep rows"
    )
    parser.add_argument("--target", action="store_true", help="also target on the cases")
    parser.add_argument(
        "--chain", default="smsrs9", help="chain name or file (not smsrs9: no cases)"
    )
    parser.add_argument(
        "--modules", type=int, default=None, help="smsrs9's rows repeated to this many modules"
    )
    parser.add_argument("--compile", action="store_true", help="compile the attitude model first")
    parser.add_argument(
        "--turns", default="10", help="first turns (deg) of the homotopies tried, e.g. 10,20"
    )
    parser.add_argument("--bands", default="1", help="hold bands (deg), e.g. 1,0.2; '' for none")
    parser.add_argument("--wheels", default="", help="wheels momentum:torque, e.g. 2:0.2,10:0.5")
    parser.add_argument("--no-keep", action="store_true", help="hold (and free) only")
    parser.add_argument("--json")
    args = parser.parse_args()
    bands = tuple(float(b) for b in args.bands.split(",") if b)
    wheels = [tuple(float(x) for x in w.split(":")) for w in args.wheels.split(",") if w]
    turns = tuple(float(t) for t in args.turns.split(","))
    keep_dir = tempfile.TemporaryDirectory()  # the chain file of --modules lives here
    if args.modules is not None:
        args.chain = str(repeated_chain(Path(keep_dir.name), args.modules))
    chain = load_chain(args.chain)
    print(describe_machine(), flush=True)
    print(
        f"chain {chain.name}: {len(chain.modules)} modules, {chain.n_joints} joints; homotopy "
        f"first turns {args.turns} deg",
        flush=True,
    )
    t = time.perf_counter()
    how = compile_attitude_model(chain, compile=args.compile)
    print(f"attitude model: {how} ({time.perf_counter() - t:.1f} s, not counted)", flush=True)
    print(
        f"{'pair':<22}{'free':>8} {'keep err':>10}{'plan':>9}{'dur':>8}{' nonstop':>7}{'  ok':>5}"
        "   | today's: plan, dur, err, ok\n"
        f"{'':<22}{'turn deg':>8} {'deg':>10}{'s':>9}{'x free':>8}",
        flush=True,
    )
    rows = []
    chain_ref = str(Path(chain.source).resolve()) if chain.name != "smsrs9" else "smsrs9"
    with tempfile.TemporaryDirectory() as tmp:
        wheel_chains = {
            f"{h:g}/{tau:g}": with_wheels(Path(tmp), chain, h, tau) for h, tau in wheels
        }
        jobs = []
        if chain.name == "smsrs9":
            for c in filter(None, args.cases.split(",")):
                jobs += [(f"current->{c}", "current", c, "keep")]
                if args.target:
                    jobs += [(f"current->{c}", "current", c, "target")]
        states = random_states(chain, 2 * args.pairs, args.seed)
        for k in range(args.pairs):
            s = write_state(Path(tmp), f"s{k}", states[2 * k], chain_ref)
            g = write_state(Path(tmp), f"g{k}", states[2 * k + 1], chain_ref)
            jobs.append((f"random {k + 1}", s, g, "keep"))
        for k, (q0, q1) in enumerate(large_turn_pairs(chain, args.large, args.seed)):
            s = write_state(Path(tmp), f"ls{k}", q0, chain_ref)
            g = write_state(Path(tmp), f"lg{k}", q1, chain_ref)
            jobs.append((f"large {k + 1}", s, g, "keep"))
        for k, (q0, q1, _) in enumerate(colliding_pairs(chain, args.detours, args.seed, 0.02)):
            s = write_state(Path(tmp), f"ds{k}", q0, chain_ref)
            g = write_state(Path(tmp), f"dg{k}", q1, chain_ref)
            jobs.append((f"detour {k + 1}", s, g, "keep"))
        try:
            run_jobs(jobs, rows, chain, wheel_chains, Path(tmp), args, turns, bands)
        except KeyboardInterrupt:  # the rows so far are summarised (a stated subset)
            print(f"interrupted after {len(rows)} of {len(jobs)} rows", flush=True)
    for line in summary(rows) + hold_summary(rows):
        print(line, flush=True)
    print(describe_machine(), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2, default=float))


if __name__ == "__main__":
    main()
