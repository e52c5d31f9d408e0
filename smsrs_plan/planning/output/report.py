"""The text report of a plan: :func:`describe_plan` (what ``smsrs-plan plan`` prints)."""

from __future__ import annotations

import math

import numpy as np

from ...model.rotations import rotation_angle_deg
from ..result import PlanResult

__all__ = ["describe_plan"]


def describe_plan(res: PlanResult) -> str:
    """A terminal summary: task errors, joint motion, duration, clearance."""
    lines = [f"plan {res.start.name} -> {res.goal.name} on chain {res.chain.name}"]
    if res.start_ik is not None:
        lines.append(f"start IK ({res.start_ik.case}): fitness {res.start_ik.fitness:.6e}")
    if res.ik is not None:
        lines.append(
            f"goal IK ({res.ik.case}, {res.ik.error_kind}): fitness {res.ik.fitness:.6e}, "
            f"selection {res.options.ik_select}"
        )
        if not res.ik.reached:
            lines.append(
                f"  TARGET NOT REACHED (fitness > {res.ik.reached_tol:g}): the goal is the best "
                "compromise (--strict refuses to plan to it)"
            )
        lines.append(f"  {'pair':<14}{'position error mm':>20}{'attitude error deg':>20}")
        for p in res.ik.pairs:
            lines.append(
                f"  {p['from'] + ' -> ' + p['to']:<14}{p['position_error_m'] * 1e3:>20.6g}"
                f"{p['attitude_error_deg']:>20.6g}"
            )
        unscored = {"attitude": "position", "position": "attitude"}.get(res.ik.error_kind)
        if unscored:
            article = "an" if res.ik.error_kind[0] in "aeiou" else "a"
            lines.append(
                f"  ({unscored} errors are not part of {article} {res.ik.error_kind} task)"
            )
        if res.nearest is not None:
            n = res.nearest
            lines.append(
                f"  nearest solution: |q - q_start| {math.degrees(n.distance_rad):.2f} deg "
                f"(IK's own: {math.degrees(n.best_distance_rad):.2f} deg), fitness "
                f"{n.fun:.3e} (IK's own: {n.best_fun:.3e})"
            )
        lines.append(
            f"  min clearance at the goal {res.ik.min_clearance_m * 1e3:.3f} mm "
            f"({res.ik.closest_pair[0]}-{res.ik.closest_pair[1]}, modules that move "
            "relative to each other)"
        )
    dq = np.degrees(np.abs(res.joint_motion_rad))
    k = int(np.argmax(dq))
    lines.append(
        f"joint motion: total {dq.sum():.2f} deg, largest {dq[k]:.2f} deg "
        f"({res.chain.joint_names[k]}); per joint, deg:"
    )
    signed = np.degrees(res.joint_motion_rad)
    names = res.chain.joint_names
    for side in ("a", "b"):
        cols = [i for i, n in enumerate(names) if n.startswith(f"q{side}")]
        lines.append(f"  side {side}: " + " ".join(f"{signed[i]:+.1f}" for i in cols))
    tr = res.trajectory
    segs = len(res.waypoints_rad) - 1
    finder = {"detour": "OMPL detour", "detour+shorten": "OMPL detour, shortened"}.get(
        res.options.path_method, "path optimisation"
    )
    how = "straight segment" if res.direct else f"{segs} segments ({finder})"
    mode = tr.mode
    if not res.direct:
        how += (
            f", passing the waypoints without stopping (rest-to-rest: "
            f"{tr.rest_to_rest_duration_s:.2f} s)"
            if mode == "nonstop"
            else ", stopping at each waypoint"
        )
    if res.options.base_attitude != "free":
        how = "a smooth base-attitude path timed along itself, without stopping"
    lines.append(
        f"trajectory: {tr.duration_s:.2f} s, {how}, {tr.t_s.size} samples every {tr.dt_s:g} s"
    )
    c = res.check
    lines.append(
        f"clearance over the motion (modules that move relative to each other): min "
        f"{c.min_clearance_m * 1e3:.3f} mm ({c.closest_pair[0]}-{c.closest_pair[1]}), "
        f"certified >= {c.clearance_lower_bound_m * 1e3:.3f} mm, margin "
        f"{res.options.clearance_margin_m * 1e3:g} mm: "
        f"{'collision-free' if c.success else 'NOT certified'}"
    )
    lines += _describe_free_floating(res)
    return "\n".join(lines)


def _describe_wheels(res: PlanResult) -> str:
    """hold with reaction wheels: what they carry against what they can."""
    ff, ctl = res.free_floating, res.chain.attitude_control
    h = np.linalg.norm(ff.wheel_momentum_N_m_s, axis=1).max()
    tau = np.linalg.norm(ff.wheel_torque_N_m, axis=1).max()
    ap = ff.attitude_path
    kind = ("the straight segment" if ap.kind == "straight" else
            f"a path that holds {math.degrees(ap.band_rad):.2g} deg by itself")  # fmt: skip
    return (
        f"  held by the reaction wheels along {kind}: momentum up to {h:.3g} N m s "
        f"({ff.wheel_momentum_share:.0%} of their {_limit(ctl.momentum_max_N_m_s, ctl.momentum_norm)} "
        f"N m s), torque up to {tau:.3g} N m ({ff.wheel_torque_share:.0%} of "
        f"{_limit(ctl.torque_max_N_m, ctl.torque_norm)} N m)"
    )


def _limit(v, norm: bool) -> str:
    return f"{v[0]:g}" if norm else "[" + ", ".join(f"{x:g}" for x in v) + "] per axis"


def _describe_free_floating(res: PlanResult) -> list[str]:
    ff = res.free_floating
    R0, Rf = ff.R_start, ff.R_final
    if res.start.kind == "plan":
        where = "starts where the earlier plan left it"
    elif np.allclose(R0, np.eye(3)) and np.allclose(ff.p_start_m, 0.0):
        where = "starts at the identity"
    else:
        where = "starts at the start state's base_T_inertial_m"
    lines = [
        f"free-floating base ({res.options.base_attitude}; inertial frame, the base {where}): "
        f"turns {rotation_angle_deg(R0.T @ Rf):.3f} deg, moves "
        f"{np.linalg.norm(ff.p_final_m - ff.p_start_m) * 1e3:.1f} mm; peak rate "
        f"{math.degrees(ff.base_rate_rad_s.max()):.2f} deg/s; holding it still instead "
        f"takes up to {ff.hold_momentum_N_m_s.max():.2f} N m s"
    ]
    if ff.R_goal is not None:
        fr = ff.free_reference
        lines.append(
            f"  goal attitude ({ff.goal_matches}): reached within "
            f"{ff.goal_attitude_error_deg:.2g} deg (tolerance {ff.goal_tolerance_deg:g} deg; the "
            "free motion would end "
            f"{fr['goal_attitude_error_deg']:.2f} deg from it)"
        )
        ap = ff.attitude_path
        if res.options.base_attitude == "hold" and ff.held:
            lines.append(_describe_wheels(res))
        elif res.options.base_attitude == "hold":
            lines.append(
                f"  held within {ff.poses.attitude_change_deg.max():.3g} deg of the start "
                f"attitude at every sample (band {math.degrees(res.options.attitude_band_rad):g} "
                f"deg; the path certified within {math.degrees(ap.band.bound_rad):.3g} deg at "
                f"every point; the free motion turns it {fr['largest_excursion_deg']:.1f} deg)"
            )
        lines.append(
            f"  path: smooth, {len(ap.path.control_points_rad)} control points, "
            f"{res.trajectory.duration_s:.1f} s (free: {fr['path_joint_motion_deg']:.1f} deg, "
            f"{fr['duration_s']:.1f} s); planned in {ap.timing_s['total']:.2f} s"
        )
    lines.append(
        f"  integration check: final attitude error estimate "
        f"{ff.integration_error_deg:.1e} deg, centre-of-mass drift "
        f"{ff.poses.com_drift_m * 1e3:.2g} mm"
    )
    return lines
