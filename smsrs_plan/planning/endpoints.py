"""The start and the goal of a plan, as given, read and checked once: :func:`resolve_endpoints`.

A start or goal is a bundled name or a file — a state (``q_deg``), a case (``targets``; its IK
is solved later) or, as a start only, the ``plan.json`` of an earlier plan (its end
configuration); which one is decided by :func:`~smsrs_plan.model.files.document_kind`, the one
rule of the project — or an object: a :class:`~smsrs_plan.model.cases.Case`, joint angles (rad),
or as a start the ``PlanResult`` of an earlier plan. The chain is the one given, else the one the
files name (they must agree), else smsrs9. Every joint-angle input is checked by
:func:`~smsrs_plan.model.bounds.check_q` and the chain's limits, every state by one rule of
touching and one of the clearance margin (:func:`check_state`).

Errors: :class:`~smsrs_plan.model.files.InputError` naming the file and field for a file,
TypeError / ValueError naming the argument for an object.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..model import bounds
from ..model.cases import (
    Case,
    base_pose_from_document,
    base_pose_from_plan,
    case_from_document,
    chain_file,
    checked_pose,
    joint_angles,
    plan_end_name,
    state_from_document,
)
from ..model.chain import Chain, as_chain, load_chain
from ..model.files import (
    Fields,
    InputError,
    document_kind,
    printable,
    read_document,
    resolve_file,
)
from ..model.kinematics import kinematics, pair_clearances_m, pair_names
from ..model.result import Result
from .result import PlanResult  # the result of a plan, as the start of the next

__all__ = ["Endpoint", "Endpoints", "resolve_endpoints", "check_state"]


class Endpoint(Result):
    """A start or goal as given: ``name`` (what the user typed, the file stem, or for a plan the
    name of its goal), ``kind`` (``state``, ``case`` or ``plan``: the end configuration of an
    earlier plan), ``source`` (the file, ``(joint array)`` or ``(PlanResult)``), ``case`` (for
    a case, else None), ``q_rad`` (for the others, checked; None for a case) and
    ``base_pose`` (4x4, metres: the base's pose in the inertial frame at the start that the
    endpoint gives — a state's ``base_T_inertial_m``, where an earlier plan left the base —
    or None)."""


class Endpoints(Result):
    """What :func:`resolve_endpoints` returns: ``chain``, ``start`` and ``goal``
    (:class:`Endpoint`)."""


def _stem(ref: str) -> str:
    name = printable(Path(ref).name)
    for suffix in (".toml", ".json"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def _read(ref: str | os.PathLike, role: str) -> tuple[str, Path, dict]:
    """(kind, path, document) of a file reference."""
    what = "start (state, case or plan.json)" if role == "start" else f"{role} (case or state)"
    path = resolve_file(ref, what=what)
    doc = read_document(path)
    kind = document_kind(doc)
    if kind == "plan" and role != "start":
        raise InputError(
            path,
            None,
            "is the plan.json of a plan: it can be the start of the next plan (its end "
            "configuration), not a goal",
        )
    if kind not in ("state", "case", "plan"):
        raise InputError(
            path,
            None,
            f"the {role} must be a state file (with q_deg), a case file (with targets)"
            + (" or a plan.json" if role == "start" else ""),
        )
    return kind, path, doc


def _reference(ref: Any, role: str) -> tuple[str, Path | None, Any]:
    """(kind, path or None, document or object) of what :func:`resolve_endpoints` was given."""
    if isinstance(ref, PlanResult):
        if role != "start":
            raise ValueError(
                "a PlanResult can be the start of a plan (its end configuration), not its goal"
            )
        return "result", None, ref
    if isinstance(ref, Case):
        return "case_object", None, ref
    if isinstance(ref, (str, os.PathLike)):
        return _read(ref, role)
    return "array", None, ref


def _plan_chain_ref(path: Path, doc: dict) -> Path:
    """The chain a plan.json was made on: its recorded source file, else its name (bundled)."""
    if not isinstance(doc.get("chain"), dict):
        raise InputError(path, "chain", "must be a table with the chain's name and source")
    f = Fields(path, doc["chain"], "chain")
    source = doc["chain"].get("source")
    if isinstance(source, str) and Path(source).is_file():
        return Path(source).resolve()
    name = f.string("name")
    try:
        return resolve_file(name, what="chain").resolve()
    except InputError as err:
        raise f.error("name", f"{name!r}: {err.problem}") from None


def _chain_ref(path: Path | str, doc: Any) -> Path | None:
    """The chain file a start/goal document or object names, or None."""
    if isinstance(doc, Chain):
        return Path(doc.source).resolve()
    if isinstance(doc, Case):
        return Path(doc.chain).resolve()
    if document_kind(doc) == "plan":
        return _plan_chain_ref(Path(path), doc)
    if "chain" in doc:
        return chain_file(Fields(path, doc).string("chain"), Path(path))
    return None


def _chain_for(chain: Any, named: list[tuple[Path | str, Any]]) -> Chain:
    if chain is not None:
        return as_chain(chain)
    refs = [(where, ref) for where, doc in named if (ref := _chain_ref(where, doc)) is not None]
    if len({ref for _, ref in refs}) > 1:
        (p1, r1), (p2, r2) = refs[0], refs[-1]
        raise InputError(
            p2,
            "chain",
            f"names chain {r2.stem}, but {p1} names {r1.stem}: start and goal must be on the "
            "same chain (or pass --chain)",
        )
    return load_chain(refs[0][1] if refs else "smsrs9")


def check_state(
    chain: Chain,
    q: np.ndarray,
    source: Any,
    role: str,
    margin_m: float = 0.0,
    field: str | None = "q_deg",
) -> None:
    """One rule for touching: a state whose closest pair is nearer than
    ``bounds.STATE_CLEARANCE_M`` (1 µm, a thousand times the clearance below which the motion
    check stops) is refused, so every accepted state is one the motion check can leave; and one
    for the margin: a pair that counts (``kinematics(chain).counted_pairs``) closer than
    ``margin_m`` is refused too (InputError)."""
    c = pair_clearances_m(chain, q)
    k = int(np.argmin(c))
    if c[k] < bounds.STATE_CLEARANCE_M:
        i, j = pair_names(chain, k)
        what = "overlap" if c[k] <= 0 else "touch"
        raise InputError(
            source,
            field,
            f"modules {i} and {j} {what} (clearance {c[k]:.3g} m, less than "
            f"{bounds.STATE_CLEARANCE_M:g} m): the {role} must be collision-free",
        )
    counted = kinematics(chain).counted_pairs
    if margin_m > 0:
        k = int(counted[np.argmin(c[counted])])
        if c[k] < margin_m:
            i, j = pair_names(chain, k)
            raise InputError(
                source,
                field,
                f"modules {i} and {j} are {c[k] * 1e3:.3f} mm apart, closer than the "
                f"{margin_m * 1e3:g} mm clearance margin the {role} must keep (a smaller "
                "--clearance-margin-m would accept it)",
            )


def _angles(value: Any, chain: Chain, role: str) -> np.ndarray:
    """Joint angles given in code (rad), checked: shape, finite, within the limits."""
    try:
        flat = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(
            f"the {role} must be joint angles (rad), not {type(value).__name__}"
        ) from None
    q = bounds.check_q(flat, chain.n_joints, f"the {role}")
    bad = np.flatnonzero(~chain.within_limits(q))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"the {role}'s joint {chain.joint_names[i]} = {math.degrees(q[i]):g} deg is "
            "outside its limits"
        )
    return q


def _array_endpoint(value: Any, chain: Chain, role: str, margin_m: float) -> Endpoint:
    q = _angles(value, chain, role)
    check_state(chain, q, f"{role} (joint array)", role, margin_m, field=None)
    return Endpoint(
        name=role, kind="state", source="(joint array)", case=None, q_rad=q, base_pose=None
    )


def _plan_endpoint(path: Path, doc: dict, chain: Chain, margin_m: float) -> Endpoint:
    """The end configuration of an earlier plan (its plan.json) as a start, checked."""
    top = Fields(path, doc)
    names = doc.get("joint_names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise top.error("joint_names", "must be a list of joint names (strings)")
    if names != list(chain.joint_names):
        raise top.error(
            "joint_names",
            f"the plan was made on a chain with other joints than {chain.name}'s "
            f"({len(names)} joints)",
        )
    goal = Fields(path, doc["goal"], "goal")
    q = joint_angles(goal, "q_deg", chain)
    check_state(chain, q, path, "start", margin_m, field="goal.q_deg")
    name = plan_end_name(path, doc)  # bounded (a 100 kB goal.name made the drawing take minutes)
    return Endpoint(
        name=name,
        kind="plan",
        source=str(path),
        case=None,
        q_rad=q,
        base_pose=base_pose_from_plan(path, doc),  # where the earlier plan left the base
    )


def _result_endpoint(res: Any, chain: Chain, margin_m: float) -> Endpoint:
    """The end configuration of an earlier PlanResult as a start, checked like joint angles;
    its end base pose checked (and its rotation projected) as a plan.json's is."""
    if res.chain.joint_names != chain.joint_names:
        raise ValueError(
            f"the start (PlanResult) was planned on chain {res.chain.name}, not on "
            f"{chain.name}: its joints differ"
        )
    q = _angles(res.q_goal_rad, chain, "start (PlanResult)")
    check_state(chain, q, "start (PlanResult)", "start", margin_m, field=None)
    ff = res.free_floating
    R = bounds.check_q(np.asarray(ff.R_final, float).reshape(-1), 9, "the start's base rotation")
    p = bounds.check_q(np.asarray(ff.p_final_m, float).reshape(-1), 3, "the start's base position")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R.reshape(3, 3), p
    # the rule of a plan.json's end pose (cases.base_pose_from_plan): one check for both
    fields = ("free_floating.R_final", "free_floating.p_final_m")
    T, _ = checked_pose(T, source="start (PlanResult)", where="free_floating", parts=fields)
    return Endpoint(
        name=res.goal.name, kind="plan", source="(PlanResult)", case=None, q_rad=q, base_pose=T
    )


def _endpoint(
    role: str, ref: Any, kind: str, path: Path | None, doc: Any, chain: Chain, margin_m: float
) -> Endpoint:
    if kind == "state":
        assert path is not None
        q = state_from_document(path, doc, chain)
        check_state(chain, q, path, role, margin_m)
        pose = base_pose_from_document(path, doc) if role == "start" else None
        return Endpoint(
            name=_stem(str(ref)), kind="state", source=str(path), case=None, q_rad=q,
            base_pose=pose,
        )  # fmt: skip
    if kind == "plan":
        assert path is not None
        return _plan_endpoint(path, doc, chain, margin_m)
    if kind == "result":
        return _result_endpoint(doc, chain, margin_m)
    if kind == "array":
        return _array_endpoint(doc, chain, role, margin_m)
    case = doc if path is None else case_from_document(path, doc, chain)
    return Endpoint(
        name=case.name if path is None else _stem(str(ref)),
        kind="case",
        source=case.source if path is None else str(path),
        case=case,
        q_rad=None,
        base_pose=None,
    )


def resolve_endpoints(
    start: Any,
    goal: Any,
    *,
    chain: Chain | str | os.PathLike | None = None,
    clearance_margin_m: float = 0.0,
    base_attitude: str = "free",
) -> Endpoints:
    """Read and check ``start`` and ``goal`` once (module docstring). States must keep
    ``clearance_margin_m`` (m) between the pairs that move relative to each other;
    ``base_attitude="target"`` needs a goal case."""
    s_kind, s_path, s_doc = _reference(start, "start")
    g_kind, g_path, g_doc = _reference(goal, "goal")
    named: list[tuple[Path | str, Any]] = [  # (where, what) of what names a chain
        (doc.source if path is None else path, doc)  # path None: a Case object, from its source
        for kind, path, doc in ((s_kind, s_path, s_doc), (g_kind, g_path, g_doc))
        if kind not in ("array", "result")
    ]
    if s_kind == "result":
        named.append(("start (PlanResult)", s_doc.chain))
    the_chain = _chain_for(chain, named)
    if base_attitude == "target" and g_kind not in ("case", "case_object"):
        raise InputError(
            g_path or "goal",
            None,
            "--base-attitude target needs a goal case (a task with inertial targets), and this "
            "is a state file",
        )
    margin = float(clearance_margin_m)
    return Endpoints(
        chain=the_chain,
        start=_endpoint("start", start, s_kind, s_path, s_doc, the_chain, margin),
        goal=_endpoint("goal", goal, g_kind, g_path, g_doc, the_chain, margin),
    )
