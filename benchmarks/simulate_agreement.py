"""MuJoCo against the planner: how closely `smsrs-plan simulate` finds the plans' base motion.

    .venv/bin/python benchmarks/simulate_agreement.py [--no-keep] [--no-hold] [--no-bounds]
        [--json out.json]

Plans with the command line (`smsrs-plan plan ... --no-animation`, each into a fresh folder) and
replays each plan folder with `simulate_plan` (the code of `smsrs-plan simulate`): current ->
case1, case2, case3 with --base-attitude free, current -> case3 with keep (about 75 s of planning
each), on the bundled smsrs9 and on "uneven9", smsrs9 with seeded uneven masses (8-40 kg), full
inertias and centre-of-mass offsets up to 5 cm. Per row: the base's turn in MuJoCo and in the plan,
the final attitude and position differences, the largest attitude difference over the samples,
the planner's own integration estimate (plan.json's final_attitude_error_estimate_deg), the joint
tracking error, the momentum left (MuJoCo's, N m s), the peak joint torque and the replay's time.
With hold (unless --no-hold): current -> case1..3 on smsrs9 and current -> case1 on uneven9 with
--base-attitude hold (band 1 deg), and current -> case1 on "wheels9" (smsrs9 with reaction wheels
of 10 N m s and 0.5 N m, the three rotors in MuJoCo's base driven by the planned torques): the
base's largest angle from its start over every step of the replay beside the plan's (at its
samples), and for wheels9 the rotors' momentum against the plan's.
Then current -> case1 again with a 2.5 ms RK4 step (the step's effect) and, unless --no-bounds,
with MuJoCo's compiler bounds on the frame links' mass and inertia x1e3, x1e4, x1e5 (what the
URDF's boundmass changes, extrapolated linearly to the shipped x1).
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine

import smsrs_plan.export.urdf as urdf
from smsrs_plan import load_chain
from smsrs_plan.sim.mujoco import simulate_plan

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "smsrs_plan.cli"]


def uneven_chain(folder: Path) -> Path:
    """smsrs9's rows with seeded uneven module mass properties, as a chain file in ``folder``,
    and current/case1..3 files that name it."""
    chain = load_chain("smsrs9")
    text = Path(chain.source).read_text()
    rows = text[text.index("[[side_a]]") :]
    rng = np.random.default_rng(7)
    modules = ""
    for m in chain.modules:
        mass = float(rng.uniform(8, 40))
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        a, b, c = rng.uniform(0.25, 0.5, 3) ** 2  # a box's squared edges
        inertia = Q @ np.diag(mass / 12 * np.array([b + c, a + c, a + b])) @ Q.T
        modules += (
            f'[[modules]]\nname = "{m.name}"\nside = "{m.side}"\nlink = {m.link}\n'
            f"radius_m = {m.radius_m!r}\nmass_kg = {mass!r}\n"
            f"inertia_kg_m2 = {inertia.tolist()}\n"
            f"com_offset_m = {rng.uniform(-0.05, 0.05, 3).tolist()}\n\n"
        )
    path = folder / "uneven9.toml"
    path.write_text('name = "uneven9"\n\n' + modules + rows)
    _cases_on(folder, "uneven9.toml", "uneven")
    return path


def _cases_on(folder: Path, chain_file: str, tag: str) -> None:
    for name in ("current", "case1", "case2", "case3"):
        lines = (ROOT / "cases" / f"{name}.toml").read_text().splitlines()
        lines = [f'chain = "{chain_file}"' if ln.startswith("chain =") else ln for ln in lines]
        (folder / f"{name}_{tag}.toml").write_text("\n".join(lines) + "\n")


def wheels_chain(folder: Path) -> Path:
    """smsrs9 with reaction wheels (10 N m s, 0.5 N m) in ``folder``, and current/case1..3 on it."""
    text = Path(load_chain("smsrs9").source).read_text().replace(
        "[[modules]]", "[attitude_control]\nmomentum_max_N_m_s = 10.0\ntorque_max_N_m = 0.5\n\n"
        "[[modules]]", 1)  # fmt: skip
    path = folder / "wheels9.toml"
    path.write_text(text.replace('name = "smsrs9"', 'name = "wheels9"'))
    _cases_on(folder, "wheels9.toml", "wheels")
    return path


def make_plan(out: Path, start: str, goal: str, mode: str) -> float:
    """``smsrs-plan plan`` into ``out`` (a new process, as a user runs it); its wall time (s)."""
    t = time.perf_counter()
    r = subprocess.run(
        [*CLI, "plan", "--from", start, "--to", goal, "--base-attitude", mode]
        + ["--no-animation", "-q", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        raise SystemExit(f"plan {start} -> {goal} ({mode}) failed: {r.stderr.strip()}")
    return time.perf_counter() - t


def row(label: str, folder: Path, **kw) -> dict:
    doc = json.loads((folder / "plan.json").read_text())
    rep = simulate_plan(folder, **kw)
    out = {
        "row": label,
        "turn_mujoco_deg": rep.base_attitude_change_deg,
        "turn_plan_deg": rep.planned_base_attitude_change_deg,
        "attitude_final_deg": rep.base_attitude_error_final_deg,
        "attitude_max_deg": rep.base_attitude_error_max_deg,
        "position_final_m": rep.base_position_error_final_m,
        "planner_estimate_deg": doc["free_floating"]["integration"][
            "final_attitude_error_estimate_deg"
        ],
        "tracking_deg": rep.joint_tracking_error_max_deg,
        "angular_momentum_N_m_s": rep.momentum["angular_max_N_m_s"],
        "hold_momentum_N_m_s": doc["free_floating"]["hold_momentum_peak_N_m_s"],
        "torque_N_m": rep.peak_joint_torque_N_m,
        "step_s": rep.replay["step_s"],
        "duration_s": rep.replay["duration_s"],
        "sim_time_s": rep.time_s,
        "agrees": rep.success,
        "excursion_mujoco_deg": rep.base_largest_excursion_deg,
        "excursion_plan_deg": doc["free_floating"].get("hold", {}).get("largest_excursion_deg"),
        "wheels": rep.get("wheels"),
    }
    print(
        f"{label:<34} {out['turn_mujoco_deg']:9.4f} {out['turn_plan_deg']:9.4f} "
        f"{out['attitude_final_deg']:9.2e} {out['attitude_max_deg']:9.2e} "
        f"{out['position_final_m'] * 1e3:9.2e} {out['planner_estimate_deg']:9.2e} "
        f"{out['tracking_deg']:8.1e} {out['angular_momentum_N_m_s']:8.1e} "
        f"{out['torque_N_m']:7.2f} {out['duration_s']:6.1f} {out['sim_time_s']:6.2f}",
        flush=True,
    )
    if out["excursion_plan_deg"] is not None:
        w = out["wheels"]
        print(
            f"{'':<34} largest excursion MuJoCo {out['excursion_mujoco_deg']:.4f} deg, plan "
            f"{out['excursion_plan_deg']:.4f} deg"
            + (f"; rotors' momentum up to {w['momentum_peak_N_m_s']:.3f} N m s, the plan's to "
               f"{w['momentum_error_max_N_m_s']:.1e}" if w else ""),
            flush=True,
        )  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-keep", dest="keep", action="store_false", help="skip the keep plans")
    ap.add_argument("--no-hold", dest="hold", action="store_false", help="skip the hold plans")
    ap.add_argument(
        "--no-bounds", dest="bounds", action="store_false", help="skip the boundmass rows"
    )
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    import mujoco

    print(describe_machine())
    print(f"MuJoCo {mujoco.__version__}; `smsrs-plan plan ... --no-animation`, then simulate_plan")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        uneven_chain(tmp)
        wheels_chain(tmp)
        pairs = [("case1", "free"), ("case2", "free"), ("case3", "free")]
        if args.keep:
            pairs.append(("case3", "keep"))
        jobs = [(chain, goal, mode) for chain in ("smsrs9", "uneven9") for goal, mode in pairs]
        if args.hold:
            jobs += [("smsrs9", g, "hold") for g in ("case1", "case2", "case3")]
            jobs += [("uneven9", "case1", "hold"), ("wheels9", "case1", "hold")]
        folders = {}
        tags = {"uneven9": "uneven", "wheels9": "wheels"}
        for chain, goal, mode in jobs:
            start, to = (
                ("current", goal)
                if chain == "smsrs9"
                else (str(tmp / f"current_{tags[chain]}.toml"),
                      str(tmp / f"{goal}_{tags[chain]}.toml"))
            )  # fmt: skip
            out = tmp / f"{chain}-{goal}-{mode}"
            seconds = make_plan(out, start, to, mode)
            folders[chain, goal, mode] = out
            print(f"planned {chain} current -> {goal} {mode} in {seconds:.1f} s", flush=True)
        print(
            f"\n{'plan':<34} {'turn MJ':>9} {'turn plan':>9} {'att fin':>9} {'att max':>9} "
            f"{'pos mm':>9} {'estimate':>9} {'track':>8} {'L N m s':>8} {'tau N m':>7} "
            f"{'dur s':>6} {'sim s':>6}"
        )
        print(f"{'':<34} {'deg':>9} {'deg':>9} {'deg':>9} {'deg':>9} {'':>9} {'deg':>9} {'deg':>8}")
        for (chain, goal, mode), out in folders.items():
            rows.append(row(f"{chain} current -> {goal} {mode}", out))
        case1 = folders["smsrs9", "case1", "free"]
        rows.append(row("smsrs9 current -> case1, step 2.5 ms", case1, max_step_s=0.0025))
        if args.bounds:
            shipped = urdf.MUJOCO_BOUND_MASS_KG, urdf.MUJOCO_BOUND_INERTIA_KG_M2
            for scale in (1e3, 1e4, 1e5):
                urdf.MUJOCO_BOUND_MASS_KG = shipped[0] * scale
                urdf.MUJOCO_BOUND_INERTIA_KG_M2 = shipped[1] * scale
                r = row(f"smsrs9 current -> case1, bounds x{scale:g}", case1)
                r["bounds_scale"] = scale
                rows.append(r)
            urdf.MUJOCO_BOUND_MASS_KG, urdf.MUJOCO_BOUND_INERTIA_KG_M2 = shipped
            base = rows[0]["turn_mujoco_deg"]
            for r in rows[-3:]:
                per_unit = (r["turn_mujoco_deg"] - base) / (r["bounds_scale"] - 1)
                print(
                    f"bounds x{r['bounds_scale']:g}: the turn moves by "
                    f"{r['turn_mujoco_deg'] - base:+.3e} deg, i.e. {per_unit:+.2e} deg per unit "
                    "of the shipped bound"
                )
    worst = max(r["attitude_final_deg"] for r in rows if "bounds_scale" not in r)
    print(f"\nlargest final attitude difference (shipped bounds): {worst:.2e} deg")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
