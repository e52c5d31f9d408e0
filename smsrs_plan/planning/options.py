"""Every choice of a plan in one place: its name, default, allowed values, check and help text.

:class:`PlanOptions` is what :func:`~smsrs_plan.planning.pipeline.plan` takes (``plan(start,
goal, seed=3)`` builds one from its keywords), and what the command line's ``plan`` options are
made from (:func:`option_specs`: flag, default, choices and help of each). A PlanOptions is
checked when it is made: a value that cannot be used raises TypeError or ValueError naming the
option (the checks of :mod:`smsrs_plan.model.bounds`).

This module imports no solver (the command line's ``--help`` reads it); the IK method names come
from :mod:`smsrs_plan.search.registry`, which imports none either.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..model import bounds

__all__ = [
    "PlanOptions",
    "plan_options",
    "option_specs",
    "OptionSpec",
    "check_option",
    "option_kind",
    "DEFAULT_CLEARANCE_MARGIN_M",
    "DEFAULT_ITERATIONS",
    "DETOUR_TIME_S",
    "IK_SELECT",
    "PATH_METHODS",
    "TRAJECTORY_MODES",
    "BASE_ATTITUDE_MODES",
]

# The gap every pair of modules that the joints move relative to each other keeps in every stage
# of a plan (the goal's IK, the nearest solution, the path, the certified motion check). 5 mm:
# the bounding sphere is tight along a cube's body diagonal, so spheres touching can mean corners
# touching, and the margin is the only allowance for what the model does not see (joint tracking
# error, module tolerances); 5 mm is how far a 0.1 deg error of one joint moves a point 2.9 m
# from its axis (the outer modules of smsrs9 are up to 3.2 m from the base), small beside the
# 107.18 mm of neighbouring modules, and the paper's cases 1 and 3 are still met exactly.
DEFAULT_CLEARANCE_MARGIN_M = 0.005
DEFAULT_ITERATIONS = 1000  # iterations of a global search: the paper's
DETOUR_TIME_S = 5.0  # OMPL's planning time limit (s); a path that exists is found in far less
IK_SELECT = ("nearest", "best")
# OMPL RRTConnect (detour.py), the same then shortened by IPOPT, or CasADi alone (pathopt.py)
PATH_METHODS = ("detour", "detour+shorten", "pathopt")
TRAJECTORY_MODES = ("nonstop", "rest-to-rest")
BASE_ATTITUDE_MODES = ("free", "keep", "target", "hold")


def _ik_methods() -> tuple[str, ...]:
    from ..search.registry import IK_METHODS

    return tuple(IK_METHODS)


def _method_help() -> str:
    from ..search.registry import GLOBAL_METHODS

    names = ", ".join(
        f"{m.name} ({m.label})" if m.label.lower() != m.name else m.name
        for m in GLOBAL_METHODS.values()
    )
    return (
        "IK method: fast (default; multistart least-squares screening + IPOPT polish), "
        "ipopt (IPOPT from uniform random starts), a global method alone: "
        + names
        + "; or a global method followed by the IPOPT polish: <method>+ipopt, such as "
        "shcp+ipopt (the paper's pipeline)"
    )


def _option(
    default: Any, help: str | Callable[[], str], *, flag: str | None = None, **check: Any
) -> Any:
    """A field of :class:`PlanOptions`: its default (a callable: read when the options are
    made), help text (a callable: read when the command line is built), command-line flag (None: not on the command line) and how it is checked
    (``choices``, ``kind``, ``minimum``, ...)."""
    metadata = {"help": help, "flag": flag, **check}
    if callable(default):
        return field(default_factory=default, metadata=metadata)
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class PlanOptions:
    """The choices of a plan (module docstring); angles in radians, lengths in metres, times in
    seconds."""

    method: str = _option(
        "fast",
        _method_help,
        flag="--method",
        choices=_ik_methods,
    )
    seed: int = _option(0, "random seed of every stage (default 0)", flag="--seed", kind="seed")
    iterations: int = _option(
        DEFAULT_ITERATIONS,
        f"iterations of the global search (default {DEFAULT_ITERATIONS}, as in the paper, at "
        f"most {bounds.MAX_ITERATIONS}; --method fast has none and ignores it)",
        flag="--iterations",
        kind="count",
        maximum=bounds.MAX_ITERATIONS,
    )
    time_budget_s: float | None = _option(
        None,
        "wall time (s) after which no new IK search stage or start begins (every method; the "
        "stage running finishes, so the total can be longer)",
        flag="--time-budget",
        kind="real",
        minimum=0.0,
        strict_minimum=True,
        maximum=bounds.TIME_BUDGET_MAX_S,
        allow_none=True,
    )
    clearance_margin_m: float = _option(
        DEFAULT_CLEARANCE_MARGIN_M,
        "gap (m) every pair of modules that move relative to each other keeps in every stage "
        f"(default {DEFAULT_CLEARANCE_MARGIN_M:g}: the allowance for tracking errors and "
        "tolerances the sphere model does not see)",
        flag="--clearance-margin-m",
        kind="real",
        minimum=0.0,
        maximum=bounds.CLEARANCE_MARGIN_MAX_M,
    )
    ik_select: str = _option(
        "nearest",
        "nearest (default): among equally accurate IK solutions of a goal case the one nearest "
        "the start; best: the IK's own solution",
        flag="--ik-select",
        choices=IK_SELECT,
    )
    fitness_tol: float = _option(
        1e-9,
        "how much worse (paper fitness) than the IK's own solution the nearest one may be",
        kind="real",
        minimum=0.0,
    )
    strict: bool = _option(
        False,
        "refuse to plan to a case met only as a best compromise (exit 1, nothing written)",
        flag="--strict",
        kind="bool",
    )
    path_method: str = _option(
        "detour",
        "when the straight motion collides: detour (default; OMPL RRTConnect with the certified "
        "motion check), detour+shorten (then shortened by IPOPT: shorter motion, slower "
        "planning) or pathopt (CasADi path optimisation)",
        flag="--path",
        choices=PATH_METHODS,
    )
    detour_time_s: float = _option(
        lambda: DETOUR_TIME_S,
        "OMPL's planning time limit for a detour (s)",
        kind="real",
        minimum=0.0,
        strict_minimum=True,
        maximum=bounds.TIME_BUDGET_MAX_S,
    )
    knot_counts: tuple[int, ...] | None = _option(
        None,
        "interior knot counts the path optimisation tries in turn (None: its own)",
        kind="counts",
    )
    trajectory: str = _option(
        "nonstop",
        "nonstop (default): pass waypoints without stopping when that timed motion is certified "
        "collision-free; rest-to-rest: stop at every waypoint",
        flag="--trajectory",
        choices=TRAJECTORY_MODES,
    )
    dt_s: float = _option(
        0.1,
        f"trajectory sample period (s), {bounds.DT_MIN_S:g} .. {bounds.DT_MAX_S:g} (default "
        f"0.1); a plan has at most {bounds.MAX_SAMPLES} samples",
        flag="--dt",
        kind="real",
        minimum=bounds.DT_MIN_S,
        maximum=bounds.DT_MAX_S,
    )
    base_attitude: str = _option(
        "hold",
        "hold (default): choose a smooth path, timed without stopping, along which the base stays "
        "within --attitude-band-deg of its start attitude at every instant and ends on it (with "
        "reaction wheels in the chain file, attitude_control, they hold it exactly); keep: the "
        "base only ends at its start attitude (it turns on the way); target: at the inertial "
        "attitude the goal case implies (each within 0.01 deg, else exit 3); free: the base "
        "turns as the joints move, and plan reports where it ends in the inertial frame",
        flag="--base-attitude",
        choices=BASE_ATTITUDE_MODES,
    )
    attitude_band_rad: float = _option(
        math.radians(1.0),
        "hold: the band (deg) within which the base stays of its start attitude at every "
        "instant of the motion, certified between the samples (default 1); the motion ends "
        "within 0.01 deg of the start attitude",
        flag="--attitude-band-deg",
        kind="real",
        minimum=bounds.ATTITUDE_BAND_MIN_RAD,
        maximum=bounds.ATTITUDE_BAND_MAX_RAD,
        scale=math.pi / 180,  # the command line's value is in degrees
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_option(f.name, getattr(self, f.name)))

    def replace(self, **changes: Any) -> PlanOptions:
        """A copy with ``changes`` (checked); an unknown name is a TypeError naming it."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise TypeError(f"unknown plan option(s): {', '.join(unknown)}")
        return dataclasses.replace(self, **changes)


def plan_options(options: PlanOptions | None = None, **changes: Any) -> PlanOptions:
    """``options`` (default :class:`PlanOptions`) with ``changes`` applied and checked."""
    if options is not None and not isinstance(options, PlanOptions):
        raise TypeError(f"options must be a PlanOptions, not {type(options).__name__}")
    base = PlanOptions() if options is None else options
    return base.replace(**changes) if changes else base


def check_option(name: str, value: Any) -> Any:
    """The value of option ``name`` as the plan uses it; TypeError / ValueError naming it."""
    meta = _FIELDS[name].metadata
    choices = meta.get("choices")
    if choices is not None:
        return bounds.check_choice(value, name, choices() if callable(choices) else choices)
    kind = meta.get("kind")
    if kind == "seed":
        return bounds.check_seed(value, name)
    if kind == "count":
        return bounds.check_count(value, name, maximum=meta.get("maximum"))
    if kind == "bool":
        return bounds.check_bool(value, name)
    if kind == "counts":
        return bounds.check_counts(value, name, maximum=bounds.MAX_KNOTS, allow_none=True)
    limits = {
        k: meta[k] for k in ("minimum", "maximum", "strict_minimum", "allow_none") if k in meta
    }
    return bounds.check_real(value, name, **limits)


_FIELDS = {f.name: f for f in dataclasses.fields(PlanOptions)}


def option_kind(name: str) -> str | None:
    """How option ``name`` is checked: ``seed``, ``count``, ``bool``, ``counts``, ``real``, or
    None for a choice."""
    meta = _FIELDS[name].metadata
    return None if meta.get("choices") is not None else meta.get("kind")


@dataclass(frozen=True)
class OptionSpec:
    """One command-line option of ``plan``: the field ``name`` of PlanOptions, its ``flag``,
    ``default``, ``choices`` (None: any value its check accepts), ``kind``, ``help`` and
    ``scale``: the field's value per unit of the command line's (π/180 for an angle given in
    degrees, 1 else)."""

    name: str
    flag: str
    default: Any
    choices: tuple[str, ...] | None
    kind: str | None
    help: str
    scale: float = 1.0


def option_specs() -> list[OptionSpec]:
    """The options of :class:`PlanOptions` that the command line offers, in field order."""
    out = []
    for f in dataclasses.fields(PlanOptions):
        meta = f.metadata
        if meta.get("flag") is None:
            continue
        choices = meta.get("choices")
        out.append(
            OptionSpec(
                name=f.name,
                flag=meta["flag"],
                default=f.default,
                choices=tuple(choices() if callable(choices) else choices) if choices else None,
                kind=meta.get("kind"),
                help=meta["help"]() if callable(meta["help"]) else meta["help"],
                scale=float(meta.get("scale", 1.0)),
            )
        )
    return out
