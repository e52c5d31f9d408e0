"""Tasks (case files) and joint states (state files), read and checked.

A case names task modules and the desired inertial pose ``^I T`` of each; only the relative
poses between task modules matter (the satellite floats free). See docs/design.md, "Tasks".
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import bounds
from .chain import Chain, as_chain, load_chain
from .files import Fields, InputError, expect_kind, read_document, resolve_file

__all__ = [
    "Target",
    "Case",
    "Pair",
    "load_case",
    "case_from_document",
    "make_case",
    "task_pairs",
    "base_pose_from_document",
    "base_pose_from_plan",
    "plan_end_name",
    "load_state",
    "state_from_document",
    "joint_angles",
    "chain_file",
    "project_rotation",
    "checked_pose",
    "ERROR_KINDS",
]

ERROR_KINDS = ("pose", "position", "attitude")
ORTHO_TOL = 1e-2  # ‖RᵀR − I‖_F up to which a printed rotation is projected onto SO(3)
_EYE3 = np.eye(3)
_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _bottom_row_ok(row: np.ndarray) -> bool:
    """``np.allclose(row, [0, 0, 0, 1], atol=1e-9)`` (its rule: ``|a − b| ≤ atol + rtol·|b|``,
    rtol 1e-5; False for NaN) without its per-call overhead."""
    return bool(np.all(np.abs(row - _BOTTOM_ROW) <= 1e-9 + 1e-5 * _BOTTOM_ROW))


@dataclass(frozen=True)
class Target:
    """Desired pose of one task module in the inertial frame: 4x4, translation in metres."""

    module: str
    T_inertial: np.ndarray


@dataclass(frozen=True)
class Pair:
    """One relative pose the fitness compares: ``outer`` seen from ``inner`` (Eq. 16).

    ``T_desired`` is ``(^I T_inner)^-1 · ^I T_outer`` from the targets, translation in metres,
    expressed in the inner module's frame.
    """

    inner: str
    outer: str
    T_desired: np.ndarray


@dataclass(frozen=True)
class Case:
    """A task: target poses of some modules, the error kind, and the chain it is meant for."""

    name: str
    source: str
    chain: str
    error: str
    targets: tuple[Target, ...]
    description: str = ""
    warnings: tuple[str, ...] = field(default=(), compare=False)
    pairs: tuple[Pair, ...] = field(default=(), compare=False)
    pairs_chain: str = field(default="", compare=False)

    def pairs_on(self, chain: Chain) -> list[Pair]:
        """The task pairs on ``chain``: those computed at load when it is the chain the case was
        checked on, else :func:`task_pairs` anew."""
        if self.pairs and self.pairs_chain == chain.source:
            return list(self.pairs)
        return task_pairs(chain, self)


def project_rotation(
    R: np.ndarray, *, source: str = "", where: str = ""
) -> tuple[np.ndarray, float]:
    """Nearest rotation to ``R`` (SVD) and the defect ‖RᵀR − I‖_F; InputError if not a rotation.

    Raises when the defect exceeds ORTHO_TOL or det R < 0 (a reflection).
    """
    R = np.asarray(R, dtype=float)
    E = (R.T @ R - _EYE3).ravel()
    defect = math.sqrt(float(E.dot(E)))  # np.linalg.norm's Frobenius norm, as it computes it
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)  # (no LU call)
    if det <= 0:
        raise InputError(source, where, f"rotation block has det {det:.3g} <= 0: not a rotation")
    if defect > ORTHO_TOL:
        raise InputError(
            source,
            where,
            f"rotation block is not orthonormal: ‖RᵀR − I‖ = {defect:.3g} > {ORTHO_TOL:g}",
        )
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt, defect


def _check_translation(T: np.ndarray, source: str, where: str) -> None:
    distance = math.hypot(*T[:3, 3])
    if not distance <= bounds.POSITION_MAX_M:
        raise InputError(
            source,
            where,
            f"translation is {distance:.3g} m from the inertial origin, "
            f"more than the {bounds.POSITION_MAX_M:g} m this planner "
            "accepts",
        )


def checked_pose(
    T: np.ndarray, *, source: str, where: str, parts: tuple[str, str] | None = None
) -> tuple[np.ndarray, float]:
    """The one check of a 4x4 pose (translation in metres) read from a file or given in code:
    bottom row 0 0 0 1, translation within ``bounds.POSITION_MAX_M``, rotation block a rotation
    (projected onto SO(3), :func:`project_rotation`). Returns the pose with the projected
    rotation and the rotation's defect; InputError naming ``source`` and ``where`` (``parts``:
    the fields of the rotation and of the translation, when the file gives them apart)."""
    rotation_at, translation_at = parts or (where, where)
    if not _bottom_row_ok(T[3]):
        raise InputError(source, where, f"bottom row must be 0 0 0 1, not {T[3].tolist()}")
    _check_translation(T, source, translation_at)
    R, defect = project_rotation(T[:3, :3], source=source, where=rotation_at)
    T = np.array(T, dtype=float)
    T[:3, :3] = R
    return T, defect


def _as_chain(chain: Chain | str | os.PathLike | None, function: str) -> Chain | None:
    """``chain`` as given to a loader: None, or :func:`~smsrs_plan.model.chain.as_chain`."""
    return None if chain is None else as_chain(chain, name=f"{function}: chain")


def _read_target(f: Fields, chain: Chain | None) -> tuple[Target, str | None]:
    f.reject_unknown({"module", "T_inertial_m"})
    module = f.string("module")
    if chain is not None and module not in chain.module_names:
        raise f.error(
            "module",
            f"no module {module!r} in chain {chain.name} "
            f"(modules: {', '.join(chain.module_names)})",
        )
    T, defect = checked_pose(
        f.array("T_inertial_m", (4, 4)), source=f.source, where=f.name("T_inertial_m")
    )
    note = None
    if defect > 1e-12:
        note = f"{module} ({f.name('T_inertial_m')}) {defect:.2e}"
    return Target(module, T), note


def load_case(
    name_or_path: str | os.PathLike, chain: Chain | str | os.PathLike | None = None
) -> Case:
    """Read a case file (bundled name such as ``"case1"``, or a path). Raises InputError.

    ``chain`` is the chain the case will be solved on (to check module names); default the one
    the case file names (a Chain, or a chain file / bundled name).
    """
    chain = _as_chain(chain, "load_case")
    path = resolve_file(name_or_path, what="case")
    return case_from_document(path, read_document(path, "case"), chain)


def case_from_document(path: Path, doc: dict, chain: Chain | None = None) -> Case:
    """The case of a document already read from ``path`` (see :func:`load_case`)."""
    expect_kind(path, doc, "case")
    top = Fields(path, doc)
    top.reject_unknown({"name", "description", "chain", "error", "targets"})
    chain_path = _chain_path(top.string("chain", "smsrs9"), path)
    if chain is None:
        chain = load_chain(chain_path)
    error = top.string("error", choices=ERROR_KINDS)
    targets: list[Target] = []
    notes: list[str] = []
    for f in top.tables("targets"):
        target, note = _read_target(f, chain)
        if target.module in (t.module for t in targets):
            raise f.error("module", f"module {target.module!r} has two targets")
        targets.append(target)
        if note:
            notes.append(note)
    case = Case(
        top.string("name", path.stem[: bounds.NAME_MAX_CHARS["case"]], name_kind="case"),
        str(path),
        chain_path,
        error,
        tuple(targets),
        str(doc.get("description", "")),
        tuple(notes),
    )
    case = _with_pairs(case, chain)  # checks the task is well posed on this chain
    if notes:  # one warning per file, however many of its rotations were projected
        warnings.warn(
            f"{path}: target rotations projected onto SO(3), they were off by "
            "‖RᵀR − I‖ = " + ", ".join(notes),
            stacklevel=3,
        )
    return case


def _with_pairs(case: Case, chain: Chain) -> Case:
    return dataclasses.replace(case, pairs=tuple(task_pairs(chain, case)), pairs_chain=chain.source)


def make_case(
    targets: dict[str, np.ndarray],
    error: str = "pose",
    *,
    chain: Chain | str | os.PathLike | None = None,
    name: str = "custom",
) -> Case:
    """A case built in code: ``{module: 4x4 inertial pose}`` (translation in metres); rotations
    must already be rotations (within ORTHO_TOL; they are projected onto SO(3)).

    Raises TypeError / ValueError naming the argument (``targets[<module>]``) for anything that
    is not a finite 4x4 pose with bottom row 0 0 0 1 and a translation within
    ``bounds.POSITION_MAX_M``.
    """
    chain = _as_chain(chain, "make_case") or load_chain()
    bounds.check_name(name, "case")
    if error not in ERROR_KINDS:
        raise ValueError(f"error must be one of {ERROR_KINDS}, not {error!r}")
    if not isinstance(targets, dict):
        raise TypeError(
            f"targets must be a dict {{module: 4x4 pose}}, not {type(targets).__name__}"
        )
    items = []
    for module, T in targets.items():
        if module not in chain.module_names:
            raise ValueError(f"no module {module!r} in chain {chain.name}")
        where = f"targets[{module!r}]"
        try:
            T = np.array(T, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"{where} must be a 4x4 array of numbers") from None
        if T.shape != (4, 4):
            raise ValueError(f"{where} must be a 4x4 pose, not shape {T.shape}")
        if not np.all(np.isfinite(T)):
            raise ValueError(f"{where} must be finite (no NaN or inf)")
        T, _ = checked_pose(T, source=name, where=where)
        items.append(Target(module, T))
    case = Case(name, name, chain.source, error, tuple(items))
    # the case with its pairs, built directly, not by dataclasses.replace (docs/design.md §5b)
    return Case(
        name,
        name,
        chain.source,
        error,
        case.targets,
        pairs=tuple(task_pairs(chain, case)),
        pairs_chain=chain.source,
    )


def _chain_path(chain_ref: str, case_path: Path) -> str:
    return str(chain_file(chain_ref, case_path))


def chain_file(chain_ref: str, doc_path: Path) -> Path:
    """The chain file a document at ``doc_path`` names in its ``chain`` field (resolved); an
    error names that document and the field."""
    try:
        return resolve_file(chain_ref, what="chain", relative_to=Path(doc_path).parent).resolve()
    except InputError as err:
        raise InputError(doc_path, "chain", f"{chain_ref!r}: {err.problem}") from None


def task_pairs(chain: Chain, case: Case) -> list[Pair]:
    """The relative pairs of Eq. (16), inner → outer, as docs/design.md orders them.

    On each side, consecutive task modules from the base outward; plus one cross pair between
    the innermost task module of side a (the base counts as side a) and the innermost of side b.
    """
    by_name = {t.module: t for t in case.targets}
    try:
        mods = [chain.module(name) for name in by_name]
    except KeyError as err:
        raise InputError(
            case.source, "targets", f"no module {err.args[0]!r} in chain {chain.name}"
        ) from None
    side_a = sorted((m for m in mods if m.side != "b"), key=chain.chain_order)
    side_b = sorted((m for m in mods if m.side == "b"), key=chain.chain_order)
    links = list(zip(side_a, side_a[1:])) + list(zip(side_b, side_b[1:]))
    if side_a and side_b:
        links.insert(len(side_a) - 1, (side_a[0], side_b[0]))
    if not links:
        raise InputError(
            case.source,
            "targets",
            "a task needs targets for at least two modules (only relative poses count)",
        )
    pairs = []
    for inner, outer in links:
        T_rel = np.linalg.solve(by_name[inner.name].T_inertial, by_name[outer.name].T_inertial)
        if case.error != "attitude" and np.linalg.norm(T_rel[:3, 3]) < 1e-9:
            raise InputError(
                case.source,
                "targets",
                f"{outer.name} and {inner.name} have the same "
                "target position: the relative position error "
                "(Eq. 5) is undefined",
            )
        pairs.append(Pair(inner.name, outer.name, T_rel))
    return pairs


def load_state(name_or_path: str | os.PathLike, chain: Chain | str | os.PathLike) -> np.ndarray:
    """Joint angles of a state file (``q_deg = [...]``, TOML or JSON), in radians.

    The file must give one angle per joint, finite and within the chain's limits. ``chain``: a
    Chain, or a chain file / bundled name.
    """
    if chain is None:
        raise TypeError("load_state: chain is required (a Chain, a chain file or a bundled name)")
    chain = as_chain(chain, name="load_state: chain")
    path = resolve_file(name_or_path, what="state")
    return state_from_document(path, read_document(path, "state"), chain)


def joint_angles(fields: Fields, key: str, chain: Chain) -> np.ndarray:
    """The joint angles (rad) of field ``key`` (degrees, one per joint of ``chain``), each within
    its limits; InputError naming the file, the field and the joint otherwise."""
    q_deg = fields.array(key, (chain.n_joints,))
    q = np.radians(q_deg)
    bad = np.flatnonzero(~chain.within_limits(q))
    if bad.size:
        i = int(bad[0])
        raise fields.error(
            key,
            f"joint {chain.joint_names[i]} (entry {i}) = {q_deg[i]:g} deg is "
            f"outside its limits {math.degrees(chain.q_min_rad[i]):g} .. "
            f"{math.degrees(chain.q_max_rad[i]):g} deg",
        )
    return q


def state_from_document(path: Path, doc: dict, chain: Chain) -> np.ndarray:
    """The joint angles (rad) of a state document already read from ``path`` (see :func:`load_state`)."""
    expect_kind(path, doc, "state")
    top = Fields(path, doc)
    top.reject_unknown({"chain", "q_deg", "description", "name", "base_T_inertial_m"})
    q = joint_angles(top, "q_deg", chain)
    return q


def base_pose_from_document(path: Path, doc: dict) -> np.ndarray | None:
    """The base's inertial pose a state document gives (``base_T_inertial_m``, 4x4, metres), or
    None. Its rotation must be one (projected onto SO(3) like a case target's)."""
    if "base_T_inertial_m" not in doc:
        return None
    f = Fields(path, doc)
    T, _ = checked_pose(
        f.array("base_T_inertial_m", (4, 4)), source=f.source, where="base_T_inertial_m"
    )
    return T


def base_pose_from_plan(path: Path, doc: dict) -> np.ndarray | None:
    """The base's inertial pose (4x4, metres) at the end of an earlier plan: its plan.json's
    ``free_floating.base_rotation_final`` and ``base_position_final_m``; None for a plan.json
    without a ``free_floating`` record. The rotation must be one (projected onto SO(3))."""
    record = doc.get("free_floating")
    if record is None:
        return None
    f = Fields(path, record, "free_floating")
    if not isinstance(f.table, dict):
        raise f.error(None, "must be a table")
    T = np.eye(4)
    T[:3, :3] = f.array("base_rotation_final", (3, 3))
    T[:3, 3] = f.array("base_position_final_m", (3,))
    parts = (f.name("base_rotation_final"), f.name("base_position_final_m"))
    T, _ = checked_pose(T, source=f.source, where=f.prefix, parts=parts)
    return T


def plan_end_name(path: Path, doc: dict) -> str:
    """The name a start read from an earlier plan's plan.json takes: its ``goal.name`` (a name
    of at most ``bounds.NAME_MAX_CHARS["endpoint"]`` characters), else the name of the folder
    the plan.json is in. InputError naming the file and the field otherwise. The name is for
    people (titles, messages): :func:`~smsrs_plan.planning.output.files.default_plan_dir` makes it
    safe before it becomes part of a folder name."""
    goal = doc.get("goal")
    if not isinstance(goal, dict):
        raise InputError(path, "goal", "must be a table (the end of the plan)")
    f = Fields(path, goal, "goal")
    fallback = Path(path).resolve().parent.name or "plan"
    return f.string("name", fallback[: bounds.NAME_MAX_CHARS["endpoint"]], name_kind="endpoint")
