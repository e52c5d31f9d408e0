"""The sanity bounds on every input, and the checks of the Python API's arguments.

One owner for "what is a sensible value": the loaders (:mod:`.chain`, :mod:`.cases`), the command
line (:mod:`smsrs_plan.cli`) and the API functions (``solve_ik``, ``plan``, ``make_case``,
``Fitness``) take their ranges from here. docs/design.md, "Input bounds", says why each is what
it is. Units are in the names: metres, degrees (files), seconds.

A value outside its range is refused before any work: ``InputError`` (exit 2) in a file or on the
command line, ``TypeError`` / ``ValueError`` naming the argument in the API.
"""

from __future__ import annotations

import math
import numbers

__all__ = [
    "LENGTH_MAX_M",
    "RADIUS_MIN_M",
    "RADIUS_MAX_M",
    "ANGLE_MAX_DEG",
    "RATE_LIMITS",
    "POSITION_MAX_M",
    "MASS_MIN_KG",
    "MASS_MAX_KG",
    "GYRATION_MIN_M",
    "GYRATION_MAX_M",
    "MIN_MODULES",
    "MAX_MODULES",
    "MAX_JOINTS",
    "MAX_ROWS_PER_SIDE",
    "DT_MIN_S",
    "DT_MAX_S",
    "MAX_SAMPLES",
    "MAX_ITERATIONS",
    "MAX_RUNS",
    "MAX_EVALUATIONS",
    "MAX_STARTS",
    "MAX_JOBS",
    "TIME_BUDGET_MAX_S",
    "STATE_CLEARANCE_M",
    "SEED_MAX",
    "CLEARANCE_MARGIN_MAX_M",
    "NAME_MAX_CHARS",
    "INPUT_MAX_BYTES",
    "check_name",
    "check_seed",
    "check_count",
    "check_real",
    "check_q",
    "check_choice",
    "check_option_dict",
    "check_bool",
    "check_counts",
    "MAX_KNOTS",
]

# --- the chain file ---------------------------------------------------------------------------
LENGTH_MAX_M = 10.0  # |a_m|, |d_m| of one D-H row: a module is 0.4 m; 10 m is a large truss
RADIUS_MIN_M = 1e-3  # bounding-sphere radius of a module: 1 mm ..
RADIUS_MAX_M = 10.0  # .. 10 m
ANGLE_MAX_DEG = 360.0  # |alpha|, |theta_offset|, |theta|, |q_min|, |q_max|: one turn
RATE_LIMITS = {  # per-joint limits (deg/s, deg/s², deg/s³): (min, max)
    "velocity_max_deg_s": (0.01, 3600.0),
    "acceleration_max_deg_s2": (0.01, 36_000.0),
    "jerk_max_deg_s3": (0.01, 360_000.0),
}
MASS_MIN_KG = 1e-3  # mass of one module: 1 g ..
MASS_MAX_KG = 1e5  # .. 100 t (the International Space Station's modules are ~20 t)
# A module's inertia: every principal moment I_k within mass_kg * GYRATION_{MIN,MAX}_M² (its
# radius of gyration sqrt(I_k / m) from 1 µm to 100 m). A body whose mass lies within L of its
# centre of mass has every I_k <= m L²; 100 m is ten times the largest length a chain file
# accepts. The momentum map of model/dynamics.py agrees with a 60-digit reference to 1.3e-15
# over this whole range (benchmarks/mass_extremes.py: k from 1e-12 m to 1e6 m, masses 1 g ..
# 100 t, uneven ones); it breaks down (overflow: zero or NaN base motion, exit 0 before this
# bound) only for moments near 1e103 kg m², far outside.
# --attitude-band-deg of --base-attitude hold: below 0.01 deg the attitude would have to be held
# closer than the integration's own accuracy allows; above 90 deg a band bounds nothing keep does not
ATTITUDE_BAND_MIN_RAD = math.radians(0.01)
ATTITUDE_BAND_MAX_RAD = math.radians(90.0)
# the base's reaction wheels (a chain file's attitude_control): momentum and torque per base axis
# or of the norm; above 100 kN m s the "wheels" would be a space station's control moment gyros
WHEEL_MOMENTUM_MAX_N_M_S = 1e5
WHEEL_TORQUE_MAX_N_M = 1e5
GYRATION_MIN_M = 1e-6
GYRATION_MAX_M = 100.0
MIN_MODULES = 2  # a task relates two modules, a clearance needs a pair
# modules and actuated joints in a chain (the default has 9 and 24): the sizes measured to work
# (benchmarks/scale.py: fast IK and plans at 25 modules / 72 joints; docs/design.md §8)
MAX_MODULES = 25
MAX_JOINTS = 72
MAX_ROWS_PER_SIDE = 128  # D-H rows of one side, fixed rows included

# --- the case file ----------------------------------------------------------------------------
POSITION_MAX_M = 1000.0  # |translation| of a target pose in the inertial frame

# --- states -------------------------------------------------------------------------------------
STATE_CLEARANCE_M = 1e-6  # a start/goal state must keep every pair this far apart (metres)

# --- work -------------------------------------------------------------------------------------
DT_MIN_S = 1e-3  # trajectory sample period: 1 ms (a 1 kHz controller) ..
DT_MAX_S = 60.0  # .. one minute
MAX_SAMPLES = 200_000  # trajectory samples of one plan (about 300 MB of CSV on 24 joints)
MAX_ITERATIONS = 100_000  # iterations of a global search (100 times the paper's 1000)
MAX_RUNS = 1000  # seeded runs per case and algorithm in a bench
MAX_EVALUATIONS = 100_000_000  # fitness evaluations per bench run
MAX_STARTS = 10_000  # IPOPT starts / polished points of one solve
MAX_JOBS = 256  # bench worker processes
TIME_BUDGET_MAX_S = 86_400.0  # one day
SEED_MAX = 2**63 - 1  # seeds: 0 .. the largest 64-bit signed integer
CLEARANCE_MARGIN_MAX_M = 10.0  # a clearance margin: no module pair can keep more (RADIUS_MAX_M)
MAX_KNOTS = 256  # interior knots of a path optimisation (the default tries up to 31)

# --- names ------------------------------------------------------------------------------------
# One length bound per kind of name, in characters, checked where the name is read (a 20 kB
# module name or a 100 kB goal.name made the drawing take minutes). An endpoint (a plan's start
# or goal) is named after a case, a file (its name: at most 255 bytes, up to 4 characters a
# byte once escaped for printing) or an earlier plan's endpoint, so its bound holds any of them.
NAME_MAX_CHARS = {
    "module": 64,  # a module's label in the figures and the joint/URDF names (default a1 .. b4)
    "chain": 256,  # a chain file's name field
    "case": 256,  # a case file's name field
    "endpoint": 1024,  # plan.json's start.name / goal.name
}

# --- input files ------------------------------------------------------------------------------
# The largest file read, per kind (bytes): refused from its size before it is read, and never
# read past the bound (a file larger than memory, a file that grows). The bundled files are
# 0.5 .. 9 kB and a plan.json ~15 kB; a chain of MAX_ROWS_PER_SIDE rows a side is ~75 kB of
# indented JSON.
INPUT_MAX_BYTES = {
    "case": 1 << 20,
    "state": 1 << 20,
    "chain": 4 << 20,
    "plan": 64 << 20,  # a plan.json: its waypoints (a detour's) and reports
    "scheduler": 1 << 20,  # a Dask scheduler file
}


def check_name(value, kind: str, name: str = "name") -> str:
    """A name of ``kind`` (:data:`NAME_MAX_CHARS`): a non-empty string within its bound.
    TypeError / ValueError naming ``name`` (the loaders raise InputError from the same rule)."""
    if not isinstance(value, str) or not value:
        raise TypeError(f"{name} must be a non-empty string, not {type(value).__name__}")
    if len(value) > NAME_MAX_CHARS[kind]:
        raise ValueError(
            f"{name} must be at most {NAME_MAX_CHARS[kind]} characters, not {len(value)}"
        )
    return value


def check_seed(seed: object, name: str = "seed") -> int:
    """A seed: a whole number ≥ 0 (not a bool, not None, not a string). Returns it as int."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(
            f"{name} must be a whole number >= 0 (the same seed gives the same "
            f"result), not {type(seed).__name__} {seed!r}"
        )
    value = int(seed)  # an Integral (numpy's too) compares as its int
    if not 0 <= value <= SEED_MAX:
        raise ValueError(f"{name} must be 0 .. {SEED_MAX}, not {value}")
    return value


def check_count(value: object, name: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    """A whole number in ``minimum .. maximum``; TypeError / ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be a whole number, not {type(value).__name__} {value!r}")
    count = int(value)  # an Integral (numpy's too) compares as its int
    if count < minimum or (maximum is not None and count > maximum):
        upper = f" .. {maximum}" if maximum is not None else " or more"
        raise ValueError(f"{name} must be {minimum}{upper}, not {count}")
    return count


def check_real(
    value,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strict_minimum: bool = False,
    allow_none: bool = False,
) -> float | None:
    """A finite real number in range (``strict_minimum``: > minimum); NaN and inf are refused."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, not {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, not {value}")
    if minimum is not None and (value <= minimum if strict_minimum else value < minimum):
        raise ValueError(
            f"{name} must be {'>' if strict_minimum else '>='} {minimum:g}, not {value:g}"
        )
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}, not {value:g}")
    return value


def check_q(q_rad, n_joints: int, name: str = "q_rad", *, batch: bool = False, finite: bool = True):
    """Joint angles as a float array: ``(n_joints,)``, or ``(N, n_joints)`` with ``batch``
    (a single vector is then one row); finite unless ``finite=False``. ValueError naming
    ``name`` otherwise."""
    import numpy as np  # here, not at import: the command line's --help needs no numpy

    try:
        q = np.asarray(q_rad, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers, not {type(q_rad).__name__}") from None
    if batch:
        if q.ndim == 1 and q.size == n_joints:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != n_joints:
            raise ValueError(f"{name} must have shape (N, {n_joints}), not {q.shape}")
    elif q.shape != (n_joints,):
        raise ValueError(
            f"{name} must have {n_joints} entries (one per joint), not shape {q.shape}"
        )
    if finite and not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return q


def check_option_dict(value, name: str, *, known=None) -> dict:
    """Solver options: None (no options) or a dict of name (str) -> a string, a bool or a finite
    number; with ``known`` (the names a function takes), an unknown name is a TypeError naming
    it. Returns a new dict."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise TypeError(
            f"{name} must be a dict of option names to values, not {type(value).__name__}"
        )
    for key, v in value.items():
        if not isinstance(key, str) or not key:
            raise TypeError(f"{name}: option names must be non-empty strings, not {key!r}")
        if known is not None and key not in known:
            raise TypeError(f"{name}: unknown option {key!r} (known: {', '.join(sorted(known))})")
        if isinstance(v, bool) or isinstance(v, str):
            continue
        if not isinstance(v, numbers.Real) or not math.isfinite(float(v)):
            raise TypeError(
                f"{name}[{key!r}] must be a string, a bool or a finite number, not "
                f"{type(v).__name__} {v!r}"
            )
    return dict(value)


def check_choice(value, name: str, choices) -> str:
    """One of ``choices`` (strings); TypeError / ValueError naming ``name`` and the choices."""
    if not isinstance(value, str):
        raise TypeError(
            f"{name} must be one of {', '.join(choices)}, not {type(value).__name__} {value!r}"
        )
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, not {value!r}")
    return value


def check_bool(value, name: str) -> bool:
    """True or False (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be True or False, not {type(value).__name__} {value!r}")
    return value


def check_counts(
    value, name: str, *, maximum: int | None = None, allow_none: bool = False
) -> tuple[int, ...] | None:
    """A non-empty sequence of whole numbers ≥ 1 (each at most ``maximum``), as a tuple."""
    if value is None and allow_none:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise TypeError(
            f"{name} must be a sequence of whole numbers, not {type(value).__name__} {value!r}"
        )
    items = tuple(value)
    if not items:
        raise ValueError(f"{name} must hold at least one whole number")
    return tuple(check_count(v, f"{name}[{i}]", maximum=maximum) for i, v in enumerate(items))
