"""URDF export: read back by real URDF consumers (yourdfpy, pinocchio, MuJoCo), whose forward
kinematics must match the project's module poses, with the project's names, limits, geometry and
inertials; pinocchio's momentum map from the file's inertials must be the project's."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

yourdfpy = pytest.importorskip("yourdfpy")

from smsrs_plan import cli, load_chain
from smsrs_plan.export.urdf import (
    DEFAULT_MASS_KG,
    EFFORT_NOT_GIVEN_N_M,
    MUJOCO_BOUND_INERTIA_KG_M2,
    MUJOCO_BOUND_MASS_KG,
    urdf_text,
    write_urdf,
)
from smsrs_plan.model.dynamics import dynamics
from smsrs_plan.model.files import InputError
from smsrs_plan.model.kinematics import module_poses
from smsrs_plan.writing import OutputError


def _load(path):
    return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    chain = load_chain("smsrs9")
    return chain, _load(write_urdf(chain, tmp_path_factory.mktemp("urdf") / "smsrs9.urdf"))


def test_forward_kinematics_matches_the_model_at_random_configurations(exported):
    chain, urdf = exported
    rng = np.random.default_rng(0)
    for _ in range(25):
        q = rng.uniform(chain.q_min_rad, chain.q_max_rad)
        urdf.update_cfg(dict(zip(chain.joint_names, q)))
        T = module_poses(chain, q)
        for i, m in enumerate(chain.modules):
            np.testing.assert_allclose(
                urdf.get_transform(m.name, "base"), T[i], rtol=0, atol=1e-12, err_msg=m.name
            )


def test_names_limits_and_root(exported):
    chain, urdf = exported
    assert urdf.base_link == "base"
    assert urdf.actuated_joint_names == list(chain.joint_names)
    assert set(chain.module_names) <= set(urdf.link_map)
    for name, lo, hi, v in zip(
        chain.joint_names, chain.q_min_rad, chain.q_max_rad, chain.velocity_max_rad_s
    ):
        joint = urdf.joint_map[name]
        assert joint.type == "revolute"
        assert (joint.limit.lower, joint.limit.upper, joint.limit.velocity) == (lo, hi, v)
        assert joint.limit.effort == EFFORT_NOT_GIVEN_N_M > 1e3  # not 0: a zero torque limit
    assert urdf.joint_map["b_fixed1"].type == "fixed"  # side b's virtual joint Jv


def test_geometry_and_default_inertials(exported):
    chain, urdf = exported
    for m in chain.modules:
        link = urdf.link_map[m.name]
        assert link.collisions[0].geometry.sphere.radius == m.radius_m
        np.testing.assert_allclose(link.visuals[0].geometry.box.size, [0.4] * 3, rtol=1e-15)
        assert link.inertial.mass == DEFAULT_MASS_KG
        np.testing.assert_allclose(link.inertial.inertia, np.eye(3) * 20 * 0.4**2 / 6, rtol=1e-12)
    assert urdf.link_map["side_a_frame1"].inertial is None  # frames between modules: massless


def _uneven(chain):
    """smsrs9 with uneven masses, full inertias and centre-of-mass offsets (seeded)."""
    rng = np.random.default_rng(3)
    modules = []
    for m in chain.modules:
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        principal = rng.uniform(0.3, 0.6, 3)
        modules.append(
            dataclasses.replace(
                m,
                mass_kg=float(rng.uniform(5, 40)),
                inertia_kg_m2=Q @ np.diag(principal) @ Q.T,
                com_offset_m=rng.uniform(-0.05, 0.05, 3),
            )
        )
    return dataclasses.replace(chain, modules=tuple(modules))


def test_module_mass_properties_when_the_chain_has_them(tmp_path):
    """The attributes issue 9 adds to Module (mass_kg, inertia_kg_m2, com_offset_m) are used."""
    chain = load_chain("smsrs9")
    heavy = dataclasses.replace(
        chain,
        modules=tuple(
            dataclasses.replace(
                m,
                mass_kg=12.5,
                inertia_kg_m2=np.diag([0.3, 0.4, 0.5]),
                com_offset_m=np.array([0.01, -0.02, 0.03]),
            )
            for m in chain.modules
        ),
    )
    text = urdf_text(heavy)
    assert "Inertials: the 9 modules' mass properties as the chain holds them (112.5 kg" in text
    urdf = _load(write_urdf(heavy, tmp_path / "heavy.urdf"))
    link = urdf.link_map["a2"]
    assert link.inertial.mass == 12.5
    np.testing.assert_allclose(link.inertial.inertia, np.diag([0.3, 0.4, 0.5]))
    np.testing.assert_allclose(link.inertial.origin[:3, 3], [0.01, -0.02, 0.03])


def test_other_chain_shapes(tmp_path):
    """A chain with a module off the 3-joint pattern still matches (here: the bundled chain
    file with one module moved to another link frame)."""
    chain = load_chain("smsrs9")
    moved = tuple(dataclasses.replace(m, link=10) if m.name == "a4" else m for m in chain.modules)
    chain = dataclasses.replace(chain, modules=moved)
    urdf = _load(write_urdf(chain, tmp_path / "moved.urdf"))
    q = np.radians(np.linspace(-80, 80, chain.n_joints))
    urdf.update_cfg(dict(zip(chain.joint_names, q)))
    np.testing.assert_allclose(
        urdf.get_transform("a4", "base"),
        module_poses(chain, q)[chain.module_index("a4")],
        atol=1e-12,
    )


def test_cli_export(tmp_path, capsys):
    out = tmp_path / "smsrs9.urdf"
    assert cli.main(["export", "urdf", "--chain", "smsrs9", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert _load(out).num_actuated_joints == 24
    assert [p.name for p in tmp_path.iterdir()] == ["smsrs9.urdf"]  # no temporary file left
    assert (
        cli.main(["export", "urdf", "--chain", "no_such_chain", "--out", str(tmp_path / "x")]) == 2
    )
    assert "no such chain" in capsys.readouterr().err
    assert cli.main(["export", "urdf", "--out", str(tmp_path)]) == 4  # a folder: an output
    assert "is a folder" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_out_equal_to_the_chain_file_is_refused_and_nothing_written(tmp_path, capsys):
    chain_file = tmp_path / "mine.toml"
    chain_file.write_text(Path(load_chain("smsrs9").source).read_text())
    before = chain_file.read_bytes()
    (tmp_path / "link.toml").symlink_to(chain_file)
    for out in (chain_file, tmp_path / "link.toml", tmp_path / "sub" / ".." / "mine.toml"):
        code = cli.main(["export", "urdf", "--chain", str(chain_file), "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 4 and "is the chain file" in err and len(err.strip().splitlines()) == 1
        assert chain_file.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.toml", "mine.toml"]


def test_a_module_named_like_a_generated_link_is_refused(tmp_path, capsys):
    """side_a_frame1 is the link between qa1 and qa2: a module of that name would make two."""
    text = Path(load_chain("smsrs9").source).read_text().replace('"a2"', '"side_a_frame1"', 1)
    clash = tmp_path / "clash.toml"
    clash.write_text(text)
    with pytest.raises(InputError, match=r"modules\[2\]\.name: 'side_a_frame1' is the name"):
        urdf_text(clash)
    old = tmp_path / "old.urdf"
    old.write_text("an earlier file")
    assert cli.main(["export", "urdf", "--chain", str(clash), "--out", str(old)]) == 2
    assert "rename the module" in capsys.readouterr().err
    assert old.read_text() == "an earlier file"  # left as it was
    # a module name that no generated link has is fine (side_a_frame3 is module a1's frame)
    clash.write_text(text.replace('"side_a_frame1"', '"side_a_frame3"'))
    assert "side_a_frame3" in _load(write_urdf(clash, tmp_path / "ok.urdf")).link_map


def test_write_urdf_refuses_what_it_cannot_write(tmp_path):
    chain = load_chain("smsrs9")
    with pytest.raises(OutputError, match="is a folder"):
        write_urdf(chain, tmp_path)
    with pytest.raises(OutputError, match="is the chain file"):
        write_urdf(chain, chain.source)
    with pytest.raises(OutputError, match="too long"):
        write_urdf(chain, tmp_path / ("x" * 300))


def test_the_comment_says_what_the_file_holds():
    """smsrs9 gives every module its mass properties: the file says so, and says what effort
    and the massless frame links are."""
    text = urdf_text(load_chain("smsrs9"))
    assert "without mass properties" not in text
    assert "Inertials: the 9 modules' mass properties as the chain holds them (180 kg" in text
    assert "The 17 links side_<side>_frame<k>" in text and "massless" in text
    assert f"effort = {EFFORT_NOT_GIVEN_N_M:g} N m stands for not given" in text
    assert "effort = 0" not in text and 'effort="0' not in text


def test_mujoco_loads_the_file_as_it_is(exported, tmp_path):
    """MuJoCo refuses massless moving bodies; the file's <mujoco> compiler bounds give the 17
    frame links MUJOCO_BOUND_MASS_KG inside MuJoCo alone, and every module its own inertial."""
    mujoco = pytest.importorskip("mujoco")
    chain, urdf = exported
    model = mujoco.MjModel.from_xml_path(str(write_urdf(chain, tmp_path / "smsrs9.urdf")))
    assert model.njnt == chain.n_joints and model.nbody == 1 + len(urdf.link_map)
    frames = [n for n in urdf.link_map if n.startswith("side_")]
    assert len(frames) == 17
    for name in frames:
        body = model.body(name)
        assert body.mass[0] == MUJOCO_BOUND_MASS_KG
        np.testing.assert_array_equal(body.inertia, [MUJOCO_BOUND_INERTIA_KG_M2] * 3)
    for m in chain.modules:
        assert model.body(m.name).mass[0] == m.mass_kg
        np.testing.assert_allclose(np.sort(model.body(m.name).inertia), [20 * 0.4**2 / 6] * 3)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    q = rng.uniform(chain.q_min_rad, chain.q_max_rad)
    for name, value in zip(chain.joint_names, q):
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(model, data)
    T = module_poses(chain, q)
    for i, m in enumerate(chain.modules):
        np.testing.assert_allclose(data.body(m.name).xpos, T[i][:3, 3], atol=1e-12)
        np.testing.assert_allclose(data.body(m.name).xmat.reshape(3, 3), T[i][:3, :3], atol=1e-12)


def test_pinocchio_reads_the_same_kinematics(exported, tmp_path):
    """A second consumer: pinocchio's forward kinematics of the file, joint by joint through its
    own joint names, matches the module poses to 1e-12."""
    pin = pytest.importorskip("pinocchio")
    chain, _ = exported
    model = pin.buildModelFromUrdf(str(write_urdf(chain, tmp_path / "smsrs9.urdf")))
    data = model.createData()
    assert model.nq == chain.n_joints
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(chain.q_min_rad, chain.q_max_rad)
        qp = np.zeros(model.nq)
        for name, value in zip(chain.joint_names, q):
            qp[model.joints[model.getJointId(name)].idx_q] = value
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        T = module_poses(chain, q)
        for i, m in enumerate(chain.modules):
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(m.name)].homogeneous,
                T[i],
                rtol=0,
                atol=1e-12,
                err_msg=m.name,
            )


def test_pinocchio_momentum_map_from_the_file_is_the_projects(tmp_path):
    """The file's inertials are the project's physics: pinocchio, given the URDF with a free
    base, gives the base twist of zero momentum (its centroidal momentum matrix) that
    model/dynamics.py's momentum map gives, on a chain of uneven masses, full inertias and
    centre-of-mass offsets."""
    pin = pytest.importorskip("pinocchio")
    chain = _uneven(load_chain("smsrs9"))
    model = pin.buildModelFromUrdf(
        str(write_urdf(chain, tmp_path / "uneven.urdf")), pin.JointModelFreeFlyer()
    )
    data = model.createData()
    idx_q = [model.joints[model.getJointId(n)].idx_q for n in chain.joint_names]
    idx_v = [model.joints[model.getJointId(n)].idx_v for n in chain.joint_names]
    A = dynamics(chain).map_function
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(chain.q_min_rad, chain.q_max_rad)
        qp = pin.neutral(model)
        qp[idx_q] = q
        Ag = pin.computeCentroidalMap(model, data, qp)  # momentum = Ag v (6 x nv)
        Ab, Aj = Ag[:, :6], Ag[:, idx_v]
        twist = -np.linalg.solve(Ab, Aj)  # base (v, w) in the base frame per joint rate
        A_omega, A_v, _ = (np.array(x) for x in A(q))
        np.testing.assert_allclose(twist[3:], A_omega, atol=1e-10)
        np.testing.assert_allclose(twist[:3], A_v, atol=1e-10)
