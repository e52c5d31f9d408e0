"""A plan replayed in MuJoCo: an independent physics engine checks the base's free-floating motion.

``simulate_plan(plan_dir)`` reads a plan folder (``plan.json`` and ``trajectory.csv``, as
``smsrs-plan plan`` writes them), builds the MuJoCo model of the chain the plan names from the
URDF of :mod:`smsrs_plan.export.urdf` (the same text ``smsrs-plan export urdf`` writes), and
replays the joint trajectory:

- **The model.** The URDF's root link (the base module) gets a free joint: the satellite floats.
  Gravity is zero, and contacts, joint limits and every other constraint are disabled, as are
  joint springs and dampers (the URDF has none; checked). One motor (gain 1, no bias, N m) drives
  each revolute joint; nothing else acts: no applied force or torque on any body, none on the
  free joint. A joint motor's torque acts equally and oppositely on the two bodies it joins, so
  the satellite's linear and angular momentum stay what they were, zero (measured along the
  replay: ``momentum``).
- **The tracking** (computed torque). At every evaluation of the dynamics (each stage of
  MuJoCo's RK4 integrator) the joints are asked for ``q̈* = q̈_ref + K_d (q̇_ref − q̇) + K_p (q_ref −
  q)`` (critically damped, :data:`TRACKING_RATE_RAD_S`), where ``q_ref(t)`` is the quintic
  Hermite curve through the samples' angle, rate and acceleration (``trajectory.csv``). The base
  is not driven: with MuJoCo's joint-space mass matrix M and bias forces c (its own inverse
  dynamics, ``M q̈ + c = τ``), the base's acceleration is the one the free joint's rows give with
  zero force on them, ``M_bb q̈_b = −c_b − M_bj q̈*``, and the joint torques are the joint rows,
  ``τ = M_jb q̈_b + M_jj q̈* + c_j``. MuJoCo then integrates its own forward dynamics under τ.
- **The comparison** with the plan: the base's final attitude and position against
  ``plan.json``'s ``free_floating.base_rotation_final`` and ``base_position_final_m``, its attitude
  at every sample against the base quaternion of ``trajectory.csv``, the joints against the
  samples. The replay agrees when the base's attitude is within :data:`ATTITUDE_TOL_DEG`, its
  position within :data:`POSITION_TOL_M` and every joint within :data:`TRACKING_TOL_DEG`.

MuJoCo is the optional extra ``smsrs-plan[sim]``. Radians and metres inside; the report's fields
say their units (degrees for angles, as in the plan's files).
"""

from __future__ import annotations

import bisect
import math
import os
import time
from pathlib import Path

import numpy as np

from ..export.urdf import MUJOCO_BOUND_MASS_KG, urdf_text
from ..model import bounds
from ..model.cases import project_rotation
from ..model.chain import Chain, load_chain
from ..model.dynamics import mass_properties
from ..model.files import (
    Fields,
    InputError,
    document_kind,
    read_bytes,
    read_document,
    resolve_file,
)
from ..model.result import Result
from ..model.rotations import rotation_angle_deg
from . import ATTITUDE_TOL_DEG, EXCURSION_TOL_DEG, POSITION_TOL_M, TRACKING_TOL_DEG

__all__ = [
    "ATTITUDE_TOL_DEG",
    "EXCURSION_TOL_DEG",
    "POSITION_TOL_M",
    "TRACKING_TOL_DEG",
    "MAX_STEP_S",
    "TRACKING_RATE_RAD_S",
    "CSV_CELL_MAX_BYTES",
    "EngineMissing",
    "PlanFolder",
    "SimulationReport",
    "read_plan_folder",
    "mujoco_model",
    "simulate_plan",
    "describe_simulation",
]

MAX_STEP_S = 0.01  # RK4 step at most (s): the largest that divides the sample period evenly
TRACKING_RATE_RAD_S = 10.0  # K_p = w², K_d = 2w: the joint error decays at 10 rad/s


class EngineMissing(ImportError):
    """MuJoCo cannot be imported (the optional extra ``smsrs-plan[sim]`` is not installed);
    ``problem`` says so (the command line prints it in one line and exits 2)."""

    def __init__(self, problem: str):
        self.problem = problem
        super().__init__(f"simulate {problem}")


def _mujoco():
    try:
        import mujoco
    except ImportError as err:  # an optional extra: say how to get it
        why = "it is not installed" if err.name == "mujoco" else f"import mujoco failed: {err}"
        raise EngineMissing(f"needs MuJoCo ({why}): pip install 'smsrs-plan[sim]'") from None
    return mujoco


class PlanFolder(Result):
    """What :func:`read_plan_folder` reads from a plan folder (SI units, radians):

    ``path``, ``chain``, ``document`` (plan.json), ``dt_s``, ``t_s`` (K,), ``q_rad`` / ``qd_rad_s`` /
    ``qdd_rad_s2`` (K x n), ``q_goal_rad`` (n, plan.json's ``goal.q_deg``),
    ``base_quaternion_wxyz`` (K x 4, Σ_b → Σ_I, from trajectory.csv), ``wheel_momentum_N_m_s`` /
    ``wheel_torque_N_m`` (K x 3, Σ_b) when reaction wheels hold the base (else None),
    ``R_start`` / ``R_final`` (3 x 3) and ``p_start_m`` / ``p_final_m`` (3,): the base's inertial pose at the start and, as
    planned, at the end (plan.json's ``free_floating``)."""


class SimulationReport(Result):
    """The MuJoCo replay of a plan against the plan (:func:`simulate_plan`); ``success`` (the
    replay agrees with the plan), ``message`` and ``failures`` (one line per tolerance exceeded)
    say the verdict. :meth:`to_json_dict`."""

    def to_json_dict(self) -> dict:
        return dict(self)


# --- the plan folder ---------------------------------------------------------------------------


def _plan_chain(path: Path, doc: dict) -> Chain:
    """The chain a plan.json names: its recorded source file, else its name (bundled)."""
    f = Fields(path, doc, "")
    value = doc.get("chain")
    if not isinstance(value, dict):
        raise f.error("chain", "must be a table with the chain's name and source")
    c = Fields(path, value, "chain")
    source = value.get("source")
    try:
        recorded = isinstance(source, str) and bool(source) and Path(source).is_file()
    except (OSError, ValueError):  # a name too long, a NUL byte: not a file
        recorded = False
    if recorded:
        return load_chain(Path(str(source)))
    name = c.string("name")
    try:
        return load_chain(resolve_file(name, what="chain"))
    except InputError as err:
        raise InputError(
            path, "chain", f"the chain file {source!r} is gone and {name!r} is {err.problem}"
        ) from None


def _same_mass_properties(path: Path, recorded: object, chain: Chain) -> None:
    field = "free_floating.mass_properties"
    now = mass_properties(chain)
    if not isinstance(recorded, list) or len(recorded) != len(now):
        raise InputError(path, field, f"must list the {len(now)} modules of chain {chain.name}")
    for i, (a, b) in enumerate(zip(recorded, now)):
        if not isinstance(a, dict) or a.get("module") != b["module"]:
            raise InputError(path, f"{field}[{i}]", f"must be module {b['module']!r}")
        f = Fields(path, a, f"{field}[{i}]")
        for key, shape in (("mass_kg", None), ("inertia_kg_m2", (3, 3)), ("com_offset_m", (3,))):
            value = f.number(key) if shape is None else f.array(key, shape)
            if not np.allclose(value, b[key], rtol=1e-12, atol=1e-15):
                raise f.error(
                    key,
                    f"differs from the chain file {Path(chain.source).name}'s "
                    f"({np.asarray(b[key]).tolist()}): the chain changed since the plan",
                )


WHEEL_COLUMNS = tuple(f"wheel_{q}{a}_{u}" for q, u in (("h", "N_m_s"), ("tau", "N_m"))
                      for a in "xyz")  # fmt: skip


def _csv_header(chain: Chain, wheels: bool = False) -> list[str]:
    cols = ("q_deg", "qd_deg_s", "qdd_deg_s2", "qddd_deg_s3")
    return (
        ["t_s"]
        + [f"{j}_{c}" for j in chain.joint_names for c in cols]
        + ["base_qw", "base_qx", "base_qy", "base_qz"]
        + (list(WHEEL_COLUMNS) if wheels else [])
    )


CSV_CELL_MAX_BYTES = 25  # a value of trajectory.csv and its comma: repr(float) is at most 24


def _csv_text(path: Path, chain: Chain, samples: int, wheels: bool) -> tuple[list[str], str]:
    """trajectory.csv's header cells and body, read as every input is (files.read_bytes: a
    regular file, never past the size ``samples`` rows of the plan's columns can take)."""
    want = _csv_header(chain, wheels)
    line = len(want) * CSV_CELL_MAX_BYTES + 1
    limit = len(",".join(want)) + 2 + samples * line
    if not os.path.lexists(path):
        raise InputError(path, None, "no such file: the folder is not a plan folder")
    raw = read_bytes(
        path, max_bytes=limit, what=f"a trajectory.csv of {samples} samples on {chain.name}"
    )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, None, "is not UTF-8 text") from None
    header, _, body = text.partition("\n")
    return header.rstrip("\r").split(","), body


def _read_trajectory(
    path: Path, chain: Chain, samples: int, dt_s: float, wheels: bool = False
) -> np.ndarray:
    """trajectory.csv as a (samples x columns) array, every column and value checked."""
    header, body = _csv_text(path, chain, samples, wheels)
    want = _csv_header(chain, wheels)
    if header != want:
        bad = next((i for i, (a, b) in enumerate(zip(header, want)) if a != b), None)
        if bad is None:
            problem = f"has {len(header)} columns, not the {len(want)} of a plan on {chain.name}"
        else:
            problem = f"column {bad + 1} is {header[bad][:40]!r}, not {want[bad]!r}"
        raise InputError(path, "header", problem)
    rows = [line for line in body.splitlines() if line.strip()]
    if len(rows) != samples:
        raise InputError(
            path, None, f"has {len(rows)} rows of samples, but plan.json says samples = {samples}"
        )
    table = np.empty((samples, len(want)))
    for k, line in enumerate(rows):
        cells = line.split(",")
        if len(cells) != len(want):
            raise InputError(path, f"row {k + 2}", f"has {len(cells)} values, not {len(want)}")
        try:
            table[k] = [float(c) for c in cells]
        except ValueError:
            raise InputError(path, f"row {k + 2}", "holds a value that is not a number") from None
    bad_rows, bad_cols = np.nonzero(~np.isfinite(table))
    if bad_rows.size:
        raise InputError(
            path, f"row {bad_rows[0] + 2}, {want[bad_cols[0]]}", "is not a finite number"
        )
    t = table[:, 0]
    grid = np.arange(samples) * dt_s
    if np.abs(t - grid).max() > 1e-9 * max(1.0, grid[-1]):
        k = int(np.argmax(np.abs(t - grid)))
        raise InputError(
            path, f"row {k + 2}, t_s", f"is {t[k]:g}, not k * dt_s = {grid[k]:g} s (dt_s {dt_s:g})"
        )
    q_at = slice(1 + 4 * chain.n_joints, 5 + 4 * chain.n_joints)
    norms = np.linalg.norm(table[:, q_at], axis=1)
    if np.abs(norms - 1).max() > 1e-6:
        k = int(np.argmax(np.abs(norms - 1)))
        raise InputError(path, f"row {k + 2}, base_qw..base_qz", "is not a unit quaternion")
    return table


def _held_by_wheels(path: Path, ff_doc: dict, chain: Chain) -> bool:
    """Whether the plan's base is held by reaction wheels (plan.json's free_floating.hold says
    so, and trajectory.csv then has their columns); InputError when it says so of a chain
    without them."""
    hold = ff_doc.get("hold")
    if not isinstance(hold, dict) or hold.get("held_by") != "reaction wheels":
        return False
    if chain.attitude_control is None:
        raise InputError(path, "free_floating.hold.held_by", f"chain {chain.name} has no "
                         "attitude_control (reaction wheels): the chain changed since the plan")  # fmt: skip
    return True


def read_plan_folder(plan_dir: str | os.PathLike) -> PlanFolder:
    """The plan of a folder written by ``smsrs-plan plan``; InputError (one line naming the file
    and the field) for a folder that is not a plan, or whose chain file has changed since."""
    folder = Path(plan_dir)
    if not folder.is_dir():
        what = "no such folder" if not folder.exists() else "is not a folder"
        raise InputError(folder, None, f"{what} (a plan folder written by smsrs-plan plan)")
    path = folder / "plan.json"
    if not os.path.lexists(path):
        raise InputError(path, None, "no such file: the folder is not a plan folder")
    doc = read_document(path, "plan")
    if document_kind(doc) != "plan":
        raise InputError(path, None, "is not a plan's plan.json (no goal.q_deg and joint_names)")
    top = Fields(path, doc)
    chain = _plan_chain(path, doc)
    names = doc.get("joint_names")
    if not isinstance(names, list) or names != list(chain.joint_names):
        raise top.error("joint_names", f"must be the joints of chain {chain.name}")
    dt_s = top.number("dt_s", minimum=bounds.DT_MIN_S, maximum=bounds.DT_MAX_S, unit="s")
    samples = top.integer("samples", minimum=1)
    if samples > bounds.MAX_SAMPLES:
        raise top.error("samples", f"is {samples}, more than {bounds.MAX_SAMPLES}")
    q_goal = np.radians(Fields(path, doc["goal"], "goal").array("q_deg", (chain.n_joints,)))
    ff_doc = doc.get("free_floating")
    if ff_doc is None:
        raise top.error("free_floating", "is missing (a plan of an older smsrs-plan?)")
    if not isinstance(ff_doc, dict):
        raise top.error("free_floating", "must be a table")
    ff = Fields(path, ff_doc, "free_floating")
    poses = {}
    for when in ("start", "final"):
        where = ff.name(f"base_rotation_{when}")
        R, _ = project_rotation(
            ff.array(f"base_rotation_{when}", (3, 3)), source=str(path), where=where
        )
        p = ff.array(f"base_position_{when}_m", (3,))
        if np.linalg.norm(p) > bounds.POSITION_MAX_M:
            raise ff.error(f"base_position_{when}_m", f"is more than {bounds.POSITION_MAX_M:g} m")
        poses[when] = (R, p)
    _same_mass_properties(path, ff_doc.get("mass_properties"), chain)
    wheels = _held_by_wheels(path, ff_doc, chain)
    table = _read_trajectory(folder / "trajectory.csv", chain, samples, dt_s, wheels)
    n = chain.n_joints
    per_joint = np.radians(table[:, 1 : 1 + 4 * n].reshape(samples, n, 4))
    quat = table[:, 1 + 4 * n : 5 + 4 * n]
    return PlanFolder(
        path=folder,
        chain=chain,
        document=doc,
        dt_s=dt_s,
        t_s=table[:, 0],
        q_rad=per_joint[:, :, 0],
        qd_rad_s=per_joint[:, :, 1],
        qdd_rad_s2=per_joint[:, :, 2],
        base_quaternion_wxyz=quat / np.linalg.norm(quat, axis=1)[:, None],
        wheel_momentum_N_m_s=table[:, 5 + 4 * n : 8 + 4 * n] if wheels else None,
        wheel_torque_N_m=table[:, 8 + 4 * n :] if wheels else None,
        q_goal_rad=q_goal,
        R_start=poses["start"][0],
        p_start_m=poses["start"][1],
        R_final=poses["final"][0],
        p_final_m=poses["final"][1],
    )


# --- the reference motion ----------------------------------------------------------------------


class QuinticReference:
    """``q(t)``, ``q̇(t)``, ``q̈(t)``: per sample interval the quintic Hermite curve through both
    ends' angle, rate and acceleration (exact for the cubic pieces of a jerk-limited profile
    between two switches); clamped to the first and last samples outside them."""

    def __init__(self, t_s: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray):
        self.t = [float(v) for v in t_s]
        h = np.diff(np.asarray(t_s, float))[:, None]
        c0, c1, c2 = q[:-1], qd[:-1] * h, qdd[:-1] * h**2 / 2
        P = q[1:] - c0 - c1 - c2
        V = qd[1:] * h - c1 - 2 * c2
        A = qdd[1:] * h**2 - 2 * c2
        c3, c4, c5 = 10 * P - 4 * V + A / 2, -15 * P + 7 * V - A, 6 * P - 3 * V + A / 2
        self.c = np.stack([c0, c1, c2, c3, c4, c5], axis=1)  # (intervals, 6, n)
        self.h = h[:, 0].tolist()

    def __call__(self, t: float) -> np.ndarray:
        """(3, n): q (rad), q̇ (rad/s), q̈ (rad/s²) at ``t`` (s)."""
        k = min(max(bisect.bisect_right(self.t, t) - 1, 0), len(self.h) - 1)
        h = self.h[k]
        s = min(max((t - self.t[k]) / h, 0.0), 1.0)
        s2, s3 = s * s, s * s * s
        basis = np.array(
            [
                [1.0, s, s2, s3, s2 * s2, s2 * s3],
                [0.0, 1 / h, 2 * s / h, 3 * s2 / h, 4 * s3 / h, 5 * s2 * s2 / h],
                [0.0, 0.0, 2 / h**2, 6 * s / h**2, 12 * s2 / h**2, 20 * s3 / h**2],
            ]
        )
        return basis @ self.c[k]


# --- the MuJoCo model --------------------------------------------------------------------------


WHEEL_INERTIA_KG_M2 = 0.01  # each rotor's, about every axis (isotropic: its frame does not matter)
WHEEL_MASS_KG = 0.1


def _add_wheels(mj, spec, chain: Chain) -> None:
    """Three rotors in the base (hinges about its x, y and z axes through its centre of mass,
    one motor each); the base link gives them their mass and inertia, so the rigid satellite is
    the planner's (with the rotors at rest relative to the base)."""
    base = next(m for m in chain.modules if m.side == "base")
    body = spec.body(base.name)
    com = np.asarray(base.com_offset_m, float)
    for axis, name in enumerate("xyz"):
        w = body.add_body(name=f"wheel_{name}", pos=com.tolist())
        w.mass = WHEEL_MASS_KG
        w.inertia = [WHEEL_INERTIA_KG_M2] * 3
        w.explicitinertial = True
        w.add_joint(name=f"wheel_{name}_spin", type=mj.mjtJoint.mjJNT_HINGE,
                    axis=np.eye(3)[axis].tolist())  # fmt: skip
        spec.add_actuator(name=f"wheel_{name}_motor", target=f"wheel_{name}_spin",
                          trntype=mj.mjtTrn.mjTRN_JOINT)  # fmt: skip
    rest = np.asarray(base.inertia_kg_m2, float) - 3 * WHEEL_INERTIA_KG_M2 * np.eye(3)
    body.mass = float(base.mass_kg) - 3 * WHEEL_MASS_KG
    body.ipos = com.tolist()
    body.fullinertia = [rest[0, 0], rest[1, 1], rest[2, 2], rest[0, 1], rest[0, 2], rest[1, 2]]
    body.explicitinertial = True


def mujoco_model(chain: Chain, *, step_s: float = MAX_STEP_S, wheels: bool = False):
    """``(model, base_qpos, base_dofs, joint_qpos, joint_dofs)``: the chain's MuJoCo model, built from the
    exported URDF with a free joint on the base, zero gravity, no contacts or constraints, RK4
    with ``step_s``, and one motor per revolute joint (actuator i drives ``chain.joint_names[i]``).
    ``base_qpos``: the free joint's 7 position indices (position, then quaternion w x y z);
    ``base_dofs``: its 6 velocity indices (linear in Σ_I, angular in Σ_b); ``joint_qpos`` /
    ``joint_dofs``: the joints' position and velocity indices, in joint-vector order. ``wheels``:
    with three reaction-wheel rotors in the base (:func:`_add_wheels`; their motors follow the
    joints' among the actuators, their dofs the joints')."""
    mj = _mujoco()
    spec = mj.MjSpec.from_string(urdf_text(chain))
    base = next(m for m in chain.modules if m.side == "base")
    spec.body(base.name).add_freejoint(name="base_free")
    opt = spec.option
    opt.timestep = step_s
    opt.integrator = mj.mjtIntegrator.mjINT_RK4
    opt.gravity = [0.0, 0.0, 0.0]
    off = mj.mjtDisableBit
    opt.disableflags |= (
        off.mjDSBL_CONTACT
        | off.mjDSBL_CONSTRAINT
        | off.mjDSBL_GRAVITY
        | off.mjDSBL_SPRING
        | off.mjDSBL_DAMPER
    )
    for name in chain.joint_names:
        spec.add_actuator(name=f"{name}_motor", target=name, trntype=mj.mjtTrn.mjTRN_JOINT)
    if wheels:
        _add_wheels(mj, spec, chain)
    model = spec.compile()
    for what in ("dof_damping", "dof_armature", "dof_frictionloss", "jnt_stiffness"):
        if np.any(getattr(model, what)):
            raise RuntimeError(f"the MuJoCo model of {chain.name} has a non-zero {what}")
    if np.any(model.actuator_biasprm) or np.any(model.actuator_gainprm[:, 0] != 1.0):
        raise RuntimeError("the joint actuators are not plain motors")
    free = model.joint("base_free")
    base_qpos = np.arange(free.qposadr[0], free.qposadr[0] + 7)
    base_dofs = np.arange(free.dofadr[0], free.dofadr[0] + 6)
    joint_qpos = np.array([model.joint(j).qposadr[0] for j in chain.joint_names])
    joint_dofs = np.array([model.joint(j).dofadr[0] for j in chain.joint_names])
    return model, base_qpos, base_dofs, joint_qpos, joint_dofs


class _HermiteRate:
    """``τ(t)``: the derivative of the cubic Hermite curve through the samples' values ``h`` and
    rates ``τ`` (the wheels' momentum and the torque that makes it), so that ∫τ is the
    momentum planned; clamped outside the samples."""

    def __init__(self, t_s: np.ndarray, h: np.ndarray, tau: np.ndarray):
        self.t, self.h, self.tau = [float(v) for v in t_s], np.asarray(h), np.asarray(tau)

    def __call__(self, t: float) -> np.ndarray:
        if len(self.t) < 2:
            return self.tau[0]
        k = min(max(bisect.bisect_right(self.t, t) - 1, 0), len(self.t) - 2)
        dt = self.t[k + 1] - self.t[k]
        x = min(max((t - self.t[k]) / dt, 0.0), 1.0)
        d00, d01 = 6 * x * x - 6 * x, 6 * x - 6 * x * x
        d10, d11 = 3 * x * x - 4 * x + 1, 3 * x * x - 2 * x
        h, tau = self.h, self.tau
        return (d00 * h[k] + d01 * h[k + 1]) / dt + d10 * tau[k] + d11 * tau[k + 1]


def _wheel_report(chain: Chain, plan: PlanFolder, h_sim: np.ndarray) -> dict:
    """The rotors' momentum in the replay against the plan's and the wheels' capacity."""
    ctl = chain.attitude_control
    assert ctl is not None  # read_plan_folder refuses wheels of a chain without them
    return {
        "momentum_peak_N_m_s": float(np.linalg.norm(h_sim, axis=1).max()),
        "momentum_share": float(ctl.momentum_share(h_sim).max()),
        "torque_share": float(ctl.torque_share(plan.wheel_torque_N_m).max()),
        "momentum_error_max_N_m_s": float(np.abs(h_sim - plan.wheel_momentum_N_m_s).max()),
        "rotors": f"3 in the base, {WHEEL_INERTIA_KG_M2:g} kg m^2, driven by the planned torques",
    }


def _band_deg(plan: PlanFolder) -> float | None:
    """The band a hold plan keeps (plan.json's ``free_floating.hold.band_deg``), None for
    another plan; InputError for a band that is not a positive number."""
    hold = plan.document["free_floating"].get("hold")
    if hold is None:
        return None
    if not isinstance(hold, dict):
        raise InputError(plan.path / "plan.json", "free_floating.hold", "must be a table")
    f = Fields(plan.path / "plan.json", hold, "free_floating.hold")
    return f.number("band_deg", minimum=0.0, maximum=180.0, unit="deg")


def _quat_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (deg) between rows of unit quaternions ``a`` and ``b`` (w, x, y, z): of ``a⁻¹ b``,
    from its vector part (accurate for small angles, where 1 - |a·b| rounds to 0)."""
    aw, av, bw, bv = a[:, :1], a[:, 1:], b[:, :1], b[:, 1:]
    w = np.abs(np.sum(a * b, axis=1))
    v = np.linalg.norm(aw * bv - bw * av - np.cross(av, bv), axis=1)
    return np.degrees(2 * np.arctan2(v, w))


# --- the replay --------------------------------------------------------------------------------


def _reference(plan: PlanFolder, dt: float) -> QuinticReference:
    """The joints' reference motion through the plan's samples."""
    if plan.t_s.size > 1:
        return QuinticReference(plan.t_s, plan.q_rad, plan.qd_rad_s, plan.qdd_rad_s2)
    rest = np.zeros((2, plan.chain.n_joints))  # a plan that does not move (start = goal)
    return QuinticReference(plan.t_s[0] + np.array([0.0, dt]), plan.q_rad[[0, 0]], rest, rest)


class _Replay:
    """MuJoCo's model and data of a plan, the computed-torque control (the module docstring)
    and the start state: the plan's base pose and first sample, the base velocity of zero
    momentum."""

    def __init__(self, mj, plan: PlanFolder, step_s: float):
        self.mj, self.plan = mj, plan
        self.wheels = plan.get("wheel_torque_N_m") is not None
        self.model, self.bq, self.b, self.jq, jv = mujoco_model(
            plan.chain, step_s=step_s, wheels=self.wheels
        )
        model, n = self.model, plan.chain.n_joints
        self.jv, self.wv = jv, np.arange(6 + n, model.nv)  # the rotors' dofs (none without)
        self.free = np.r_[np.arange(6), self.wv]  # the accelerations forces decide: base, rotors
        if self.wheels:
            self.tau_ref = _HermiteRate(plan.t_s, plan.wheel_momentum_N_m_s, plan.wheel_torque_N_m)
        if not (np.array_equal(self.b, np.arange(6)) and np.array_equal(jv, np.arange(6, 6 + n))):
            raise RuntimeError(
                "the MuJoCo model's degrees of freedom are not the free joint's, then the joints'"
            )
        self.data = mj.MjData(model)
        self.ref = _reference(plan, plan.dt_s)
        self.M = np.zeros((model.nv, model.nv))
        self.chol = np.zeros((6, 6))
        self.a_b = np.zeros(6)
        self.raised: list[BaseException] = []  # MuJoCo swallows what its callback raises
        base = next(m.name for m in plan.chain.modules if m.side == "base")
        self.root = model.body(base).id
        data = self.data
        data.time = float(plan.t_s[0])
        data.qpos[self.bq[:3]] = plan.p_start_m
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, plan.R_start.ravel())
        data.qpos[self.bq[3:]] = quat
        data.qpos[self.jq] = plan.q_rad[0]
        data.qvel[jv] = plan.qd_rad_s[0]
        mj.mj_forward(model, data)
        mj.mj_fullM(model, data, self.M)
        J = slice(6, 6 + n)
        self.M_views = (self.M[:6, :6], self.M[:6, J], self.M[J, :6], self.M[J, J])
        data.qvel[:6] = np.linalg.solve(self.M_views[0], -self.M_views[1] @ data.qvel[jv])
        self.q_start = data.qpos[self.bq[3:]].copy()

    def control(self, m, d) -> None:
        """MuJoCo's control callback: the joints' acceleration asked for, then the base's with
        zero force on the free joint, and the motors' torques of both."""
        try:
            kp, kd = TRACKING_RATE_RAD_S**2, 2 * TRACKING_RATE_RAD_S
            q_ref, v_ref, a_ref = self.ref(d.time)
            a = a_ref + kd * (v_ref - d.qvel[self.jv]) + kp * (q_ref - d.qpos[self.jq])
            self.mj.mj_fullM(m, d, self.M)
            Mbb, Mbj, Mjb, Mjj = self.M_views
            c = d.qfrc_bias
            if self.wheels:  # the rotors' motors give the planned torques; base and rotors follow
                self._wheels_control(d, a)
                return
            self.chol[:] = Mbb
            self.mj.mju_cholFactor(self.chol, 0.0)
            self.mj.mju_cholSolve(self.a_b, self.chol, -(c[:6] + Mbj @ a))
            d.ctrl[:] = Mjb @ self.a_b + Mjj @ a + c[6:]
        except BaseException as err:
            self.raised.append(err)

    def _wheels_control(self, d, a: np.ndarray) -> None:
        """The motors' torques with the rotors driven by the planned torques: the base's and the
        rotors' accelerations from their rows with zero force on the free joint."""
        M, c, free, n = self.M, d.qfrc_bias, self.free, self.plan.chain.n_joints
        tau_w = self.tau_ref(d.time)
        rhs = np.r_[np.zeros(6), tau_w] - c[free] - M[free, 6 : 6 + n] @ a
        a_f = np.linalg.solve(M[np.ix_(free, free)], rhs)
        d.ctrl[:n] = M[6 : 6 + n, free] @ a_f + self.M_views[3] @ a + c[6 : 6 + n]
        d.ctrl[n:] = tau_w

    def run(self, n_sub: int) -> dict[str, np.ndarray]:
        """Step through the plan's samples (``n_sub`` RK4 steps each); what is measured at each."""
        mj, model, data = self.mj, self.model, self.data
        K, n = self.plan.t_s.size, self.plan.chain.n_joints
        out = {key: np.empty((K, width)) for key, width in (("q", n), ("quat", 4), ("p", 3))}
        out |= {key: np.zeros(K) for key in ("P", "L", "torque", "base_force")}
        out["com"] = np.empty((K, 3))
        out["h_wheels"] = np.zeros((K, 3))  # the rotors' momentum about their axes
        out["excursion"] = np.zeros(1)  # the base's largest angle from its start, every step
        quat = self.bq[3:]
        previous = mj.get_mjcb_control()
        mj.set_mjcb_control(self.control)
        try:
            for k in range(K):
                for _ in range(n_sub if k else 0):
                    mj.mj_step(model, data)
                    angle = _quat_angle_deg(self.q_start[None], data.qpos[None, quat])[0]
                    out["excursion"][0] = max(out["excursion"][0], angle)
                mj.mj_forward(model, data)  # mj_step leaves the quantities of the state before
                if self.raised:
                    raise self.raised[0]
                self._measure(out, k)
        finally:
            mj.set_mjcb_control(previous)
        out["quat"] /= np.linalg.norm(out["quat"], axis=1)[:, None]
        return out

    def _measure(self, out: dict[str, np.ndarray], k: int) -> None:
        model, data, root, b = self.model, self.data, self.root, self.b
        self.mj.mj_subtreeVel(model, data)
        out["q"][k] = data.qpos[self.jq]
        out["p"][k] = data.qpos[self.bq[:3]]
        out["quat"][k] = data.qpos[self.bq[3:]]
        out["P"][k] = np.linalg.norm(data.subtree_linvel[root]) * model.body_subtreemass[root]
        out["L"][k] = np.linalg.norm(data.subtree_angmom[root])
        out["com"][k] = data.subtree_com[root]
        out["torque"][k] = np.abs(data.actuator_force[: self.plan.chain.n_joints]).max()
        if self.wheels:
            out["h_wheels"][k] = WHEEL_INERTIA_KG_M2 * (data.qvel[3:6] + data.qvel[self.wv])
        out["base_force"][k] = (
            np.abs(data.qfrc_actuator[b]).max() + np.abs(data.qfrc_applied).max()
        ) + np.abs(data.xfrc_applied).max()


def _errors(mj, plan: PlanFolder, out: dict[str, np.ndarray]) -> dict:
    """The replay against the plan: attitude, position and joint errors."""
    flat = np.zeros(9)
    mj.mju_quat2Mat(flat, out["quat"][-1])
    R_end = flat.reshape(3, 3)
    return {
        "R_end": R_end,
        "attitude_final": rotation_angle_deg(plan.R_final.T @ R_end),
        "attitude_along": _quat_angle_deg(out["quat"], plan.base_quaternion_wxyz),
        "position_final": float(np.linalg.norm(out["p"][-1] - plan.p_final_m)),
        "tracking": np.degrees(np.abs(out["q"] - plan.q_rad)),
        "final_error": float(np.degrees(np.abs(out["q"][-1] - plan.q_goal_rad)).max()),
    }


def _failures(plan: PlanFolder, e: dict) -> list[str]:
    """One line per tolerance the replay exceeds."""
    failures = []
    if not e["attitude_final"] <= ATTITUDE_TOL_DEG:
        failures.append(
            f"final base attitude {e['attitude_final']:.3g} deg from plan.json's "
            f"free_floating.base_rotation_final (tolerance {ATTITUDE_TOL_DEG:g} deg)"
        )
    along = e["attitude_along"]
    if not along.max() <= ATTITUDE_TOL_DEG:
        k = int(np.argmax(along))
        failures.append(
            f"base attitude {along[k]:.3g} deg from trajectory.csv's at t = "
            f"{plan.t_s[k]:g} s (tolerance {ATTITUDE_TOL_DEG:g} deg)"
        )
    if not e["position_final"] <= POSITION_TOL_M:
        failures.append(
            f"final base position {e['position_final'] * 1e3:.3g} mm from plan.json's "
            f"free_floating.base_position_final_m (tolerance {POSITION_TOL_M * 1e3:g} mm)"
        )
    tracking = e["tracking"]
    if not tracking.max() <= TRACKING_TOL_DEG:
        k, j = (int(i) for i in np.unravel_index(int(np.argmax(tracking)), tracking.shape))
        failures.append(
            f"joint {plan.chain.joint_names[j]} {tracking[k, j]:.3g} deg off trajectory.csv at "
            f"t = {plan.t_s[k]:g} s (tolerance {TRACKING_TOL_DEG:g} deg)"
        )
    if not e["final_error"] <= TRACKING_TOL_DEG:
        failures.append(
            f"the joints end {e['final_error']:.3g} deg from plan.json's goal.q_deg "
            f"(tolerance {TRACKING_TOL_DEG:g} deg)"
        )
    return failures


def _report(
    mj, plan: PlanFolder, out: dict[str, np.ndarray], e: dict, step: float, n_sub: int
) -> SimulationReport:
    failures = _failures(plan, e)
    ff = plan.document["free_floating"]
    band, excursion = _band_deg(plan), float(out["excursion"][0])
    wheels = (
        _wheel_report(plan.chain, plan, out["h_wheels"])
        if plan.wheel_torque_N_m is not None
        else None
    )
    if wheels is not None and wheels["momentum_share"] > 1 + 1e-3:
        failures.append(
            f"the reaction wheels carry up to {wheels['momentum_share']:.3g} of their "
            "momentum capacity (the chain file's attitude_control)"
        )
    if band is not None and not excursion <= band + EXCURSION_TOL_DEG:
        failures.append(
            f"the base turns up to {excursion:.3g} deg from its start attitude, beyond the "
            f"{band:g} deg band the plan holds (plan.json's free_floating.hold.band_deg; "
            f"tolerance {EXCURSION_TOL_DEG:g} deg)"
        )
    com = out["com"]
    kp, kd = TRACKING_RATE_RAD_S**2, 2 * TRACKING_RATE_RAD_S
    return SimulationReport(
        plan_dir=str(plan.path),
        chain=plan.chain.name,
        engine=f"MuJoCo {mj.__version__}",
        base_attitude=ff.get("base_attitude"),
        success=not failures,
        message="agrees with the plan" if not failures else "; ".join(failures),
        failures=failures,
        base_attitude_error_final_deg=e["attitude_final"],
        base_attitude_error_max_deg=float(e["attitude_along"].max()),
        base_position_error_final_m=e["position_final"],
        joint_tracking_error_max_deg=float(e["tracking"].max()),
        joint_error_final_deg=e["final_error"],
        base_attitude_change_deg=rotation_angle_deg(plan.R_start.T @ e["R_end"]),
        base_largest_excursion_deg=excursion,
        band_deg=band,
        planned_base_attitude_change_deg=rotation_angle_deg(plan.R_start.T @ plan.R_final),
        base_position_change_m=float(np.linalg.norm(out["p"][-1] - out["p"][0])),
        momentum={
            "linear_max_N_s": float(out["P"].max()),
            "angular_max_N_m_s": float(out["L"].max()),
            "planned_hold_momentum_peak_N_m_s": ff.get("hold_momentum_peak_N_m_s"),
            "com_drift_m": float(np.linalg.norm(com - com[0], axis=1).max()),
            "external_force_max": float(out["base_force"].max()),
        },
        peak_joint_torque_N_m=float(out["torque"].max()),
        wheels=wheels,
        tolerances={
            "excursion_beyond_band_deg": EXCURSION_TOL_DEG,
            "attitude_deg": ATTITUDE_TOL_DEG,
            "position_m": POSITION_TOL_M,
            "joint_tracking_deg": TRACKING_TOL_DEG,
        },
        replay={
            "integrator": "RK4",
            "step_s": step,
            "steps": int(n_sub * (plan.t_s.size - 1)),
            "duration_s": float(plan.t_s[-1] - plan.t_s[0]),
            "tracking": "computed torque from MuJoCo's mass matrix and bias forces (zero force "
            f"on the free joint), K_p = {kp:g} s^-2, K_d = {kd:g} s^-1, reference: quintic "
            "Hermite through the samples' q, qd, qdd",
            "forces": f"{plan.chain.n_joints} joint motors only: zero gravity, no contacts or "
            "constraints, no applied forces",
            "frame_links_mass_kg": MUJOCO_BOUND_MASS_KG,
        },
    )


def simulate_plan(
    plan_dir: str | os.PathLike, *, max_step_s: float = MAX_STEP_S
) -> SimulationReport:
    """Replay the plan of ``plan_dir`` in MuJoCo (see the module docstring) and compare.

    Errors: :class:`EngineMissing` (an ImportError) without MuJoCo; InputError for a folder that
    is not a plan (one line naming the file and the field)."""
    if not (isinstance(max_step_s, (int, float)) and 1e-5 <= max_step_s <= 1.0):
        raise ValueError(f"max_step_s must be within 1e-5 .. 1 s, not {max_step_s!r}")
    mj = _mujoco()
    t0 = time.perf_counter()
    plan = read_plan_folder(plan_dir)
    n_sub = max(1, math.ceil(plan.dt_s / max_step_s - 1e-9))
    step = plan.dt_s / n_sub
    out = _Replay(mj, plan, step).run(n_sub)
    rep = _report(mj, plan, out, _errors(mj, plan, out), step, n_sub)
    rep["time_s"] = time.perf_counter() - t0
    return rep


def describe_simulation(rep: SimulationReport) -> str:
    """The report as a few lines for people."""
    m = rep.momentum
    lines = [
        f"simulate {rep.plan_dir} ({rep.chain}, base attitude {rep.base_attitude}) in "
        f"{rep.engine}: {rep.replay['duration_s']:g} s, RK4 step {rep.replay['step_s']:g} s",
        f"  base attitude: final {rep.base_attitude_error_final_deg:.3g} deg from the plan "
        f"(turn {rep.base_attitude_change_deg:.4f} deg, planned "
        f"{rep.planned_base_attitude_change_deg:.4f}), at most "
        f"{rep.base_attitude_error_max_deg:.3g} deg along the samples",
        f"  base attitude from its start: at most {rep.base_largest_excursion_deg:.3g} deg over "
        f"every step of the replay"
        + (f" (the plan holds it within {rep.band_deg:g} deg)" if rep.band_deg is not None else ""),
        f"  base position: final {rep.base_position_error_final_m * 1e3:.3g} mm from the plan "
        f"(moves {rep.base_position_change_m * 1e3:.1f} mm)",
        f"  joints: tracking error at most {rep.joint_tracking_error_max_deg:.3g} deg, final "
        f"{rep.joint_error_final_deg:.3g} deg from the goal; peak torque "
        f"{rep.peak_joint_torque_N_m:.3g} N m",
        f"  momentum (starts at zero): linear at most {m['linear_max_N_s']:.3g} N s, angular "
        f"{m['angular_max_N_m_s']:.3g} N m s; centre of mass drifts "
        f"{m['com_drift_m'] * 1e3:.3g} mm",
    ]
    if rep.get("wheels"):
        w = rep.wheels
        lines.append(
            f"  reaction wheels: momentum up to {w['momentum_peak_N_m_s']:.3g} N m s "
            f"({w['momentum_share']:.0%} of their capacity; the plan's to "
            f"{w['momentum_error_max_N_m_s']:.2g} N m s), torque {w['torque_share']:.0%} of theirs"
        )
    tol = rep.tolerances
    if rep.success:
        lines.append(
            f"agrees with the plan (tolerances {tol['attitude_deg']:g} deg, "
            f"{tol['position_m'] * 1e3:g} mm, joints {tol['joint_tracking_deg']:g} deg)"
        )
    else:
        lines += ["differs from the plan:"] + [f"  {f}" for f in rep.failures]
    return "\n".join(lines)
