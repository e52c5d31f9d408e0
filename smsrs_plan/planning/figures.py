"""The plan's pictures: configuration.png (start and goal in 3D) and trajectory.png (angles,
clearance, base attitude).

matplotlib's object API with the Agg canvas (no pyplot, no display, no global backend change).
Poses are drawn in the inertial frame Σ_I, metres, with the base where the free-floating motion
puts it (:mod:`smsrs_plan.planning.free_floating`); angles in degrees, clearance in millimetres.
"""

from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial.transform import Rotation

from ..model.chain import Chain
from ..model.kinematics import module_poses
from .pipeline import PlanResult

__all__ = ["configuration_figure", "trajectory_figure", "png_bytes", "CONFIGURATION_SIZE_PX",
           "TRAJECTORY_SIZE_PX"]

DPI = 100
CONFIGURATION_SIZE_PX = (1600, 800)  # width, height
TRAJECTORY_SIZE_PX = (1400, 1200)
_SIDE_COLOUR = {"base": "0.45", "a": "tab:blue", "b": "tab:orange"}
_AXIS_COLOUR = ("tab:red", "tab:green", "tab:blue")


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes at :data:`DPI`."""
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _cube_faces(T: np.ndarray, edge_m: float) -> list[np.ndarray]:
    h = edge_m / 2
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    world = corners @ T[:3, :3].T + T[:3, 3]
    faces = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
    return [world[list(f)] for f in faces]


def _chain_order(chain: Chain) -> list[int]:
    """Module indices from the outer end of side b, through the base, to the outer end of side a."""
    b = sorted((i for i, m in enumerate(chain.modules) if m.side == "b"),
               key=lambda i: -chain.modules[i].link)
    a = sorted((i for i, m in enumerate(chain.modules) if m.side == "a"),
               key=lambda i: chain.modules[i].link)
    base = [i for i, m in enumerate(chain.modules) if m.side == "base"]
    return b + base + a


def _frame(ax, T: np.ndarray, length_m: float, *, dashed: bool, width: float) -> None:
    for k in range(3):
        tip = T[:3, 3] + length_m * T[:3, k]
        ax.plot(*np.c_[T[:3, 3], tip], color=_AXIS_COLOUR[k], lw=width,
                ls="--" if dashed else "-")


def _draw_configuration(ax, chain: Chain, T: np.ndarray, title: str, task_modules: set[str]) -> None:
    order = _chain_order(chain)
    centres = T[:, :3, 3]
    ax.plot(*centres[order].T, color="0.2", lw=1.5, zorder=1)
    for i, m in enumerate(chain.modules):
        edge = 2 * m.radius_m / math.sqrt(3)
        poly = Poly3DCollection(_cube_faces(T[i], edge), facecolor=_SIDE_COLOUR[m.side],
                                edgecolor="0.15", linewidths=0.6, alpha=0.35)
        ax.add_collection3d(poly)
        ax.text(*(centres[i] + np.array([0, 0, edge * 0.8])), m.name, fontsize=11,
                fontweight="bold" if m.name in task_modules else "normal", ha="center")
        if m.name in task_modules:
            _frame(ax, T[i], 0.45, dashed=False, width=2.5)
    ax.set_title(title, fontsize=13)


def _targets_inertial(res: PlanResult, T_goal: np.ndarray) -> dict[str, np.ndarray]:
    """The task's target poses where the case puts them, in Σ_I.

    The goal configuration is drawn where the free-floating motion really leaves it, so a
    target the motion does not meet in Σ_I (the task only fixes relative poses; with
    ``--base-attitude free`` the base may end turned) shows as an offset. An attitude task asks
    nothing of the positions: its target frames are drawn at the achieved module centres.
    """
    case = res.goal.case
    chain = res.chain
    placed = {t.module: np.array(t.T_inertial, float) for t in case.targets}
    if case.error == "attitude":
        for name, T in placed.items():
            T[:3, 3] = T_goal[chain.module_index(name)][:3, 3]
    return placed


def _placed(R: np.ndarray, p_m: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p_m
    return T


def configuration_figure(res: PlanResult) -> Figure:
    """Start (left) and goal (right) in 3D: modules as cubes with their attitude, the chain as a
    line, task targets as dashed frames (x red, y green, z blue) next to the achieved frames."""
    chain = res.chain
    ff = res.free_floating
    T_start = _placed(ff.R_start, ff.p_start_m) @ module_poses(chain, res.q_start_rad)
    T_goal = _placed(ff.R_final, ff.p_final_m) @ module_poses(chain, res.q_goal_rad)
    targets = _targets_inertial(res, T_goal) if res.goal.kind == "case" else {}
    fig = Figure(figsize=(CONFIGURATION_SIZE_PX[0] / DPI, CONFIGURATION_SIZE_PX[1] / DPI))
    start_title = f"start: {res.start.name} ({res.start.kind})"
    goal_title = f"goal: {res.goal.name} ({'IK, ' + res.ik_select if res.ik else 'state'})"
    for k, (T, title, tasks) in enumerate(((T_start, start_title, set()),
                                           (T_goal, goal_title, set(targets)))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        _draw_configuration(ax, chain, T, title, tasks)
        pts = T[:, :3, 3]
        if k == 1:
            middle = pts.mean(axis=0)
            for name, Tt in targets.items():
                _frame(ax, Tt, 0.75, dashed=True, width=1.5)
                away = Tt[:3, 3] - middle  # label outside the chain, clear of the cubes
                away = away / (np.linalg.norm(away) or 1.0)
                ax.text(*(Tt[:3, 3] + 0.7 * away), f"{name} target", fontsize=10, color="0.1",
                        style="italic", ha="center")
            pts = np.vstack([pts] + [T[None, :3, 3] for T in targets.values()])
        # each panel its own bounding cube, equal scale on the three axes
        centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
        half = (pts.max(axis=0) - pts.min(axis=0)).max() / 2 + 0.6
        for axis, c in zip("xyz", centre):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
            getattr(ax, f"set_{axis}label")(f"{axis} (m, inertial frame)")
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=22, azim=-60)
    handles = [Patch(facecolor=_SIDE_COLOUR[s], alpha=0.5, edgecolor="0.15", label=lab)
               for s, lab in (("base", "base module"), ("a", "side a modules"), ("b", "side b modules"))]
    handles += [Line2D([], [], color="0.2", lw=1.5, label="chain (module centres)")]
    if targets:
        handles += [Line2D([], [], color=_AXIS_COLOUR[k], lw=2, label=f"task module frame {a}-axis")
                    for k, a in enumerate("xyz")]
        handles += [Line2D([], [], color="0.3", lw=1.5, ls="--",
                           label="task target frame, inertial (dashed; on the achieved one when met)")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=10, frameon=False)
    turn = math.degrees(Rotation.from_matrix(ff.R_start.T @ ff.R_final).magnitude())
    fig.suptitle(f"{res.start.name} -> {res.goal.name}: total joint motion "
                 f"{np.degrees(np.abs(res.joint_motion_rad)).sum():.1f} deg; inertial frame, "
                 f"base turned {turn:.2f} deg (--base-attitude {res.base_attitude})", fontsize=14)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.1, top=0.9, wspace=0.02)
    return fig


def trajectory_figure(res: PlanResult) -> Figure:
    """Joint angles of side a and side b vs time, the smallest pair clearance vs time, and the
    base's attitude change in Σ_I vs time (free-floating)."""
    tr, chain = res.trajectory, res.chain
    fig = Figure(figsize=(TRAJECTORY_SIZE_PX[0] / DPI, TRAJECTORY_SIZE_PX[1] / DPI))
    axes = fig.subplots(4, 1, sharex=True, gridspec_kw={"height_ratios": [2, 2, 1.4, 1.4]})
    q_deg = np.degrees(tr.q_rad)
    names = chain.joint_names
    for ax, side in zip(axes[:2], ("a", "b")):
        cols = [k for k, n in enumerate(names) if n.startswith(f"q{side}")]
        colours = [f"C{c % 10}" for c in range(len(cols))]
        for c, k in enumerate(cols):
            ax.plot(tr.t_s, q_deg[:, k], color=colours[c], ls="-" if c < 10 else "--", label=names[k])
        ax.set_ylabel(f"side {side} joint angle (deg)")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=9, ncol=1, frameon=False)
        ax.grid(alpha=0.3)
    ax = axes[2]
    ax.plot(tr.t_s, res.sample_clearance_m * 1e3, color="k", lw=2, label="smallest, all pairs")
    ax.plot(tr.t_s, res.sample_clearance_varying_m * 1e3, color="tab:purple", lw=1.5,
            label="smallest, pairs that\nmove relative to\neach other")
    ax.axhline(0.0, color="tab:red", lw=1.2, label="zero (contact)")
    ax.axhline(res.check.clearance_lower_bound_m * 1e3, color="tab:green", ls=":", lw=1.5,
               label="certified lower\nbound (motion)")
    ax.set_ylabel("clearance (mm)")
    ax.grid(alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=9, frameon=False)
    ax = axes[3]
    ff = res.free_floating
    ax.plot(tr.t_s, ff.poses.attitude_change_deg, color="tab:brown", lw=2,
            label="base attitude change\nfrom the start")
    if ff.R_goal is not None:
        err = [math.degrees(Rotation.from_matrix(ff.R_goal.T @ R).magnitude()) for R in ff.poses.R]
        ax.plot(tr.t_s, err, color="tab:cyan", lw=1.5, ls="--",
                label=f"angle to the goal\nattitude ({res.base_attitude})")
    ax.set_ylabel("base attitude (deg)")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=9, frameon=False)
    for a in axes:
        for t in tr.segment_start_s[1:]:
            a.axvline(t, color="0.5", ls=":", lw=1)
    segs = len(tr.segment_durations_s)
    fig.suptitle(f"{res.start.name} -> {res.goal.name}: {tr.duration_s:.2f} s, {segs} segment"
                 f"{'s' if segs != 1 else ''}, sampled every {tr.dt_s:g} s", fontsize=14)
    fig.subplots_adjust(left=0.07, right=0.85, top=0.94, bottom=0.06, hspace=0.12)
    return fig
