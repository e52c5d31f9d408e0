"""The scenes of a plan's pictures: what configuration.png, trajectory.png and the film show,
as plain arrays and strings computed from a finished :class:`~smsrs_plan.planning.result.PlanResult`
(module poses in the inertial frame Σ_I, samples, the closest pairs, titles).

:func:`plan_scenes` gives them in the order they are drawn; :mod:`.drawers` draws them (in
helper processes or in this one). The module poses come from the plan's own model
(:func:`~smsrs_plan.model.kinematics.module_poses`), imported when a scene is made: importing
this module loads numpy, no solver.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from ...model.result import Result
from ...model.rotations import rotation_angle_deg

if TYPE_CHECKING:
    from ...model.chain import Chain
    from ..result import PlanResult

__all__ = [
    "plan_scenes",
    "configuration_scene",
    "trajectory_scene",
    "film_scene",
    "frame_samples",
    "closest_moving_pairs",
    "inertial_poses",
    "targets_placed",
    "chain_order",
    "module_table",
    "joint_groups",
    "animation_file",
    "FPS",
    "MAX_FRAMES",
    "HOLD_S",
]

FPS = 10
MAX_FRAMES = 120
HOLD_S = 0.5  # the last frame stays this long before the film loops


def chain_order(chain: Chain) -> list[int]:
    """Module indices from the outer end of side b, through the base, to the outer end of side a
    (modules on one frame in the chain file's order)."""
    b = sorted(chain.modules_outward("b"), key=lambda i: -chain.modules[i].link)
    return [*b, *chain.modules_outward("base"), *chain.modules_outward("a")]


def module_table(chain: Chain) -> dict[str, Any]:
    """The modules as the drawings see them: names, sides, cube edges (m), chain order."""
    return {
        "names": list(chain.module_names),
        "sides": [m.side for m in chain.modules],
        "edges_m": [2 * m.radius_m / math.sqrt(3) for m in chain.modules],
        "order": chain_order(chain),
    }


def _pose(R: np.ndarray, p_m: np.ndarray) -> np.ndarray:
    """The 4x4 pose of rotation ``R`` and translation ``p_m``."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p_m
    return T


def targets_placed(chain: Chain, case: Any, T_goal: np.ndarray) -> dict[str, np.ndarray]:
    """Target poses of ``case`` placed in Σ_I, given the modules' goal poses ``T_goal`` in Σ_I
    (modules, 4, 4): the innermost task module's target on its achieved pose.

    Only relative poses count (the satellite floats free), so the targets are drawn as the
    task sees them: relative to the first task module along the chain. An attitude task asks
    nothing of the positions: its target frames are drawn at the achieved module centres.
    """
    targets = {t.module: t.T_inertial for t in case.targets}
    anchor = min(targets, key=lambda n: chain.chain_order(chain.module(n)))
    T_anchor = T_goal[chain.module_index(anchor)] @ np.linalg.inv(targets[anchor])
    placed = {name: T_anchor @ T for name, T in targets.items()}
    if case.error == "attitude":
        for name, T in placed.items():
            T[:3, 3] = T_goal[chain.module_index(name)][:3, 3]
    return placed


def configuration_scene(res: PlanResult) -> Result:
    """What configuration.png shows: the modules, their poses in Σ_I at the start
    (``T_start``) and the goal (``T_goal``), (modules, 4, 4), m; the goal case's ``targets``
    (name → 4x4 in Σ_I), ``position_only``, the titles."""
    from ...model.kinematics import module_poses

    chain, ff = res.chain, res.free_floating
    T_start = _pose(ff.R_start, ff.p_start_m) @ module_poses(chain, res.q_start_rad)
    T_goal = _pose(ff.R_final, ff.p_final_m) @ module_poses(chain, res.q_goal_rad)
    is_case = res.goal.kind == "case"
    return Result(
        **module_table(chain),
        T_start=T_start,
        T_goal=T_goal,
        targets=targets_placed(chain, res.goal.case, T_goal) if is_case else {},
        position_only=is_case and res.goal.case.error == "position",
        start_title=f"start: {res.start.name} ({res.start.kind})",
        goal_title=f"goal: {res.goal.name} ({'IK, ' + res.options.ik_select if res.ik else 'state'})",
        title=f"{res.start.name} -> {res.goal.name}: total joint motion "
        f"{np.degrees(np.abs(res.joint_motion_rad)).sum():.1f} deg (both panels at one scale)",
    )


def joint_groups(chain: Chain, side: str) -> list[tuple[str, list[int]]]:
    """The joints of one side (joint-vector indices) grouped by the module they lead to: the
    joints after the previous module up to and including this module's row; joints beyond the
    last module of the side form a group of their own."""
    rows = chain.rows(side)
    ends = sorted((m.link, m.name) for m in chain.modules if m.side == side)
    groups, before = [], chain.side_joints(side, 0)
    for link, name in ends + [(len(rows), f"beyond {ends[-1][1]}" if ends else f"side {side}")]:
        upto = chain.side_joints(side, link)
        if len(upto) > len(before):
            groups.append((name, list(upto[len(before) :])))
        before = upto
    return groups


def trajectory_scene(res: PlanResult) -> Result:
    """What trajectory.png shows: the samples (``t_s``, ``q_rad``, ``qd_rad_s``,
    ``qdd_rad_s2``), the limits, the joints per side grouped by module, the clearances (m), the
    base's attitude change in Σ_I and (keep/target) its angle to the goal attitude (deg)."""
    tr, chain, ff = res.trajectory, res.chain, res.free_floating
    segs = len(tr.segment_durations_s)
    return Result(
        t_s=tr.t_s,
        q_rad=tr.q_rad,
        qd_rad_s=tr.qd_rad_s,
        qdd_rad_s2=tr.qdd_rad_s2,
        velocity_max_rad_s=np.asarray(chain.velocity_max_rad_s),
        acceleration_max_rad_s2=np.asarray(chain.acceleration_max_rad_s2),
        joint_names=list(chain.joint_names),
        joint_groups={side: joint_groups(chain, side) for side in "ab"},
        clearance_varying_m=res.sample_clearance_varying_m,
        clearance_m=res.sample_clearance_m,
        clearance_lower_bound_m=res.check.clearance_lower_bound_m,
        attitude_change_deg=ff.poses.attitude_change_deg,
        to_goal_deg=None
        if ff.R_goal is None
        else np.array([rotation_angle_deg(ff.R_goal.T @ R) for R in ff.poses.R]),
        base_attitude=res.options.base_attitude,
        wheel_shares=_wheel_shares(res),
        segment_start_s=np.asarray(tr.segment_start_s),
        title=f"{res.start.name} -> {res.goal.name}: {tr.duration_s:.2f} s, {segs} segment"
        f"{'s' if segs != 1 else ''}, sampled every {tr.dt_s:g} s",
    )


def _wheel_shares(res) -> tuple | None:
    """Per sample the share of the reaction wheels' momentum and torque capacity a plan whose
    wheels hold the base uses (None for another plan)."""
    ff, ctl = res.free_floating, res.chain.attitude_control
    if not ff.get("held"):
        return None
    return (ctl.momentum_share(ff.wheel_momentum_N_m_s), ctl.torque_share(ff.wheel_torque_N_m))


def frame_samples(
    t_s: np.ndarray, *, fps: int = FPS, max_frames: int = MAX_FRAMES
) -> tuple[np.ndarray, int]:
    """``(sample indices, k)``: every k-th trajectory sample and the last one, k the smallest
    stride that plays at least real time at ``fps`` within ``max_frames`` frames."""
    n = t_s.size
    if n < 2:
        return np.arange(n), 1
    dt = float(t_s[1] - t_s[0])
    stride = max(
        1, math.ceil(1.0 / (fps * dt) - 1e-9), math.ceil((n - 1) / (max_frames - 1) - 1e-9)
    )
    idx = np.arange(0, n, stride)
    if idx[-1] != n - 1:
        idx = np.r_[idx, n - 1]
    return idx, stride


def closest_moving_pairs(chain: Chain, Q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per configuration (rows of ``Q_rad``): the index (:func:`module_pairs` order) of the pair
    of smallest clearance among the pairs the joints move relative to each other, and that
    clearance (m). Neighbours keep a fixed gap (107.18 mm on smsrs9), which says nothing of the
    motion; a chain without moving pairs falls back to all pairs."""
    from ...model.kinematics import kinematics, pair_clearances_m

    C = np.atleast_2d(pair_clearances_m(chain, Q_rad))
    pairs = kinematics(chain).counted_pairs
    k = pairs[np.argmin(C[:, pairs], axis=1)]
    return k, C[np.arange(C.shape[0]), k]


def inertial_poses(res: PlanResult, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At the trajectory samples ``idx``: the base's pose in Σ_I (len(idx), 4, 4) from the
    plan's free-floating report, and every module's pose in Σ_I (len(idx), modules, 4, 4),
    metres: the module frames of Σ_b carried by the base's pose."""
    from ...model.kinematics import module_poses

    base = res.free_floating.poses
    T_base = np.tile(np.eye(4), (len(idx), 1, 1))
    T_base[:, :3, :3], T_base[:, :3, 3] = base.R[idx], base.p_m[idx]
    in_base = np.array([module_poses(res.chain, q) for q in res.trajectory.q_rad[idx]])
    return T_base, np.einsum("fij,fmjk->fmik", T_base, in_base)


def film_scene(res: PlanResult, *, fps: int = FPS, max_frames: int = MAX_FRAMES) -> Result:
    """What the film shows, per frame (the samples :func:`frame_samples` chooses): ``t_s``,
    the base's pose ``T_base`` and the modules' ``poses`` in Σ_I (m), the base's turn so far
    ``turned_deg``, the closest pair that moves relative to each other (``pair``: module
    indices, ``clearance_m``); ``frames``: the sample of each film frame, the last one held
    :data:`HOLD_S`; the modules, the title and the speed."""
    from ...model.kinematics import module_pairs

    chain, tr = res.chain, res.trajectory
    idx, stride = frame_samples(tr.t_s, fps=fps, max_frames=max_frames)
    T_base, poses = inertial_poses(res, idx)
    k_pair, clearance = closest_moving_pairs(chain, tr.q_rad[idx])
    speed = stride * tr.dt_s * fps
    hold = max(0, round(HOLD_S * fps))
    return Result(
        **module_table(chain),
        t_s=tr.t_s[idx],
        T_base=T_base,
        poses=poses,
        turned_deg=res.free_floating.poses.attitude_change_deg[idx],
        pair=np.array(module_pairs(chain))[k_pair].reshape(-1, 2),
        clearance_m=clearance,
        frames=list(range(len(idx))) + [len(idx) - 1] * hold,
        fps=fps,
        title=f"{res.start.name} -> {res.goal.name} on {chain.name}: {tr.duration_s:.2f} s",
        speed="real time" if speed <= 1 + 1e-9 else f"x{speed:g} speed",
    )


def plan_scenes(res: PlanResult, *, animation: bool = True) -> Iterator[tuple[str, Result]]:
    """``(kind, scene)`` of each picture of the plan, the longest to draw first: the film (with
    ``animation``), trajectory.png, configuration.png; each made when it is asked for."""
    if animation:
        yield "film", film_scene(res)
    yield "trajectory", trajectory_scene(res)
    yield "configuration", configuration_scene(res)


def animation_file(
    res: PlanResult, *, fps: int = FPS, max_frames: int = MAX_FRAMES, prefer_mp4: bool = True
) -> tuple[str, bytes]:
    """``(file name, content)`` of the plan's film drawn in this process (:func:`film_scene`,
    then :func:`~smsrs_plan.planning.output.film.film`): ``animation.mp4`` with ffmpeg, else
    ``.gif``."""
    from .film import film

    return film(film_scene(res, fps=fps, max_frames=max_frames), prefer_mp4=prefer_mp4)
