"""The satellite: a chain file (modified D-H rows, modules, limits) and the D-H transform (Eq. 3).

The symbolic chain built from it is :mod:`smsrs_plan.model.kinematics`.

All poses are in the base module's frame Σ_b (frame 0 of the model); the satellite floats
free, so nothing here knows the inertial pose of the base. Angles are radians in this API.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import bounds
from .files import Fields, InputError, expect_kind, read_document, resolve_file

__all__ = [
    "Row",
    "Module",
    "AttitudeControl",
    "Chain",
    "SIDES",
    "load_chain",
    "as_chain",
    "dh_transform",
    "cos_sin",
    "DEFAULT_MASS_KG",
    "cube_inertia_kg_m2",
]

SIDES = ("a", "b")  # the two sides of the chain, in joint-vector order

_ROW_FIELDS = {
    "alpha_deg",
    "a_m",
    "d_m",
    "theta_offset_deg",
    "q_min_deg",
    "q_max_deg",
    "velocity_max_deg_s",
    "acceleration_max_deg_s2",
    "jerk_max_deg_s3",
    "fixed",
    "theta_deg",
    "name",
}


@dataclass(frozen=True)
class Row:
    """One modified D-H row: ``Rot(x, alpha) Tran(a, 0, 0) Rot(z, theta) Tran(0, 0, d)``.

    For a joint row ``theta = q + theta_offset_rad``; a fixed row has ``theta = theta_offset_rad``
    and no limits (they are NaN).
    """

    alpha_rad: float
    a_m: float
    d_m: float
    theta_offset_rad: float
    fixed: bool
    q_min_rad: float = math.nan
    q_max_rad: float = math.nan
    velocity_max_rad_s: float = math.nan
    acceleration_max_rad_s2: float = math.nan
    jerk_max_rad_s3: float = math.nan


DEFAULT_MASS_KG = 20.0  # a module's mass when the chain file gives none (the paper gives none)


def cube_inertia_kg_m2(mass_kg: float, edge_m: float) -> np.ndarray:
    """Inertia (kg m²) of a uniform solid cube about its centre, in its own axes: ``m·a²/6 · I``."""
    return np.eye(3) * (mass_kg * edge_m**2 / 6.0)


@dataclass(frozen=True, eq=False)
class Module:
    """A cube module: its side (``base``, ``a`` or ``b``), the link frame it sits at, its sphere,
    and its mass properties.

    ``mass_kg``; ``inertia_kg_m2`` (3x3, about the module's centre of mass, in the module frame);
    ``com_offset_m`` (3,): the centre of mass in the module frame. Without them in the chain file
    the module is a uniform solid cube of :data:`DEFAULT_MASS_KG` whose edge is the one of its
    bounding sphere (``2·radius/√3``), centre of mass at the frame origin. The joint assemblies
    between modules carry no mass of their own.
    """

    name: str
    side: str
    link: int
    radius_m: float
    mass_kg: float = DEFAULT_MASS_KG
    inertia_kg_m2: np.ndarray | None = None
    com_offset_m: np.ndarray | None = None

    def __post_init__(self):
        if self.inertia_kg_m2 is None:
            edge = 2 * self.radius_m / math.sqrt(3)
            object.__setattr__(self, "inertia_kg_m2", cube_inertia_kg_m2(self.mass_kg, edge))
        if self.com_offset_m is None:
            object.__setattr__(self, "com_offset_m", np.zeros(3))
        for attr in ("inertia_kg_m2", "com_offset_m"):
            arr = np.array(getattr(self, attr), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)

    def _key(self):
        return (
            self.name,
            self.side,
            self.link,
            self.radius_m,
            self.mass_kg,
            self.inertia_kg_m2.tobytes(),
            self.com_offset_m.tobytes(),
        )

    def __eq__(self, other):
        return isinstance(other, Module) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())


@dataclass(frozen=True, eq=False)
class AttitudeControl:
    """The base's reaction wheels (a chain file's ``[attitude_control]``): the most momentum
    they store, ``momentum_max_N_m_s``, and the most torque they exchange with the base,
    ``torque_max_N_m``, each (3,) per axis of the base frame Σ_b, or the bound of the norm when
    ``momentum_norm`` / ``torque_norm`` (the three values then equal). ``momentum_max`` /
    ``torque_max`` of a vector (…, 3): its per-axis magnitudes, or its norm."""

    momentum_max_N_m_s: np.ndarray
    torque_max_N_m: np.ndarray
    momentum_norm: bool
    torque_norm: bool

    def _key(self):
        return (self.momentum_max_N_m_s.tobytes(), self.torque_max_N_m.tobytes(),
                self.momentum_norm, self.torque_norm)  # fmt: skip

    def __eq__(self, other):
        return isinstance(other, AttitudeControl) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    @staticmethod
    def _use(v: np.ndarray, norm: bool) -> np.ndarray:
        v = np.asarray(v, float)
        return np.linalg.norm(v, axis=-1, keepdims=True) if norm else np.abs(v)

    def momentum_share(self, h: np.ndarray) -> np.ndarray:
        """(…,): the largest share of its limit a momentum (…, 3) (N m s, Σ_b) takes."""
        lim = self.momentum_max_N_m_s[:1] if self.momentum_norm else self.momentum_max_N_m_s
        return (self._use(h, self.momentum_norm) / lim).max(axis=-1)

    def torque_share(self, tau: np.ndarray) -> np.ndarray:
        """(…,): the largest share of its limit a torque (…, 3) (N m, Σ_b) takes."""
        lim = self.torque_max_N_m[:1] if self.torque_norm else self.torque_max_N_m
        return (self._use(tau, self.torque_norm) / lim).max(axis=-1)

    def document(self) -> dict:
        """plan.json's description (SI, Σ_b)."""

        def one(v, norm):
            return float(v[0]) if norm else [float(x) for x in v]

        return {
            "momentum_max_N_m_s": one(self.momentum_max_N_m_s, self.momentum_norm),
            "torque_max_N_m": one(self.torque_max_N_m, self.torque_norm),
            "bounds": {"momentum": "norm" if self.momentum_norm else "per base axis",
                       "torque": "norm" if self.torque_norm else "per base axis"},
        }  # fmt: skip


@dataclass(frozen=True)
class Chain:
    """A two-sided serial chain around the base module.

    ``rows_a`` / ``rows_b`` are listed from the base outward. The joint vector holds the
    non-fixed rows of side a, then those of side b, each from the base outward.
    """

    name: str
    source: str
    rows_a: tuple[Row, ...]
    rows_b: tuple[Row, ...]
    modules: tuple[Module, ...]
    attitude_control: AttitudeControl | None = None  # the base's reaction wheels, if it has any

    # Derived values are computed once per chain (the solvers read them in their inner loops);
    # the arrays are read-only, so no caller can change the chain through them.

    def __hash__(self) -> int:
        """The dataclass's hash of the fields, computed once: every cache of the solvers keys
        on the chain, and its rows and modules hash deeply (why: docs/design.md §5b). Not
        pickled: string hashes differ between processes."""
        value = self.__dict__.get("_hash")
        if value is None:
            value = hash((self.name, self.source, self.rows_a, self.rows_b, self.modules,
                          self.attitude_control))  # fmt: skip
            self.__dict__["_hash"] = value
        return value

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_hash"}

    @functools.cached_property
    def joint_rows(self) -> tuple[Row, ...]:
        return tuple(r for r in self.rows_a + self.rows_b if not r.fixed)

    @functools.cached_property
    def n_joints(self) -> int:
        return len(self.joint_rows)

    def rows(self, side: str) -> tuple[Row, ...]:
        """The D-H rows of side ``"a"`` or ``"b"``, from the base outward."""
        return {"a": self.rows_a, "b": self.rows_b}[side]

    @functools.cached_property
    def _walks(self) -> dict[str, tuple[tuple[Row, int | None], ...]]:
        walks, k = {}, 0
        for side in SIDES:
            steps = []
            for row in self.rows(side):
                steps.append((row, None if row.fixed else k))
                k += 0 if row.fixed else 1
            walks[side] = tuple(steps)
        return walks

    def row_walk(self, side: str) -> tuple[tuple[Row, int | None], ...]:
        """The D-H row walk of side ``"a"`` or ``"b"``: its rows from the base outward, each
        with the joint-vector index of the joint it turns (None: a fixed row). Link frame ``k``
        of the side is the product of the transforms of its first ``k`` rows (frame 0: the
        base's); side b's joints follow side a's in the joint vector."""
        return self._walks[side]

    def side_joints(self, side: str, link: int | None = None) -> range:
        """The joint-vector indices of the joints of side ``side`` (``"base"`` has none) between
        the base and link frame ``link`` of that side (default: all of the side's joints)."""
        if side == "base":
            return range(0)
        walk = self._walks[side]
        first = sum(not r.fixed for r in self.rows_a) if side == "b" else 0
        return range(first, first + sum(k is not None for _, k in walk[:link]))

    @functools.cached_property
    def joint_names(self) -> tuple[str, ...]:
        """``qa1..qaN`` then ``qb1..qbM``: actuated joints of each side, from the base outward."""
        return tuple(
            f"q{side}{k}" for side in SIDES for k in range(1, len(self.side_joints(side)) + 1)
        )

    def _joint_array(self, attr: str) -> np.ndarray:
        values = np.array([getattr(r, attr) for r in self.joint_rows])
        values.setflags(write=False)
        return values

    @functools.cached_property
    def q_min_rad(self) -> np.ndarray:
        return self._joint_array("q_min_rad")

    @functools.cached_property
    def q_max_rad(self) -> np.ndarray:
        return self._joint_array("q_max_rad")

    @functools.cached_property
    def velocity_max_rad_s(self) -> np.ndarray:
        return self._joint_array("velocity_max_rad_s")

    @functools.cached_property
    def acceleration_max_rad_s2(self) -> np.ndarray:
        return self._joint_array("acceleration_max_rad_s2")

    @functools.cached_property
    def jerk_max_rad_s3(self) -> np.ndarray:
        return self._joint_array("jerk_max_rad_s3")

    @functools.cached_property
    def module_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modules)

    def module(self, name: str) -> Module:
        for m in self.modules:
            if m.name == name:
                return m
        raise KeyError(name)

    def module_index(self, name: str) -> int:
        return self.module_names.index(name)

    def chain_order(self, module: Module) -> tuple[int, int]:
        """Sort key along the chain: (0 for base/side a, 1 for side b; link index outward)."""
        return (1 if module.side == "b" else 0, module.link)

    @functools.cached_property
    def base_module(self) -> Module:
        """The base module (side ``"base"``, frame 0: the chain file has exactly one)."""
        return next(m for m in self.modules if m.side == "base")

    def modules_outward(self, side: str) -> tuple[int, ...]:
        """Indices (``modules`` order) of the modules of ``side`` (``"base"``, ``"a"`` or
        ``"b"``) from the base outward."""
        mods = [i for i, m in enumerate(self.modules) if m.side == side]
        return tuple(sorted(mods, key=lambda i: self.modules[i].link))

    @functools.cached_property
    def total_mass_kg(self) -> float:
        """The satellite's mass: the modules' (the joint assemblies carry none), kg."""
        return float(sum(float(m.mass_kg) for m in self.modules))

    def within_limits(self, q_rad: np.ndarray, tol_rad: float = 1e-9) -> np.ndarray:
        q = np.asarray(q_rad, dtype=float)
        return (q >= self.q_min_rad - tol_rad) & (q <= self.q_max_rad + tol_rad)


def _angle(f: Fields, key: str, default=None) -> float:
    """An angle field in degrees, within ±bounds.ANGLE_MAX_DEG."""
    kw = {} if default is None else {"default": default}
    return f.number(
        key, **kw, minimum=-bounds.ANGLE_MAX_DEG, maximum=bounds.ANGLE_MAX_DEG, unit="deg"
    )


def _length(f: Fields, key: str) -> float:
    return f.number(key, minimum=-bounds.LENGTH_MAX_M, maximum=bounds.LENGTH_MAX_M, unit="m")


def _rate(f: Fields, key: str) -> float:
    lo, hi = bounds.RATE_LIMITS[key]
    return f.number(key, minimum=lo, maximum=hi, unit=key.split("_max_")[1].replace("_", "/"))


def _read_row(f: Fields) -> Row:
    f.reject_unknown(_ROW_FIELDS)
    fixed = f.boolean("fixed", False)
    alpha = math.radians(_angle(f, "alpha_deg"))
    a_m = _length(f, "a_m")
    d_m = _length(f, "d_m")
    if fixed:
        return Row(alpha, a_m, d_m, math.radians(_angle(f, "theta_deg", 0.0)), True)
    q_min = _angle(f, "q_min_deg")
    q_max = _angle(f, "q_max_deg")
    if not q_min < q_max:
        raise f.error("q_max_deg", f"must be greater than q_min_deg ({q_min} .. {q_max})")
    return Row(
        alpha,
        a_m,
        d_m,
        math.radians(_angle(f, "theta_offset_deg", 0.0)),
        False,
        math.radians(q_min),
        math.radians(q_max),
        math.radians(_rate(f, "velocity_max_deg_s")),
        math.radians(_rate(f, "acceleration_max_deg_s2")),
        math.radians(_rate(f, "jerk_max_deg_s3")),
    )


def load_chain(name_or_path: str | os.PathLike = "smsrs9") -> Chain:
    """Read a chain file (bundled name such as ``"smsrs9"``, or a path). Raises InputError.

    The chain of a file is read once; a file changed since (its size or modification time) is
    read again.
    """
    if isinstance(name_or_path, Chain):
        raise TypeError("load_chain takes a bundled name or a path, not a Chain (use it as it is)")
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(
            f"load_chain takes a bundled name or a path, not {type(name_or_path).__name__}"
        )
    path = resolve_file(name_or_path, what="chain").resolve()
    try:
        st = path.stat()
    except OSError as err:
        raise InputError(path, None, f"cannot be read ({err.strerror})") from None
    return _load_chain_file(str(path), st.st_mtime_ns, st.st_size)


def as_chain(chain, *, name: str = "chain") -> Chain:
    """The one normalisation of a chain argument: a Chain as it is, a chain file or bundled name
    loaded (:func:`load_chain`); anything else is a TypeError naming ``name``."""
    if isinstance(chain, Chain):
        return chain
    if isinstance(chain, (str, os.PathLike)):
        return load_chain(chain)
    raise TypeError(
        f"{name} must be a Chain, a chain file or a bundled name, not {type(chain).__name__}"
    )


@functools.lru_cache(maxsize=32)
def _load_chain_file(path: str, mtime_ns: int = 0, size: int = 0) -> Chain:
    """The chain of the file at ``path``; ``mtime_ns`` and ``size`` only key the cache."""
    doc = read_document(path, "chain")
    top = Fields(path, doc)
    expect_kind(path, doc, "chain")
    top.reject_unknown({"name", "description", "modules", "side_a", "side_b", "attitude_control"})
    name = top.string("name", Path(path).stem, name_kind="chain")
    rows = {}
    for side in ("a", "b"):
        tables = top.tables(f"side_{side}")
        if len(tables) > bounds.MAX_ROWS_PER_SIDE:
            raise top.error(
                f"side_{side}",
                f"has {len(tables)} rows, more than the "
                f"{bounds.MAX_ROWS_PER_SIDE} this planner handles",
            )
        rows[side] = tuple(_read_row(f) for f in tables)
    n_joints = sum(not r.fixed for side in rows.values() for r in side)
    if n_joints > bounds.MAX_JOINTS:
        raise top.error(
            "side_a",
            f"the chain has {n_joints} joints, more than the "
            f"{bounds.MAX_JOINTS} this planner handles on one machine",
        )
    module_tables = top.tables("modules")
    if len(module_tables) < bounds.MIN_MODULES:
        raise top.error(
            "modules",
            f"{len(module_tables)} module, fewer than the {bounds.MIN_MODULES} a chain needs "
            "(a task relates two modules; a clearance needs a pair)",
        )
    if len(module_tables) > bounds.MAX_MODULES:
        raise top.error(
            "modules",
            f"{len(module_tables)} modules, more than the "
            f"{bounds.MAX_MODULES} this planner handles on one machine",
        )
    modules: list[Module] = []
    for f in module_tables:
        f.reject_unknown(
            {"name", "side", "link", "radius_m", "mass_kg", "inertia_kg_m2", "com_offset_m"}
        )
        mname = f.string("name", name_kind="module")
        side = f.string("side", choices=("base", "a", "b"))
        link = f.integer("link", minimum=0)
        radius = f.number(
            "radius_m", minimum=bounds.RADIUS_MIN_M, maximum=bounds.RADIUS_MAX_M, unit="m"
        )
        mass, inertia, com = _read_mass_properties(f, radius)
        if side == "base" and link != 0:
            raise f.error("link", "the base module sits at frame 0: link must be 0")
        if side != "base" and not 1 <= link <= len(rows[side]):
            raise f.error("link", f"side {side} has links 1..{len(rows[side])}, not {link}")
        if mname in (m.name for m in modules):
            raise f.error("name", f"module {mname!r} is listed twice")
        modules.append(Module(mname, side, link, radius, mass, inertia, com))
    if sum(m.side == "base" for m in modules) != 1:
        raise top.error("modules", 'exactly one module must have side = "base"')
    wheels = _read_attitude_control(top)
    chain = Chain(name, path, rows["a"], rows["b"], tuple(modules), wheels)
    if chain.n_joints == 0:
        raise top.error("side_a", "the chain has no joints")
    return chain


def _read_attitude_control(top: Fields) -> AttitudeControl | None:
    """The optional ``[attitude_control]`` table: ``momentum_max_N_m_s`` and ``torque_max_N_m``,
    each a number (the bound of the norm) or three (per axis of the base frame), positive."""
    if not top.has("attitude_control"):
        return None
    table = top.table.get("attitude_control")
    if not isinstance(table, dict):
        raise top.error("attitude_control", "must be a table (momentum_max_N_m_s, torque_max_N_m)")
    f = Fields(top.source, table, "attitude_control")
    f.reject_unknown({"momentum_max_N_m_s", "torque_max_N_m"})

    def limit(key: str, maximum: float, unit: str) -> tuple[np.ndarray, bool]:
        value = f.table.get(key)
        if isinstance(value, list):
            v = f.array(key, (3,))
            norm = False
        else:
            v = np.full(3, f.number(key))
            norm = True
        if not np.all((v > 0) & (v <= maximum)):
            bad = float(v[(v <= 0) | (v > maximum)][0])
            raise f.error(key, f"must be within 0 .. {maximum:g} {unit} (not 0), not {bad:g}")
        v.setflags(write=False)
        return v, norm

    h, h_norm = limit("momentum_max_N_m_s", bounds.WHEEL_MOMENTUM_MAX_N_M_S, "N m s")
    tau, tau_norm = limit("torque_max_N_m", bounds.WHEEL_TORQUE_MAX_N_M, "N m")
    return AttitudeControl(h, tau, h_norm, tau_norm)


def _read_mass_properties(f: Fields, radius_m: float):
    """``mass_kg``, ``inertia_kg_m2`` (about the centre of mass, module frame: a 3 x 3 matrix, or
    3 numbers, the diagonal: principal moments along the module axes), ``com_offset_m``.

    Absent: the default uniform cube (see :class:`Module`). A given inertia must be symmetric,
    positive definite, satisfy the triangle inequality of its principal moments (``I1 + I2 ≥
    I3``: a physical body's) and have every principal moment within ``mass_kg ·
    bounds.GYRATION_{MIN,MAX}_M²`` (a radius of gyration of 1 µm .. 100 m)."""
    mass = f.number(
        "mass_kg",
        DEFAULT_MASS_KG,
        minimum=bounds.MASS_MIN_KG,
        maximum=bounds.MASS_MAX_KG,
        unit="kg",
    )
    if f.has("inertia_kg_m2"):
        inertia = _inertia(f, mass)
    else:
        inertia = cube_inertia_kg_m2(mass, 2 * radius_m / math.sqrt(3))
    com = f.array("com_offset_m", (3,)) if f.has("com_offset_m") else np.zeros(3)
    distance = math.hypot(*com)  # (no overflow warning for entries near the float range)
    if distance > bounds.LENGTH_MAX_M:
        raise f.error(
            "com_offset_m",
            f"must be within {bounds.LENGTH_MAX_M:g} m of the module "
            f"centre, not {distance:.6g} m away",
        )
    return mass, inertia, com


def _inertia(f: Fields, mass_kg: float) -> np.ndarray:
    """The ``inertia_kg_m2`` field of a module of ``mass_kg``, checked (see
    :func:`_read_mass_properties`), as a symmetric 3 x 3 matrix."""
    key = "inertia_kg_m2"
    value = f.table[key]
    if isinstance(value, list) and len(value) == 3 and not any(isinstance(v, list) for v in value):
        inertia = np.diag(f.array(key, (3,)))
    elif isinstance(value, list) and len(value) == 3:
        inertia = f.array(key, (3, 3))
    else:
        raise f.error(
            key,
            "must be 3 numbers (the principal moments along the module axes) or a 3 x 3 "
            f"array, in kg m^2, not {type(value).__name__} {str(value)[:40]}",
        )
    lo = mass_kg * bounds.GYRATION_MIN_M**2
    hi = mass_kg * bounds.GYRATION_MAX_M**2
    largest = float(np.abs(inertia).max())
    if largest > hi:  # before any decomposition: entries near the float range overflow it
        raise f.error(
            key,
            f"has an entry of {largest:.6g} kg m^2, more than the {hi:.6g} kg m^2 a body of "
            f"{mass_kg:g} kg can have (radius of gyration at most {bounds.GYRATION_MAX_M:g} m)",
        )
    if np.abs(inertia - inertia.T).max() > 1e-9 * (largest or 1.0):
        raise f.error(key, "must be symmetric")
    inertia = (inertia + inertia.T) / 2
    principal = np.linalg.eigvalsh(inertia)
    moments = ", ".join(f"{v:.6g}" for v in principal)
    if principal[0] <= 0:
        raise f.error(key, f"must be positive definite (principal moments {moments} kg m^2)")
    if principal[0] < lo:
        raise f.error(
            key,
            f"has a principal moment of {principal[0]:.6g} kg m^2, less than the {lo:.6g} "
            f"kg m^2 of a radius of gyration of {bounds.GYRATION_MIN_M:g} m at {mass_kg:g} kg",
        )
    if principal[0] + principal[1] < principal[2] * (1 - 1e-9):
        raise f.error(
            key,
            f"violates the triangle inequality: principal moments "
            f"{principal[0]:.6g} + {principal[1]:.6g} < "
            f"{principal[2]:.6g} kg m^2, no body has them",
        )
    return inertia


def cos_sin(angle_rad: float) -> tuple[float, float]:
    """cos and sin of a constant angle, exactly 0 / ±1 at multiples of 90 deg.

    ``math.cos(pi / 2)`` is 6e-17, not 0: snapping keeps the symbolic model free of terms that
    only add rounding noise (about a third of the operations of the default chain).
    """
    k = round(angle_rad / (math.pi / 2))
    if abs(angle_rad - k * math.pi / 2) < 1e-12:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[k % 4]
    return math.cos(angle_rad), math.sin(angle_rad)


def dh_transform(alpha_rad: float, a_m: float, q, d_m: float, theta_offset_rad: float = 0.0):
    """Modified D-H transform of Eq. (3), ``theta = q + theta_offset_rad``, as a 4x4 matrix.

    ``q`` may be a number or a CasADi symbol; the constants' cos/sin are exact at multiples
    of 90 deg.
    """
    ca_, sa = cos_sin(alpha_rad)
    c0, s0 = cos_sin(theta_offset_rad)
    if isinstance(q, (int, float)):
        cq, sq = cos_sin(float(q))
    else:
        cq, sq = ca.cos(q), ca.sin(q)
    ct, st = c0 * cq - s0 * sq, s0 * cq + c0 * sq
    return ca.vertcat(
        ca.horzcat(ct, -st, 0, a_m),
        ca.horzcat(st * ca_, ct * ca_, -sa, -sa * d_m),
        ca.horzcat(st * sa, ct * sa, ca_, ca_ * d_m),
        ca.horzcat(0, 0, 0, 1),
    )
