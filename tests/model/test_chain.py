"""Kinematics: the symbolic CasADi model against an explicit product of Eq. (3) matrices."""

import math

import numpy as np
import pytest

from smsrs_plan import InputError, load_chain, module_poses


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def tran(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def explicit_pose(module, q_deg):
    """docs/design.md, "The satellite model" written out by hand: rows (90, 0, d, 90) per joint, d = 0.8 every third."""
    side, k = module[0], int(module[1]) if module != "base" else 0
    if module == "base":
        return np.eye(4)
    T = np.eye(4)
    offset = 0
    if side == "b":
        T = T @ rot_x(math.pi) @ tran(0, 0, 0) @ rot_z(0.0) @ tran(0, 0, 0)  # Jv
        offset = 12
    for j in range(3 * k):
        d = 0.8 if j % 3 == 2 else 0.0
        theta = math.radians(q_deg[offset + j] + 90.0)
        T = T @ rot_x(math.radians(90.0)) @ tran(0, 0, 0) @ rot_z(theta) @ tran(0, 0, d)
    return T


def test_straight_chain_at_zero(chain):
    T = module_poses(chain, np.zeros(24))
    names = chain.module_names
    for k in range(1, 5):
        np.testing.assert_allclose(T[names.index(f"a{k}")][:3, 3], [0, 0, 0.8 * k], atol=1e-12)
        np.testing.assert_allclose(T[names.index(f"b{k}")][:3, 3], [0, 0, -0.8 * k], atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_symbolic_model_matches_explicit_product(chain, seed):
    q_deg = np.random.default_rng(seed).uniform(-90, 90, 24)
    T = module_poses(chain, np.radians(q_deg))
    for i, name in enumerate(chain.module_names):
        np.testing.assert_allclose(T[i], explicit_pose(name, q_deg), atol=1e-12, err_msg=name)


@pytest.mark.parametrize("seed", range(3))
def test_neighbours_stay_0_8_m_apart(chain, seed):
    q = np.random.default_rng(seed).uniform(chain.q_min_rad, chain.q_max_rad)
    p = module_poses(chain, q)[:, :3, 3]
    order = ["b4", "b3", "b2", "b1", "base", "a1", "a2", "a3", "a4"]
    idx = [chain.module_names.index(n) for n in order]
    gaps = np.linalg.norm(np.diff(p[idx], axis=0), axis=1)
    np.testing.assert_allclose(gaps, 0.8, atol=1e-12)


def test_chain_metadata(chain):
    assert chain.n_joints == 24
    assert chain.joint_names[0] == "qa1" and chain.joint_names[12] == "qb1"
    np.testing.assert_allclose(np.degrees(chain.q_min_rad), -90)
    np.testing.assert_allclose(np.degrees(chain.q_max_rad), 90)
    assert all(m.radius_m == pytest.approx(0.2 * math.sqrt(3)) for m in chain.modules)
    assert np.all(chain.velocity_max_rad_s > 0) and np.all(chain.jerk_max_rad_s3 > 0)


def test_another_chain_file_works_unchanged(tmp_path):
    """A chain file is data: a 3-module chain with other rows loads and its FK is right."""
    text = """
name = "tiny"
[[modules]]
name = "base"
side = "base"
link = 0
radius_m = 0.1
[[modules]]
name = "tip"
side = "a"
link = 1
radius_m = 0.1
[[modules]]
name = "tail"
side = "b"
link = 1
radius_m = 0.1
[[side_a]]
alpha_deg = 0
a_m = 0.5
d_m = 0.0
q_min_deg = -45
q_max_deg = 45
velocity_max_deg_s = 1
acceleration_max_deg_s2 = 1
jerk_max_deg_s3 = 1
[[side_b]]
alpha_deg = 0
a_m = -0.5
d_m = 0.0
q_min_deg = -45
q_max_deg = 45
velocity_max_deg_s = 1
acceleration_max_deg_s2 = 1
jerk_max_deg_s3 = 1
"""
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    tiny = load_chain(path)
    assert tiny.n_joints == 2
    T = module_poses(tiny, np.radians([30.0, 0.0]))
    np.testing.assert_allclose(T[1], tran(0.5, 0, 0) @ rot_z(math.radians(30)), atol=1e-12)
    np.testing.assert_allclose(T[2][:3, 3], [-0.5, 0, 0], atol=1e-12)


def test_bad_chain_row(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "x"\n[[modules]]\nname = "base"\nside = "base"\nlink = 0\n'
        'radius_m = 0.1\n[[side_a]]\nalpha_deg = 0\na_m = 0\nd_m = "far"\n'
        "q_min_deg = 0\nq_max_deg = 1\n[[side_b]]\nfixed = true\nalpha_deg = 0\n"
        "a_m = 0\nd_m = 0\n"
    )
    with pytest.raises(InputError, match=r"side_a\[0\]\.d_m: must be a number"):
        load_chain(path)


def test_hash_is_the_fields_hash_computed_once_and_not_pickled(chain):
    import pickle

    expected = hash(
        (
            chain.name,
            chain.source,
            chain.rows_a,
            chain.rows_b,
            chain.modules,
            chain.attitude_control,
        )
    )
    assert hash(chain) == expected and hash(chain) == expected
    assert "_hash" not in pickle.loads(pickle.dumps(chain)).__dict__
    assert {chain: 1}[chain] == 1
