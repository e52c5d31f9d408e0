"""The files of a plan (trajectory.csv, plan.json, the plots) and how they are put in place.

Degrees in the files (they are meant for people and control engineers), joint-vector order of docs/design.md.
:func:`write_plan_files` puts the whole set in place or nothing
(:func:`~smsrs_plan.model.files.write_folder`): the folder is written complete under a temporary
sibling name and renamed into place; an existing plan folder is swapped with it atomically, so a
kill at any moment leaves the old complete plan or the new one. :func:`check_plan_dir` checks
``--out`` before any computation.
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
from pathlib import Path

import numpy as np

from ...model.result import Result
from ...model.rotations import rotation_angle_deg
from ...writing import check_output_dir, name_as_file_part, write_folder
from ..result import PlanResult

__all__ = [
    "CSV_COLUMNS",
    "trajectory_csv",
    "plan_document",
    "package_versions",
    "write_plan_files",
    "check_plan_dir",
    "PLAN_FILES",
    "default_plan_dir",
    "write_plan",
    "WrittenPlan",
]

PLAN_FILES = (
    "trajectory.csv",
    "configuration.png",
    "trajectory.png",
    "plan.json",
)  # plan.json last
_FILMS = ("animation.gif", "animation.mp4")  # planning/animation.py: a previous plan's film
_VIEWER = ("plan.html",)  # viewer.VIEWER_FILE: the plan in a browser (--no-viewer skips it)
_PACKAGES = ("smsrs-plan", "numpy", "scipy", "casadi", "cma", "ruckig", "matplotlib")


CSV_COLUMNS = (
    ("q_deg", "q_rad"),
    ("qd_deg_s", "qd_rad_s"),
    ("qdd_deg_s2", "qdd_rad_s2"),
    ("qddd_deg_s3", "qddd_rad_s3"),
)


# a plan whose reaction wheels hold the base: their momentum and torque, base-frame axes
WHEEL_COLUMNS = tuple(f"wheel_{q}{a}_{u}" for q, u in (("h", "N_m_s"), ("tau", "N_m"))
                      for a in "xyz")  # fmt: skip


def trajectory_csv(res: PlanResult) -> str:
    """``t_s``, then per joint ``<joint>_q_deg``, ``_qd_deg_s``, ``_qdd_deg_s2``, ``_qddd_deg_s3``,
    then the base attitude in the inertial frame, ``base_qw,base_qx,base_qy,base_qz`` (unit
    quaternion, Σ_b → Σ_I, free-floating motion); when reaction wheels hold the base, their
    momentum and torque (:data:`WHEEL_COLUMNS`, N m s and N m, Σ_b).

    One row per sample of the regular grid (``t_s = k·dt``; the last row is at rest on the goal,
    up to one period after the motion ends). Numbers are written in Python's shortest form that
    reads back to the same double (``0.1``, not ``0.10000000000000001``).
    """
    tr = res.trajectory
    names = res.chain.joint_names
    header = ["t_s"] + [f"{j}_{col}" for j in names for col, _ in CSV_COLUMNS]
    header += ["base_qw", "base_qx", "base_qy", "base_qz"]
    stacked = np.stack([np.degrees(tr[attr]) for _, attr in CSV_COLUMNS], axis=2).reshape(
        tr.t_s.size, -1
    )
    ff = res.free_floating
    columns = [tr.t_s, stacked, ff.poses.quaternion_wxyz]
    if ff.get("held"):  # the reaction wheels that hold the base, per sample, Σ_b
        header += list(WHEEL_COLUMNS)
        columns += [ff.wheel_momentum_N_m_s, ff.wheel_torque_N_m]
    table = np.column_stack(columns)
    out = io.StringIO()
    out.write(",".join(header) + "\n")
    for row in table.tolist():
        out.write(",".join(map(repr, row)) + "\n")
    return out.getvalue()


def package_versions() -> dict[str, str]:
    from importlib import metadata  # here: plan.json is made while the pictures are drawn

    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _deg(q) -> list[float]:
    return [float(v) for v in np.degrees(np.asarray(q, float))]


def _endpoint(ep, q_rad, ik) -> dict:
    out = {"name": ep.name, "kind": ep.kind, "source": ep.source, "q_deg": _deg(q_rad)}
    if ik is not None:
        out["ik"] = ik.to_json_dict()
    return out


def _selection(res: PlanResult) -> dict | None:
    """plan.json's ``ik_select``: how the goal's configuration was chosen (None: a goal state)."""
    if res.nearest is not None:
        n = res.nearest
        return {
            "mode": "nearest",
            "message": n.message,
            "fitness_tol": res.options.fitness_tol,
            "fitness": n.fun,
            "best_fitness": n.best_fun,
            "distance_from_start_deg": math.degrees(n.distance_rad),
            "best_distance_from_start_deg": math.degrees(n.best_distance_rad),
            "best_q_deg": _deg(res.ik_best.q_rad),
            "task_equalities": n.equalities,
            "ipopt_rounds": n.runs,
        }
    return {"mode": "best"} if res.ik is not None else None


_PATH_KEYS = (
    "knots",
    "attempts",
    "planner",
    "n_state_checks",
    "n_motion_checks",
    "n_configurations",
)


def _path_record(res: PlanResult) -> dict | None:
    """plan.json's ``path_optimisation``: how the waypoints were found (None: the straight
    segment)."""
    if res.path is None:
        return None
    path = {
        "method": res.options.path_method,
        "message": res.path.message,
        "timing_s": res.path.timing_s,
    }
    path.update({key: res.path[key] for key in _PATH_KEYS if key in res.path})
    return path


def plan_document(res: PlanResult) -> dict:
    """The content of plan.json: degrees, metres, seconds; joint-vector order of docs/design.md."""
    chain, tr, c = res.chain, res.trajectory, res.check
    dq = np.degrees(np.abs(res.joint_motion_rad))
    return {
        "start": _endpoint(res.start, res.q_start_rad, res.start_ik),
        "goal": _endpoint(res.goal, res.q_goal_rad, None),
        "ik": res.ik.to_json_dict() if res.ik is not None else None,
        "ik_select": _selection(res),
        "joint_names": list(chain.joint_names),
        "joint_motion_deg": _deg(res.joint_motion_rad),
        "total_joint_motion_deg": float(dq.sum()),
        "max_joint_motion_deg": float(dq.max()),
        "duration_s": float(tr.duration_s),
        "dt_s": tr.dt_s,
        "samples": int(tr.t_s.size),
        "segments": len(res.waypoints_rad) - 1,
        "segment_durations_s": [float(v) for v in tr.segment_durations_s],
        "waypoints_q_deg": [_deg(w) for w in res.waypoints_rad],
        "trajectory_mode": tr.mode,
        "waypoint_velocities_deg_s": [_deg(v) for v in tr.waypoint_velocities_rad_s],
        "rest_to_rest_duration_s": float(tr.rest_to_rest_duration_s),
        "direct_segment_collision_free": res.direct,
        "direct_segment_check": res.direct_check.message,
        "path_optimisation": _path_record(res),
        "collision_free_certified": c.success,
        "certified_motion": (
            "timed" if tr.mode in ("nonstop", "along-path") else "piecewise straight path"
        ),
        # clearances of the module pairs that move relative to each other (kinematics.moving)
        "min_clearance_m": c.min_clearance_m,
        "clearance_lower_bound_m": c.clearance_lower_bound_m,
        "closest_pair": c.closest_pair,
        "clearance_margin_m": res.options.clearance_margin_m,
        "goal_reached": res.ik.reached if res.ik is not None else True,
        "motion_check": {"message": c.message, "checks": c.n_checks},
        "limits": {
            "q_min_deg": _deg(chain.q_min_rad),
            "q_max_deg": _deg(chain.q_max_rad),
            "velocity_max_deg_s": _deg(chain.velocity_max_rad_s),
            "acceleration_max_deg_s2": _deg(chain.acceleration_max_rad_s2),
            "jerk_max_deg_s3": _deg(chain.jerk_max_rad_s3),
        },
        "chain": {"name": chain.name, "source": chain.source},
        "units_and_frames": {
            "angles": "degrees; joint-vector order of joint_names (side a from the base outward, "
            "then side b)",
            "ik.pairs": "errors of the pose of module `to` relative to module `from`: position "
            "error (m) of the relative position expressed in the frame of `from`, "
            "attitude error (deg) of the relative rotation",
            "poses": "module poses and clearances in the base module's frame",
            "trajectory.csv": "t_s (s) on a regular grid of dt_s, then per joint q_deg, qd_deg_s, "
            "qdd_deg_s2, qddd_deg_s3; the last row is at rest on the goal",
        },
        "seed": res.options.seed,
        "method": res.options.method,
        "iterations": res.options.iterations,
        "timing_s": res.timing_s,
        "free_floating": _free_floating(res),
        "versions": package_versions(),
        "files": list(PLAN_FILES),
    }


def check_plan_dir(out_dir: str | os.PathLike) -> Path:
    """OutputError now, before any computation, if ``out_dir`` cannot receive a plan: a file or
    dangling link in the way, no permission, a read-only file system, a name too long, or an
    existing folder holding something else than a plan's files."""
    return check_output_dir(out_dir, replaceable=PLAN_FILES + _FILMS + _VIEWER)


def _path_geometry(res: PlanResult) -> str:
    """What path the base's motion was integrated along (plan.json's ``path_geometry``)."""
    if res.options.base_attitude != "free":
        return (
            "the smooth base-attitude path (a quintic B-spline, attitude_path."
            "control_points_q_deg) timed along itself, integrated along the trajectory's samples"
        )
    if res.trajectory.mode == "nonstop":
        return (
            "the trajectory as generated: a non-stop timed motion through the waypoints (it "
            "leaves the straight segments between them), integrated along its samples"
        )
    return "the trajectory as generated (rest-to-rest straight segments between the waypoints)"


def _free_floating(res: PlanResult) -> dict:
    """The ``free_floating`` object of plan.json (degrees, metres, seconds, SI): the plan's
    free-floating report (:func:`~smsrs_plan.planning.attitude.physics.free_floating_report`
    and what the plan added to it), serialised."""
    ff = res.free_floating
    poses = ff.poses
    R0, Rf = poses.R[0], ff.R_final
    doc = {
        "base_attitude": res.options.base_attitude,
        "mass_properties": ff.mass_properties,
        "total_mass_kg": ff.total_mass_kg,
        "base_rotation_start": R0.tolist(),
        "base_position_start_m": poses.p_m[0].tolist(),
        "base_rotation_final": Rf.tolist(),
        "base_quaternion_final_wxyz": poses.quaternion_wxyz[-1].tolist(),
        "base_attitude_change_deg": rotation_angle_deg(R0.T @ Rf),
        "base_position_final_m": ff.p_final_m.tolist(),
        "com_drift_m": poses.com_drift_m,
        "peak_base_rate_deg_s": math.degrees(float(ff.base_rate_rad_s.max())),
        "hold_momentum_peak_N_m_s": float(ff.hold_momentum_N_m_s.max()),
        "integration": {
            "samples": int(len(poses.R)),
            "method": "midpoint exponential map, 4 steps per sample interval along the cubic Hermite curve through the trajectory samples (q, qd)",
            "final_attitude_error_estimate_deg": ff.integration_error_deg,
        },
        "path_geometry": _path_geometry(res),
        "frames": "rotations map base-frame components to the inertial frame; positions in the "
        "inertial frame, metres",
    }
    if ff.R_goal is not None:
        doc["goal_attitude"] = {
            "rotation": np.asarray(ff.R_goal).tolist(),
            "matches": ff.goal_matches,
            "final_error_deg": ff.goal_attitude_error_deg,
            "tolerance_deg": ff.goal_tolerance_deg,
        }
    doc["path_joint_motion_deg"] = float(
        np.degrees(np.abs(np.diff(res.waypoints_rad, axis=0)).sum())
    )
    if ff.attitude_path is not None:
        ap = ff.attitude_path
        doc["attitude_path"] = {
            "message": ap.message,
            "degree": ap.path.degree,
            "control_points_q_deg": [_deg(p) for p in ap.path.control_points_rad],
            "path_attitude_error_deg": ap.attitude_error_deg,
            "iterations": ap.iterations,
            "timing_s": ap.timing_s,
        }
        if res.options.base_attitude == "hold" and ff.held:
            doc["hold"] = _wheels_document(res)
        elif res.options.base_attitude == "hold":
            doc["hold"] = {
                "band_deg": math.degrees(res.options.attitude_band_rad),
                "largest_excursion_deg": float(ff.poses.attitude_change_deg.max()),
                "path_certified_excursion_deg": math.degrees(ap.band.bound_rad),
                "path_sampled_excursion_deg": math.degrees(ap.band.sampled_max_rad),
                "what": "largest_excursion_deg: the base's largest angle from its start attitude "
                "over the trajectory's samples (integrated along them); path_certified: a bound "
                "over every point of the path the motion follows exactly (certified between "
                "checked points, as the clearance is), path_sampled: the largest checked",
            }
        doc["free_reference"] = ff.free_reference
    return doc


def _wheels_document(res: PlanResult) -> dict:
    """plan.json's ``free_floating.hold`` of a plan whose base the reaction wheels hold."""
    ff, ctl = res.free_floating, res.chain.attitude_control
    return {
        "band_deg": math.degrees(res.options.attitude_band_rad),
        "held_by": "reaction wheels",
        "largest_excursion_deg": float(ff.poses.attitude_change_deg.max()),
        "path": ff.attitude_path.kind,
        "wheels": ctl.document(),
        "momentum_peak_N_m_s": float(np.linalg.norm(ff.wheel_momentum_N_m_s, axis=1).max()),
        "torque_peak_N_m": float(np.linalg.norm(ff.wheel_torque_N_m, axis=1).max()),
        "momentum_share": ff.wheel_momentum_share,
        "torque_share": ff.wheel_torque_share,
        "wheel_momentum_N_m_s": ff.wheel_momentum_N_m_s.tolist(),
        "wheel_torque_N_m": ff.wheel_torque_N_m.tolist(),
        "what": "the wheels' momentum (relative to the base) and the torque their motors give "
        "them (the base takes its opposite), per sample, in the base frame; the base does not "
        "turn (they absorb H(q) qd); shares: the largest fraction of a limit at the samples",
    }


def write_plan_files(out_dir: str | os.PathLike, files: dict[str, bytes | str]) -> Path:
    """Put ``files`` (name → content) into ``out_dir``, all or nothing (see the module docstring);
    an existing ``out_dir`` is replaced only when it holds nothing but a plan's files (those of
    PLAN_FILES and of ``files``)."""
    return write_folder(
        out_dir, files, replaceable=tuple(dict.fromkeys([*PLAN_FILES, *_FILMS, *_VIEWER, *files]))
    )


class WrittenPlan(Result):
    """What :func:`write_plan` wrote: ``path`` (the folder), ``files`` (its file names, plan.json
    last) and ``document`` (the content of plan.json)."""


def default_plan_dir(res: PlanResult) -> Path:
    """The folder a plan goes to when none is given: ``out/<start name>-to-<goal name>``, the
    names made safe as parts of one folder name (``model.files.name_as_file_part``): a name
    holding ``/`` or ``..`` (a plan.json's ``goal.name``) stays a name, inside ``out``."""
    start, goal = name_as_file_part(res.start.name), name_as_file_part(res.goal.name)
    return Path("out") / f"{start}-to-{goal}"


def write_plan(
    res: PlanResult,
    out_dir: str | os.PathLike | None = None,
    *,
    animation: bool = True,
    viewer: bool = True,
) -> WrittenPlan:
    """Write the folder of a plan, as ``smsrs-plan plan`` does: trajectory.csv, configuration.png,
    trajectory.png, the film (``animation``: animation.gif, or animation.mp4 with ffmpeg), the
    page (``viewer``: plan.html, :mod:`.viewer`) and plan.json, all or nothing
    (:func:`write_plan_files`). ``out_dir`` None: :func:`default_plan_dir`. OutputError when the
    folder cannot receive them."""
    from .drawers import start_rendering
    from .viewer import VIEWER_FILE, plan_page

    out = default_plan_dir(res) if out_dir is None else Path(out_dir)
    check_plan_dir(out)
    pictures = start_rendering(res, animation=animation)  # drawn while the text files are made
    csv, doc = trajectory_csv(res), plan_document(res)
    page = plan_page(res) if viewer else None
    files: dict[str, bytes | str] = {"trajectory.csv": csv}
    files.update(pictures.files())
    if page is not None:
        files[VIEWER_FILE] = page
    doc["files"] = [*files, "plan.json"]
    files["plan.json"] = json.dumps(doc, indent=2) + "\n"
    write_plan_files(out, files)
    return WrittenPlan(path=out, files=list(doc["files"]), document=doc)
