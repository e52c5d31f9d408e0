"""The plan's pictures: configuration.png (start and goal in 3D) and trajectory.png (angles, clearance).

Drawn from a *scene* (:mod:`smsrs_plan.planning.output.scenes`: plain arrays and strings computed from
the plan), so this module needs no solver: numpy and matplotlib's object API with the Agg
canvas (no pyplot, no display, no global backend change). Poses are drawn in the inertial frame
Σ_I (the base where the free-floating motion puts it, :mod:`smsrs_plan.planning.attitude.physics`),
metres; angles in degrees, clearance in millimetres.
"""

from __future__ import annotations

import io
import math
from typing import Any

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from ...model.result import Result

__all__ = [
    "configuration_figure",
    "configuration_layout",
    "trajectory_figure",
    "trajectory_layout",
    "png_bytes",
    "CONFIGURATION_SIZE_PX",
    "TRAJECTORY_SIZE_PX",
    "SIDE_COLOUR",
    "AXIS_COLOUR",
    "cube_faces",
    "project",
    "screen_positions",
    "spread_labels",
]

DPI = 100
CONFIGURATION_SIZE_PX = (1600, 800)  # width, height
TRAJECTORY_SIZE_PX = (1400, 1200)
SIDE_COLOUR = {"base": "0.45", "a": "tab:blue", "b": "tab:orange"}
AXIS_COLOUR = ("tab:red", "tab:green", "tab:blue")
PNG_COMPRESS_LEVEL = 6  # zlib's level (Pillow's default for PNG)


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes at :data:`DPI`."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return buf.getvalue()


# the corners of a unit cube (x, y, z in -1/2 .. 1/2) and its six faces (corner indices)
UNIT_CUBE_CORNERS = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
)
CUBE_FACES = np.array(
    [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
)


def cube_faces(T: np.ndarray, edge_m: float) -> list[np.ndarray]:
    """The six faces (4 corners each, in Σ_b) of a cube of edge ``edge_m`` at pose ``T``."""
    world = (UNIT_CUBE_CORNERS * edge_m) @ T[:3, :3].T + T[:3, 3]
    return [world[f] for f in CUBE_FACES]


def _frame(ax, T: np.ndarray, length_m: float, *, dashed: bool, width: float) -> None:
    for k in range(3):
        tip = T[:3, 3] + length_m * T[:3, k]
        ax.plot(*np.c_[T[:3, 3], tip], color=AXIS_COLOUR[k], lw=width, ls="--" if dashed else "-")


def _draw_configuration(
    ax, scene: Result, T: np.ndarray, title: str, task_modules: set[str], *, frames: bool
) -> list[tuple[np.ndarray, str, dict]]:
    """Cubes and chain line; task modules' frames when ``frames``. Returns the labels to place:
    (3D anchor, text, text options)."""
    centres = T[:, :3, 3]
    ax.plot(*centres[scene.order].T, color="0.2", lw=1.5, zorder=1)
    labels = []
    for i, (name, side, edge) in enumerate(zip(scene.names, scene.sides, scene.edges_m)):
        poly = Poly3DCollection(
            cube_faces(T[i], edge),
            facecolor=SIDE_COLOUR[side],
            edgecolor="0.15",
            linewidths=0.6,
            alpha=0.35,
        )
        ax.add_collection3d(poly)
        labels.append(
            (
                centres[i],
                name,
                {"fontsize": 11, "fontweight": "bold" if name in task_modules else "normal"},
            )
        )
        if name in task_modules and frames:
            _frame(ax, T[i], 0.45, dashed=False, width=2.5)
    ax.set_title(title, fontsize=13)
    return labels


def project(ax) -> None:
    """Set the 3D axes' projection (``ax.M``) and position as its first draw would (view limits,
    box aspect), without drawing: the figure's size, the axes' limits and view are final."""
    ax.viewLim  # noqa: B018 - reading it applies a pending autoscale, as a draw does
    ax.apply_aspect()
    ax.M = ax.get_proj()
    ax.invM = np.linalg.inv(ax.M)


def screen_positions(ax, xyz_m: np.ndarray) -> np.ndarray:
    """Display coordinates (px) of 3D points (..., 3) on a 3D axes whose projection is set
    (:func:`project`, or a draw)."""
    from mpl_toolkits.mplot3d import proj3d

    xyz = np.asarray(xyz_m, float)
    px, py, _ = proj3d.proj_transform(
        xyz[..., 0].ravel(), xyz[..., 1].ravel(), xyz[..., 2].ravel(), ax.M
    )
    return ax.transData.transform(np.c_[px, py]).reshape(*xyz.shape[:-1], 2)


def spread_labels(
    pos_px: np.ndarray, *, gap_px: tuple[float, float] = (34.0, 18.0), rounds: int = 200
) -> np.ndarray:
    """Label positions (n, 2, display px) pushed apart until no two are closer than a label's
    size ``gap_px`` (width, height): each overlapping pair moves apart along the line joining
    them (straight up and down when they coincide)."""
    pos = np.array(pos_px, float)
    scale = np.array(gap_px, float)
    for _ in range(rounds):
        moved = False
        for i in range(len(pos)):
            for j in range(i + 1, len(pos)):
                d = (pos[j] - pos[i]) / scale
                dist = math.hypot(*d)
                if dist < 1.0:
                    direction = d / dist if dist > 1e-9 else np.array([0.0, 1.0])
                    step = 0.5 * (1.0 - dist) * direction * scale + 0.5 * direction
                    pos[i] -= step
                    pos[j] += step
                    moved = True
        if not moved:
            break
    return pos


def _place_labels(
    fig: Figure,
    ax,
    labels: list[tuple[np.ndarray, str, dict]],
    *,
    shift_px: float = 24.0,
    gap_px: tuple[float, float] = (34.0, 18.0),
) -> None:
    """Write ``labels`` just right of their 3D anchors (over the cubes), pushed apart on screen where they would
    overlap (two modules one behind the other), with a thin leader line when moved.

    Needs the figure's final size and the axes' limits and view: it projects the anchors as
    the draw will (:func:`project`), then places 2D texts in axes coordinates.
    """
    if not labels:
        return
    project(ax)
    anchor = screen_positions(ax, np.array([a for a, _, _ in labels], float))
    pos = spread_labels(anchor + np.array([shift_px, 0.0]), gap_px=gap_px)
    to_axes = ax.transAxes.inverted()
    for (_, text, options), a, p in zip(labels, anchor, pos):
        pa, aa = to_axes.transform(p), to_axes.transform(a)
        ax.text2D(
            *pa,
            text,
            transform=ax.transAxes,
            ha="left",
            va="center",
            zorder=1000,
            bbox={"facecolor": "white", "alpha": 0.6, "edgecolor": "none", "pad": 0.6},
            **options,
        )
        if math.hypot(*(p - a)) > shift_px + 6:
            ax.add_artist(
                Line2D(
                    [aa[0], pa[0]],
                    [aa[1], pa[1]],
                    transform=ax.transAxes,
                    color="0.5",
                    lw=0.7,
                    zorder=999,
                )
            )


def configuration_layout() -> Figure:
    """The figure of configuration.png before it has data: two 3D axes (start, goal) with their
    labels, box aspect, view and margins; :func:`configuration_figure` fills it (as
    :func:`trajectory_layout`, a drawer prepares one while the plan is computed)."""
    fig = Figure(figsize=(CONFIGURATION_SIZE_PX[0] / DPI, CONFIGURATION_SIZE_PX[1] / DPI))
    for k in range(2):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        for axis in "xyz":
            getattr(ax, f"set_{axis}label")(f"{axis} (m, inertial frame)")
            getattr(ax, f"set_{axis}lim")(-3.5, 3.5)  # a typical span: its ticks exist
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=22, azim=-60)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.1, top=0.9, wspace=0.02)
    return fig


def configuration_figure(scene: Result, *, layout: Figure | None = None) -> Figure:
    """Start (left) and goal (right) in 3D at one scale: modules as cubes with their attitude,
    the chain as a line; a pose or attitude task's targets as dashed frames (x red, y green,
    z blue) next to the achieved frames, a position task's target positions as crosses.

    ``scene``: :func:`smsrs_plan.planning.output.scenes.configuration_scene` of the plan; ``layout``:
    an unused :func:`configuration_layout` to fill (default: a new one)."""
    T_start, T_goal = scene.T_start, scene.T_goal
    targets, position_only = scene.targets, scene.position_only
    fig = configuration_layout() if layout is None else layout
    panels = []
    for k, (T, title, tasks) in enumerate(
        ((T_start, scene.start_title, set()), (T_goal, scene.goal_title, set(targets)))
    ):
        ax: Any = fig.axes[k]  # an Axes3D (configuration_layout)
        labels = _draw_configuration(ax, scene, T, title, tasks, frames=not position_only)
        pts = T[:, :3, 3]
        if k == 1:
            for name, Tt in targets.items():
                if position_only:
                    ax.scatter(*Tt[:3, 3], marker="x", s=90, color="k", linewidths=2)
                else:
                    _frame(ax, Tt, 0.75, dashed=True, width=1.5)
                labels.append(
                    (
                        Tt[:3, 3],
                        f"{name} target",
                        {"fontsize": 10, "color": "0.1", "style": "italic"},
                    )
                )
            pts = np.vstack([pts] + [T[None, :3, 3] for T in targets.values()])
        panels.append((ax, pts, labels))
    # one scale for both panels (equal on the three axes), each centred on its own chain
    half = max((p.max(axis=0) - p.min(axis=0)).max() for _, p, _ in panels) / 2 + 0.6
    for ax, pts, _ in panels:
        centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
        for axis, c in zip("xyz", centre):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
    handles: list[Artist] = [
        Patch(facecolor=SIDE_COLOUR[s], alpha=0.5, edgecolor="0.15", label=lab)
        for s, lab in (("base", "base module"), ("a", "side a modules"), ("b", "side b modules"))
    ]
    handles += [Line2D([], [], color="0.2", lw=1.5, label="chain (module centres)")]
    if targets and position_only:
        handles += [
            Line2D(
                [],
                [],
                color="k",
                marker="x",
                ls="",
                markersize=9,
                mew=2,
                label="task target position (bold label: task module)",
            )
        ]
    elif targets:
        handles += [
            Line2D([], [], color=AXIS_COLOUR[k], lw=2, label=f"task module frame {a}-axis")
            for k, a in enumerate("xyz")
        ]
        handles += [
            Line2D(
                [],
                [],
                color="0.3",
                lw=1.5,
                ls="--",
                label="task target frame (dashed; on the achieved one when met)",
            )
        ]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=10, frameon=False)
    fig.suptitle(scene.title, fontsize=14)
    for ax, _, labels in panels:
        _place_labels(fig, ax, labels)
    return fig


_JOINT_STYLES = ("-", "--", ":", "-.")


def _joint_colour(module: int, joint: int):
    """One hue per module (tab20c's blue, orange, green, purple groups), one shade per joint of
    it, darkest first: every joint of a side its own colour, a module's joints of one hue."""
    if module < 4 and joint < 3:
        return matplotlib.color_sequences["tab20c"][4 * module + joint]  # tab20c's colours
    return f"C{(4 + 3 * module + joint) % 10}"


_MIN_SPAN = {"q": 2.0, "qd": 1.0, "qdd": 0.5}  # deg, deg/s, deg/s²: the smallest y span drawn


_SERIES = (("q", "angle (deg)"), ("qd", "velocity (deg/s)"), ("qdd", "acceleration (deg/s²)"))


def trajectory_layout() -> Figure:
    """The figure of trajectory.png before it has data: its axes, labels, grids and margins.

    :func:`trajectory_figure` fills it. A drawer process makes one and draws it once while the
    plan is computed (the tick objects a first draw creates are then there), so that a plan's
    figure costs only its data and its own draw; the picture is the same as a new figure's."""
    fig = Figure(figsize=(TRAJECTORY_SIZE_PX[0] / DPI, TRAJECTORY_SIZE_PX[1] / DPI))
    grid = fig.add_gridspec(5, 2, height_ratios=[2, 1.4, 1.4, 1.6, 1.3])
    top = None
    for col, side in enumerate(("a", "b")):
        for row, (_, unit) in enumerate(_SERIES):
            ax = fig.add_subplot(grid[row, col], sharex=top)
            top = top or ax
            ax.set_ylabel(f"side {side} {unit}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8, labelbottom=False)
    ax = fig.add_subplot(grid[3, :], sharex=top)
    ax.set_ylabel("clearance (mm)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8, labelbottom=False)
    ax = fig.add_subplot(grid[4, :], sharex=top)
    ax.set_ylabel("base attitude (deg)", fontsize=9)
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8)
    fig.text(
        0.5,
        0.945,
        "hue: the module the joints lead to; shade and line style: its 1st, 2nd, "
        "3rd joint; dashed grey: ± velocity and acceleration limits",
        ha="center",
        fontsize=9,
        color="0.3",
    )
    fig.subplots_adjust(left=0.06, right=0.985, top=0.91, bottom=0.055, hspace=0.42, wspace=0.16)
    return fig


def _wheel_panel(ax, tr) -> None:
    """The reaction wheels' momentum and torque as shares of their capacity (right axis)."""
    w = ax.twinx()
    h, tau = tr.wheel_shares
    w.plot(tr.t_s, 100 * h, color="tab:purple", lw=1.5, label="wheels: momentum")
    w.plot(tr.t_s, 100 * tau, color="tab:olive", lw=1.5, label="wheels: torque")
    w.axhline(100.0, color="0.4", ls="--", lw=1, label="their capacity")
    w.set_ylim(0.0, 110.0)
    w.set_ylabel("% of capacity", fontsize=9)
    w.tick_params(labelsize=8)
    w.legend(loc="upper right", fontsize=8, frameon=True, framealpha=0.85)


def _joint_panels(panels: Any, tr: Result, side: str) -> None:
    """The angle, velocity and acceleration panels of one side (the next three of ``panels``)."""
    values_of = {
        "q": (np.degrees(tr.q_rad), None),
        "qd": (np.degrees(tr.qd_rad_s), np.degrees(tr.velocity_max_rad_s)),
        "qdd": (np.degrees(tr.qdd_rad_s2), np.degrees(tr.acceleration_max_rad_s2)),
    }
    names = tr.joint_names
    groups = tr.joint_groups[side]
    joints = [k for _, ks in groups for k in ks]
    still = not joints or np.ptp(np.degrees(tr.q_rad[:, joints]), axis=0).max() < 1e-6
    for row, (key, _) in enumerate(_SERIES):
        values, limit = values_of[key]
        ax = next(panels)
        for g, (module, ks) in enumerate(groups):
            for n, k in enumerate(ks):
                ax.plot(
                    tr.t_s,
                    values[:, k],
                    color="0.4" if still else _joint_colour(g, n),
                    lw=1.4,
                    ls=_JOINT_STYLES[n % len(_JOINT_STYLES)],
                    label=f"{names[k]} ({module})",
                )
        if limit is not None and joints:
            for sign in (1, -1):
                ax.axhline(sign * limit[joints].max(), color="0.4", lw=0.8, ls=(0, (4, 4)))
        lo, hi = ax.get_ylim()
        if still or hi - lo < _MIN_SPAN[key]:
            mid = float(values[:, joints].mean()) if joints else 0.0
            span = max(
                _MIN_SPAN[key],
                abs(limit[joints].max()) * 2.2 if limit is not None and still and joints else 0.0,
            )
            ax.set_ylim(mid - span / 2, mid + span / 2)
        if row == 0:
            ax.set_title(f"side {side}" + (": does not move" if still else ""), fontsize=12)
            if joints and not still:
                ax.legend(
                    loc="upper center",
                    bbox_to_anchor=(0.5, -0.03),
                    fontsize=7.5,
                    ncol=min(4, len(groups)),
                    frameon=False,
                    columnspacing=1.0,
                    handlelength=2.4,
                )


def _clearance_panel(ax: Any, tr: Result) -> None:
    """The smallest clearances over the motion, the certified bound and zero, mm."""
    ax.plot(
        tr.t_s,
        tr.clearance_varying_m * 1e3,
        color="tab:purple",
        lw=2,
        label="smallest over the pairs that move relative to each other",
    )
    ax.plot(
        tr.t_s,
        tr.clearance_m * 1e3,
        color="k",
        lw=1.2,
        label="smallest over all pairs (neighbours keep a fixed gap)",
    )
    ax.axhline(
        tr.clearance_lower_bound_m * 1e3,
        color="tab:green",
        ls=":",
        lw=1.5,
        label="certified lower bound over the motion",
    )
    ax.axhline(0.0, color="tab:red", lw=1.2, label="zero (contact)")
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.legend(
        loc="center left", bbox_to_anchor=(0.005, 0.5), fontsize=8, frameon=True, framealpha=0.85
    )


def _attitude_panel(ax: Any, tr: Result) -> None:
    """The base's attitude change in Σ_I (and its angle to the goal attitude), deg."""
    ax.plot(
        tr.t_s,
        tr.attitude_change_deg,
        color="tab:brown",
        lw=2,
        label="base attitude change from the start (inertial frame)",
    )
    if tr.to_goal_deg is not None:
        ax.plot(
            tr.t_s,
            tr.to_goal_deg,
            color="tab:cyan",
            lw=1.5,
            ls="--",
            label=f"angle to the goal attitude (--base-attitude {tr.base_attitude})",
        )
    ax.legend(loc="upper left", fontsize=8, frameon=True, framealpha=0.85)
    if tr.get("wheel_shares") is not None:  # reaction wheels hold the base: their load
        _wheel_panel(ax, tr)


def trajectory_figure(scene: Result, *, layout: Figure | None = None) -> Figure:
    """Per side (columns a, b): joint angles, velocities and accelerations against time, one
    colour per module the joints lead to and one line style per joint of it; below, the smallest
    pair clearance, and the base's attitude change in Σ_I (free-floating motion; with
    ``--base-attitude keep|target`` also its angle to the goal attitude). A side that does not
    move is drawn on a fixed ±1 deg span and says so (else the axis would autoscale to 1e-10 deg
    of rounding noise).

    ``scene``: :func:`smsrs_plan.planning.output.scenes.trajectory_scene` of the plan; ``layout``: an
    unused :func:`trajectory_layout` to fill (default: a new one)."""
    tr = scene
    fig = trajectory_layout() if layout is None else layout
    panels = iter(fig.axes)
    for side in ("a", "b"):
        _joint_panels(panels, tr, side)
    _clearance_panel(next(panels), tr)
    _attitude_panel(next(panels), tr)
    for a in fig.axes:
        for t in tr.segment_start_s[1:]:
            a.axvline(t, color="0.5", ls=":", lw=1)
    fig.suptitle(tr.title, fontsize=14)
    return fig
