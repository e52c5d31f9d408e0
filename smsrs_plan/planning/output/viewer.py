"""plan.html: the plan in a browser, one self-contained file that works offline.

The page shows the satellite in the inertial frame Σ_I (the modules as cubes, the base frame,
the closest moving pair joined), a time slider with play/pause at a chosen speed, and beside it,
on the same time cursor, the joint angles and rates against their limits, the clearance of the
moving pairs (certified bound, margin), the base's attitude excursion (its band when the plan
has one) and, when the chain has reaction wheels, their momentum and torque against capacity.

Two steps, as for the pictures (:mod:`.scenes`): :func:`page_data` turns a plan into plain
numbers (module poses in Σ_I per sample, the curves, the limits: the page's *data*, one JSON
object), made either from a :class:`~smsrs_plan.planning.result.PlanResult`
(:func:`plan_page_data`, what ``smsrs-plan plan`` writes) or from a plan folder's plan.json and
trajectory.csv (:func:`folder_page_data`, ``smsrs-plan view``); :func:`page_html` puts that data,
plotly.js (its gl3d bundle, vendored in ``viewer_page/`` with its licence) and the page's own
script (``viewer_page/viewer.js``) into one HTML file. This module imports no solver at the top.
"""

from __future__ import annotations

import functools
import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .scenes import module_table

if TYPE_CHECKING:  # numpy too: imported by the functions that compute
    import numpy as np

    from ...model.chain import Chain
    from ..result import PlanResult

__all__ = [
    "VIEWER_FILE",
    "MAX_PAGE_SAMPLES",
    "page_data",
    "plan_page_data",
    "folder_page_data",
    "page_html",
    "plan_page",
]

VIEWER_FILE = "plan.html"
# samples the page holds at most (every k-th of trajectory.csv and the last): a 10 s plan at
# the default 0.1 s has 101; 1001 keep a 25-module page near 2.5 MB
MAX_PAGE_SAMPLES = 1001
_ASSETS = Path(__file__).with_name("viewer_page")
_ROTATION_DIGITS = 7  # the targets' frames
_DATA_ID = "smsrs-plan-data"
PLOTLY_FILE = "plotly-gl3d.min.js"  # npm plotly.js-gl3d-dist-min 4.1.1 (MIT, LICENSE-plotly.js)


def _rounded(a: Any, digits: int) -> list:
    import numpy as np

    return np.round(np.asarray(a, float), digits).tolist()


def _packed(a: Any) -> dict[str, Any]:
    """A large array for the page: its ``shape`` and its values as little-endian float32,
    base64 (``f32``): 0.3 µm at 5 m, a third of the JSON text, and no float formatting."""
    import base64

    import numpy as np

    a = np.asarray(a, float)
    return {"shape": list(a.shape), "f32": base64.b64encode(a.astype("<f4").tobytes()).decode()}


def page_samples(n: int, max_samples: int = MAX_PAGE_SAMPLES) -> np.ndarray:
    """Indices of the trajectory samples the page holds: every k-th (k the smallest stride that
    keeps at most ``max_samples``) and the last."""
    import numpy as np

    stride = max(1, math.ceil((n - 1) / max(1, max_samples - 1) - 1e-9))
    idx = np.arange(0, n, stride)
    return idx if idx[-1] == n - 1 else np.r_[idx, n - 1]


def _clearances(chain: Chain, Q_rad: np.ndarray) -> dict[str, Any]:
    """Per sample: the smallest clearance of the pairs that move relative to each other, its
    pair (module indices) and the smallest over all pairs (neighbours' fixed gap), metres."""
    import numpy as np

    from ...model.kinematics import module_pairs, pair_clearances_m
    from .scenes import closest_moving_pairs

    k, moving = closest_moving_pairs(chain, Q_rad)
    every = np.atleast_2d(pair_clearances_m(chain, Q_rad)).min(axis=1)
    pairs = np.array(module_pairs(chain))[k].reshape(-1, 2)
    return {
        "moving_m": _rounded(moving, 7),
        "all_m": _rounded(every, 7),
        "pair": pairs.tolist(),
    }


def _wheels(h: Any, tau: Any, capacity: dict) -> dict[str, Any]:
    """The reaction wheels' curves for the page: their momentum ``h`` (N m s) and torque ``tau``
    (N m), (N, 3) per sample in Σ_b, and ``capacity`` as plan.json's
    ``free_floating.hold.wheels`` says it (``momentum_max_N_m_s``, ``torque_max_N_m``: one
    number, a bound of the norm, or one per base axis)."""
    return {
        "momentum_N_m_s": _rounded(h, 7),
        "torque_N_m": _rounded(tau, 7),
        "momentum_capacity_N_m_s": capacity.get("momentum_max_N_m_s"),
        "torque_capacity_N_m": capacity.get("torque_max_N_m"),
    }


def _hold_band_deg(hold: Any) -> float | None:
    """The band of plan.json's ``free_floating.hold`` (deg), None when it holds none."""
    band = hold.get("band_deg") if isinstance(hold, dict) else None
    return float(band) if isinstance(band, (int, float)) and not isinstance(band, bool) else None


def page_data(
    chain: Chain,
    *,
    t_s: np.ndarray,
    q_rad: np.ndarray,
    qd_rad_s: np.ndarray,
    R_base: np.ndarray,
    p_base_m: np.ndarray,
    targets: dict[str, np.ndarray],
    position_only: bool,
    texts: dict[str, Any],
    clearance_margin_m: float,
    clearance_lower_bound_m: float | None,
    to_goal_deg: np.ndarray | None = None,
    attitude_band_deg: float | None = None,
    wheels: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The page's data (one JSON object) from the samples of a plan: ``t_s`` (N,), ``q_rad`` and
    ``qd_rad_s`` (N, joints), the base's pose in Σ_I ``R_base`` (N, 3, 3, Σ_b → Σ_I) and
    ``p_base_m`` (N, 3); the goal's ``targets`` (module name → 4x4 in Σ_I); ``texts`` (title,
    start, goal, summary lines); the margin and certified bound (m); the optional base angle to
    the goal attitude (deg, N), attitude band (deg) and wheel curves (:func:`_wheels`).

    Poses and joint curves are float32 (:func:`_packed`), the rest rounded; at most :data:`MAX_PAGE_SAMPLES`
    samples (:func:`page_samples`)."""
    import numpy as np

    from ...model.kinematics import module_poses
    from ...model.rotations import rotation_angle_deg

    idx = page_samples(len(t_s))
    Q = np.asarray(q_rad, float)[idx]
    T_base = np.tile(np.eye(4), (len(idx), 1, 1))
    T_base[:, :3, :3], T_base[:, :3, 3] = np.asarray(R_base)[idx], np.asarray(p_base_m)[idx]
    poses = np.einsum("fij,fmjk->fmik", T_base, np.array([module_poses(chain, q) for q in Q]))
    excursion = [rotation_angle_deg(T_base[0, :3, :3].T @ T[:3, :3]) for T in T_base]
    deg = np.degrees
    return {
        "format": "smsrs-plan viewer 1",
        "texts": texts,
        "modules": module_table(chain),
        "joint_names": list(chain.joint_names),
        "t_s": _rounded(np.asarray(t_s)[idx], 9),
        "sample_index": idx.tolist(),  # the row of trajectory.csv (0: the first sample)
        "positions_m": _packed(poses[:, :, :3, 3]),  # (N, modules, 3), Σ_I
        "rotations": _packed(poses[:, :, :3, :3]),  # (N, modules, 3, 3)
        "base_position_m": _packed(T_base[:, :3, 3]),
        "base_rotation": _packed(T_base[:, :3, :3]),
        "targets": {
            name: _rounded(T, _ROTATION_DIGITS) for name, T in sorted((targets or {}).items())
        },
        "position_only": bool(position_only),
        "q_deg": _packed(deg(Q)),
        "qd_deg_s": _packed(deg(np.asarray(qd_rad_s, float)[idx])),
        "limits": {
            "q_min_deg": _rounded(deg(chain.q_min_rad), 6),
            "q_max_deg": _rounded(deg(chain.q_max_rad), 6),
            "velocity_max_deg_s": _rounded(deg(chain.velocity_max_rad_s), 6),
        },
        "clearance": {
            **_clearances(chain, Q),
            "margin_m": float(clearance_margin_m),
            "certified_bound_m": None
            if clearance_lower_bound_m is None
            else float(clearance_lower_bound_m),
        },
        "attitude": {
            "excursion_deg": _rounded(excursion, 6),
            "to_goal_deg": None
            if to_goal_deg is None
            else _rounded(np.asarray(to_goal_deg)[idx], 6),
            "band_deg": None if attitude_band_deg is None else float(attitude_band_deg),
        },
        "wheels": None
        if wheels is None
        else {  # the per-sample curves at the page's samples, the capacities as they are
            k: [v[i] for i in idx.tolist()] if isinstance(v, list) and len(v) == len(t_s) else v
            for k, v in wheels.items()
        },
    }


def _texts(
    start: str, goal: str, chain: Chain, duration_s: float, mode: str, certified: bool
) -> dict:
    return {
        "title": f"{start} -> {goal} on {chain.name}: {duration_s:.2f} s",
        "start": start,
        "goal": goal,
        "base_attitude": mode,
        "certified": bool(certified),
    }


def plan_page_data(res: PlanResult) -> dict[str, Any]:
    """The page's data of a plan just made (what ``smsrs-plan plan`` writes into plan.html)."""
    from .scenes import configuration_scene, trajectory_scene

    tr, ff, mode = res.trajectory, res.free_floating, res.options.base_attitude
    wheels = None
    if ff.get("held"):  # reaction wheels hold the base (--base-attitude hold, attitude_control)
        ctl = res.chain.attitude_control
        assert ctl is not None  # a held base has wheels
        wheels = _wheels(ff.wheel_momentum_N_m_s, ff.wheel_torque_N_m, ctl.document())
    config = configuration_scene(res)
    curves = trajectory_scene(res)
    return page_data(
        res.chain,
        t_s=tr.t_s,
        q_rad=tr.q_rad,
        qd_rad_s=tr.qd_rad_s,
        R_base=ff.poses.R,
        p_base_m=ff.poses.p_m,
        targets=config.targets,
        position_only=config.position_only,
        texts=_texts(
            res.start.name,
            res.goal.name,
            res.chain,
            tr.duration_s,
            res.options.base_attitude,
            res.check.success,
        ),
        clearance_margin_m=res.options.clearance_margin_m,
        clearance_lower_bound_m=res.check.clearance_lower_bound_m,
        # keep: the goal attitude is the start's, the angle to it the turn itself
        to_goal_deg=None if res.options.base_attitude == "keep" else curves.to_goal_deg,
        attitude_band_deg=math.degrees(res.options.attitude_band_rad) if mode == "hold" else None,
        wheels=wheels,
    )


def _folder_targets(folder: Any, T_goal: np.ndarray) -> tuple[dict, bool]:
    """The goal case's targets placed in Σ_I (as configuration.png draws them) for a plan
    folder whose goal is a case that can still be read; else none."""
    import logging
    import warnings

    from ...model.cases import load_case
    from ...model.files import InputError
    from .scenes import targets_placed

    goal = folder.document.get("goal") or {}
    if goal.get("kind") != "case":
        return {}, False
    source = goal.get("source")
    try:
        name = source if isinstance(source, str) and Path(source).is_file() else goal.get("name")
        with warnings.catch_warnings():  # the plan said them when it was made
            warnings.simplefilter("ignore")
            case = load_case(str(name), folder.chain)
    except (InputError, OSError, TypeError, ValueError) as err:
        logging.getLogger("smsrs_plan").warning(
            f"warning: plan.html without the goal's targets: {err}"
        )
        return {}, False
    return targets_placed(folder.chain, case, T_goal), case.error == "position"


def folder_page_data(folder: Any, p_base_m: Any) -> dict[str, Any]:
    """The page's data of a plan folder (a ``PlanFolder`` of
    :func:`smsrs_plan.sim.mujoco.read_plan_folder`: plan.json and trajectory.csv): the base's
    attitude is trajectory.csv's quaternion, its position ``p_base_m`` (N, 3, m, Σ_I) the
    caller's (``smsrs-plan view`` integrates it again from the plan's start pose with
    :func:`~smsrs_plan.planning.attitude.physics.base_poses`, the planner's own integration,
    so that this module loads no dynamics)."""
    import numpy as np

    from ...model.kinematics import module_poses
    from ...model.rotations import quaternion_to_matrix, rotation_angle_deg

    doc, chain = folder.document, folder.chain
    R = quaternion_to_matrix(folder.base_quaternion_wxyz)
    p = np.asarray(p_base_m, float)
    T_goal = np.tile(np.eye(4), (len(chain.modules), 1, 1))
    T_goal[:, :3, :3], T_goal[:, :3, 3] = R[-1], p[-1]
    targets, position_only = _folder_targets(folder, T_goal @ module_poses(chain, folder.q_rad[-1]))
    ff = doc.get("free_floating") or {}
    goal_R = (ff.get("goal_attitude") or {}).get("rotation")
    if ff.get("base_attitude") == "keep":  # as plan_page_data
        goal_R = None
    to_goal = None
    hold, wheels = ff.get("hold") or {}, None
    if folder.get("wheel_momentum_N_m_s") is not None:  # trajectory.csv's wheel columns
        capacity = hold.get("wheels")
        capacity = capacity if isinstance(capacity, dict) else {}
        wheels = _wheels(folder.wheel_momentum_N_m_s, folder.wheel_torque_N_m, capacity)
    if goal_R is not None:
        G = np.asarray(goal_R, float)
        to_goal = np.array([rotation_angle_deg(G.T @ Rk) for Rk in R])
    return page_data(
        chain,
        t_s=folder.t_s,
        q_rad=folder.q_rad,
        qd_rad_s=folder.qd_rad_s,
        R_base=R,
        p_base_m=p,
        targets=targets,
        position_only=position_only,
        texts=_texts(
            str(doc["start"].get("name")),
            str(doc["goal"].get("name")),
            chain,
            float(doc.get("duration_s", folder.t_s[-1])),
            str(ff.get("base_attitude", "")),
            bool(doc.get("collision_free_certified")),
        ),
        clearance_margin_m=float(doc.get("clearance_margin_m", 0.0)),
        clearance_lower_bound_m=doc.get("clearance_lower_bound_m"),
        to_goal_deg=to_goal,
        attitude_band_deg=_hold_band_deg(hold),
        wheels=wheels,
    )


@functools.cache
def _asset(name: str) -> bytes:
    """A file of ``viewer_page/`` (read once per process)."""
    return (_ASSETS / name).read_bytes()


def _script_safe(text: str) -> str:
    """``text`` that cannot end the <script> element it is put in (``</script`` written
    ``<\\/script``, the same text to JavaScript and to JSON)."""
    return re.sub(r"</(script)", r"<\\/\1", text, flags=re.IGNORECASE)


def page_html(data: dict[str, Any]) -> bytes:
    """The whole page (UTF-8): the template with its style, plotly.js, the data and the page's
    script inlined, so no request leaves the file. plotly.js goes in as it is (it holds no
    ``</script``: tested), everything else through :func:`_script_safe`."""
    import html

    payload = json.dumps(data, separators=(",", ":"), allow_nan=False)
    parts = {
        "title": html.escape(str(data["texts"]["title"])).encode(),
        "style": _asset("viewer.css"),
        "plotly": _asset(PLOTLY_FILE),
        "data_id": _DATA_ID.encode(),
        "data": _script_safe(payload).encode(),
        "viewer": _script_safe(_asset("viewer.js").decode()).encode(),
    }  # one pass over the template: nothing inserted is read for {{...}} again
    template = re.split(rb"\{\{(\w+)\}\}", _asset("page.html"))
    return b"".join(parts[p.decode()] if k % 2 else p for k, p in enumerate(template))


def plan_page(res: PlanResult) -> bytes:
    """plan.html of a plan just made."""
    return page_html(plan_page_data(res))
