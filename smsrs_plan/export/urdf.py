"""The chain as a URDF robot description (RViz, Drake, pinocchio, MuJoCo, SPART...), written
with yourdfpy.

Names are the project's: every module is a link of its own name (``base``, ``a1`` … ``b4``)
whose frame is the module frame of :mod:`smsrs_plan.model.kinematics`, and every actuated joint
is a revolute joint named as in the joint vector (``qa1`` … ``qb12``), so a configuration of
``plan.json`` (``joint_names``, ``q_deg``) drives the URDF model as it is. The root link is
``base``: the URDF's world frame is the base frame Σ_b.

One D-H row (Eq. 3), ``Rot(x, α) Tran(a, 0, 0) Rot(z, θ_offset + q) Tran(0, 0, d)``, is one URDF
joint: its origin is the constant ``Rot(x, α) Tran(a, 0, 0) Rot(z, θ_offset) Tran(0, 0, d)`` and
it turns about its child's z axis (``Rot(z, q)`` commutes with the last two factors). A fixed row
(side b's virtual joint Jv) is a fixed joint ``<side>_fixed<k>``. A URDF joint joins two links,
so the frames between two modules (two per assembly of three joints on smsrs9, 17 in all with
Jv's) are links of their own, ``side_<side>_frame<k>`` (k = the row, counted from the base
outward as in the chain file's ``link``). They carry no mass, as in the project's physics
(:mod:`smsrs_plan.model.dynamics`: the joint assemblies are massless). A module name equal to one
of these generated names is refused (:class:`InputError`): the file would hold two links of one
name.

Each module link has a box visual (the cube of edge ``2 r / √3`` whose body diagonal is the
collision sphere's diameter), a sphere collision of the chain's ``radius_m`` and an inertial from
the module's mass properties as the chain holds them (``mass_kg``, ``inertia_kg_m2`` about the
centre of mass in the module frame, ``com_offset_m`` in the module frame; a chain file without
them gets the loader's uniform 20 kg solid cube of the module's edge,
:class:`~smsrs_plan.model.chain.Module`).

MuJoCo refuses a moving body without mass ("mass and inertia of moving bodies must be larger
than mjMINVAL"), and the frame links between the joints are such bodies. The file carries
MuJoCo's own URDF extension, ``<mujoco><compiler boundmass=… boundinertia=… fusestatic="false"/>
</mujoco>``, which other readers ignore: inside MuJoCo alone every body gets at least
:data:`MUJOCO_BOUND_MASS_KG` and :data:`MUJOCO_BOUND_INERTIA_KG_M2` (the frame links; a module is
far above both), and the fixed links keep their own bodies (and names). The URDF's inertials stay
the project's physics for every other reader; what the bound changes in MuJoCo is measured in
docs/design.md (section 6b).

Joint limits: position (rad) and velocity (rad/s) from the chain file. The chain file has no
torque limits, and URDF requires ``effort`` (the largest torque, N m: 0 would forbid any
torque); it is :data:`EFFORT_NOT_GIVEN_N_M`, said in the file's comment to stand for "not given".

Units: metres, radians, kilograms (URDF's own).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..model.chain import DEFAULT_MASS_KG, SIDES, Chain, Module, Row, as_chain, dh_transform
from ..model.files import InputError
from ..writing import OutputError, write_atomic

__all__ = [
    "DEFAULT_MASS_KG",
    "EFFORT_NOT_GIVEN_N_M",
    "MUJOCO_BOUND_INERTIA_KG_M2",
    "MUJOCO_BOUND_MASS_KG",
    "module_inertial",
    "urdf_robot",
    "urdf_text",
    "write_urdf",
]

# A torque limit far above anything the chain's motions need (smsrs-plan simulate reports the
# peak joint torque of a plan): URDF requires the attribute, and the chain file gives none.
EFFORT_NOT_GIVEN_N_M = 1e6
# MuJoCo's compiler lower bounds (boundmass, boundinertia): the massless frame links get these
# inside MuJoCo only; 1e-6 kg is 5e-8 of a 20 kg module, 1e-9 kg m² 2e-9 of its 0.533 kg m².
MUJOCO_BOUND_MASS_KG = 1e-6
MUJOCO_BOUND_INERTIA_KG_M2 = 1e-9
_COLOURS = {
    "base": (0.45, 0.45, 0.45, 1.0),
    "a": (0.12, 0.47, 0.71, 1.0),
    "b": (1.0, 0.50, 0.05, 1.0),
}


def _yourdfpy():
    try:
        import yourdfpy
    except ImportError:  # an optional extra: say how to get it
        raise ImportError("URDF export needs yourdfpy: pip install 'smsrs-plan[urdf]'") from None
    return yourdfpy


def cube_edge_m(module: Module) -> float:
    """Edge of the cube whose body diagonal is the module's collision sphere diameter (m)."""
    return 2.0 * module.radius_m / math.sqrt(3.0)


def module_inertial(module: Module) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass_kg, inertia_kg_m2 (3, 3) about the COM in the module frame, com_offset_m (3,))``:
    the module's mass properties as the physics uses them (``dynamics.mass_properties``)."""
    inertia = np.asarray(module.inertia_kg_m2, float)
    if inertia.shape == (3,):
        inertia = np.diag(inertia)
    return (
        float(module.mass_kg),
        inertia.reshape(3, 3),
        np.asarray(module.com_offset_m, float).reshape(3),
    )


def _origin(row: Row) -> np.ndarray:
    """The constant part of the row's transform (its ``q`` set to zero), 4x4."""
    return np.array(
        dh_transform(row.alpha_rad, row.a_m, 0.0, row.d_m, row.theta_offset_rad), dtype=float
    )


def _link(y, name: str, module: Module | None):
    if module is None:
        return y.Link(name=name)
    mass, inertia, com = module_inertial(module)
    origin_com = np.eye(4)
    origin_com[:3, 3] = com
    edge = float(f"{cube_edge_m(module):.15g}")  # 0.4, not 0.4000000000000001
    material = y.Material(name=f"side_{module.side}")
    return y.Link(
        name=name,
        inertial=y.Inertial(origin=origin_com, mass=mass, inertia=inertia),
        visuals=[
            y.Visual(
                name=f"{name}_cube",
                origin=np.eye(4),
                geometry=y.Geometry(box=y.Box(size=np.array([edge, edge, edge]))),
                material=material,
            )
        ],
        collisions=[
            y.Collision(
                name=f"{name}_sphere",
                origin=np.eye(4),
                geometry=y.Geometry(sphere=y.Sphere(radius=module.radius_m)),
            )
        ],
    )


def _check_names(chain: Chain, links: list, joints: list) -> None:
    """InputError (the chain file, its ``modules[i].name``) when a module's name is one the
    file gives to another link or joint: a URDF needs distinct link names and joint names."""
    for kind, items in (("link", links), ("joint", joints)):
        seen: set[str] = set()
        for item in items:
            if item.name in seen:
                i = chain.module_names.index(item.name) if item.name in chain.module_names else None
                if i is None:  # two generated names: not possible from the rows, but say so
                    raise InputError(chain.source, None, f"two URDF {kind}s named {item.name!r}")
                raise InputError(
                    chain.source,
                    f"modules[{i}].name",
                    f"{item.name!r} is the name the URDF export gives to another {kind} "
                    "(a frame between modules is side_<side>_frame<k>, a fixed row "
                    "<side>_fixed<k>): rename the module",
                )
            seen.add(item.name)


def urdf_robot(chain: Chain):
    """The chain as a ``yourdfpy.Robot`` (links, joints and materials; see the module docstring)."""
    y = _yourdfpy()
    at_frame: dict[tuple[str, int], list[Module]] = {}
    for m in chain.modules:
        at_frame.setdefault(("a" if m.side == "base" else m.side, m.link), []).append(m)
    base = chain.base_module
    links = [_link(y, base.name, base)]
    joints = []

    def attach_extra(parent: str, modules: list[Module]) -> None:
        for m in modules:  # further modules on a frame that already has a link: fixed, coincident
            links.append(_link(y, m.name, m))
            joints.append(
                y.Joint(
                    name=f"{m.name}_fixed",
                    type="fixed",
                    parent=parent,
                    child=m.name,
                    origin=np.eye(4),
                )
            )

    attach_extra(base.name, [m for m in at_frame.get(("a", 0), []) if m is not base])
    for side in SIDES:
        parent = base.name
        for k, (row, joint) in enumerate(chain.row_walk(side), start=1):
            here = at_frame.get((side, k), [])
            child = here[0].name if here else f"side_{side}_frame{k}"
            links.append(_link(y, child, here[0] if here else None))
            if joint is None:
                joints.append(
                    y.Joint(
                        name=f"{side}_fixed{k}",
                        type="fixed",
                        parent=parent,
                        child=child,
                        origin=_origin(row),
                    )
                )
            else:
                joints.append(
                    y.Joint(
                        name=chain.joint_names[joint],
                        type="revolute",
                        parent=parent,
                        child=child,
                        origin=_origin(row),
                        axis=np.array([0.0, 0.0, 1.0]),
                        limit=y.Limit(
                            effort=EFFORT_NOT_GIVEN_N_M,
                            velocity=row.velocity_max_rad_s,
                            lower=row.q_min_rad,
                            upper=row.q_max_rad,
                        ),
                    )
                )
            attach_extra(child, here[1:])
            parent = child
    _check_names(chain, links, joints)
    materials = [
        y.Material(name=f"side_{s}", color=y.Color(rgba=np.array(c)))
        for s, c in _COLOURS.items()
        if any(m.side == s for m in chain.modules)
    ]
    return y.Robot(name=chain.name, links=links, joints=joints, materials=materials)


def urdf_text(chain: Chain | str | os.PathLike) -> str:
    """The URDF file of ``chain`` (a Chain, a bundled name or a chain file) as text."""
    from lxml import etree  # yourdfpy's XML library

    chain = as_chain(chain)
    y = _yourdfpy()
    tree = y.URDF(robot=urdf_robot(chain), build_scene_graph=False, load_meshes=False).write_xml()
    root = tree.getroot()
    n_frames = sum(1 for link in root.iter("link") if link.find("inertial") is None)
    total_kg = sum(float(m.mass_kg) for m in chain.modules)
    comment = (
        f" {chain.name}, written by smsrs-plan from {Path(chain.source).name}. Links named as "
        f"the modules, frames = module frames (the root link base is the base frame); "
        f"revolute joints named as the joint vector ({chain.joint_names[0]} ... "
        f"{chain.joint_names[-1]}); metres, radians, kilograms. Inertials: the "
        f"{len(chain.modules)} modules' mass properties as the chain holds them ({total_kg:g} kg "
        f"in all; a chain file without them gets a uniform {DEFAULT_MASS_KG:g} kg solid cube of "
        f"the module's edge). The {n_frames} links side_<side>_frame<k> are the D-H frames "
        f"between modules: massless, as in smsrs-plan's physics; the "
        f"<mujoco> element lets MuJoCo (which refuses massless moving bodies) give every body "
        f"at least {MUJOCO_BOUND_MASS_KG:g} kg and {MUJOCO_BOUND_INERTIA_KG_M2:g} kg m^2. The "
        f"chain file gives no torque limits: effort = {EFFORT_NOT_GIVEN_N_M:g} N m stands for "
        f"not given. "
    )
    root.insert(0, etree.Comment(comment))
    mujoco = etree.Element("mujoco")
    etree.SubElement(
        mujoco,
        "compiler",
        attrib={
            "boundmass": f"{MUJOCO_BOUND_MASS_KG:g}",
            "boundinertia": f"{MUJOCO_BOUND_INERTIA_KG_M2:g}",
            "fusestatic": "false",
        },
    )
    root.insert(1, mujoco)
    return etree.tostring(tree, xml_declaration=True, pretty_print=True, encoding="utf-8").decode()


def write_urdf(chain: Chain | str | os.PathLike, path: str | os.PathLike) -> Path:
    """Write the URDF of ``chain`` to ``path`` atomically (a temporary file renamed into place).

    OutputError, with nothing written, when ``path`` cannot be written: a folder, the chain file
    itself (or a link to it), a name too long, no permission..."""
    chain = as_chain(chain)
    path = Path(path)
    try:
        if path.is_dir():
            raise OutputError(path, "is a folder: give the URDF file's name")
        source = Path(chain.source)
        if path.resolve() == source.resolve() or (
            path.exists() and source.exists() and os.path.samefile(path, source)
        ):
            raise OutputError(path, "is the chain file the URDF is made from: choose another name")
        text = urdf_text(chain)
        write_atomic(path, text)
    except OSError as err:
        raise OutputError(path, err.strerror or str(err)) from None
    return path
