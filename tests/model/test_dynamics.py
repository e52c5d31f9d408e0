"""The free-floating physics: mass properties from the chain file, the momentum map, base poses.

The momentum map is checked against an independent computation of the same physics: the
module poses in the inertial frame under the base twist it gives, differentiated by finite
differences (numeric forward kinematics only: no Jacobian, no solve of the model), give total
linear and angular momentum zero to 1e-9 of their scale.
"""

import math
import re

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smsrs_plan import InputError, load_chain
from smsrs_plan.model.dynamics import dynamics, generalized_jacobian
from smsrs_plan.model.kinematics import module_poses
from smsrs_plan.planning.attitude.physics import base_poses, rotation_angle_deg


def test_default_modules_are_uniform_20_kg_cubes(chain):
    for m in chain.modules:
        assert m.mass_kg == 20.0
        np.testing.assert_allclose(m.inertia_kg_m2, np.eye(3) * 20.0 * 0.4**2 / 6)
        np.testing.assert_array_equal(m.com_offset_m, 0.0)
    assert dynamics(chain).total_mass_kg == 180.0


def _chain_text(**module_fields):
    from smsrs_plan.model.files import bundled_dir

    text = (bundled_dir() / "smsrs9.toml").read_text()
    extra = "".join(f"{k} = {v}\n" for k, v in module_fields.items())
    # replace the mass properties of the first module (the base) only
    head, rest = text.split('name = "a1"', 1)
    head = re.sub(r"mass_kg = .*\ninertia_kg_m2 = .*\n", extra, head)
    return head + 'name = "a1"' + rest


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"mass_kg": -1.0}, "mass_kg: must be within 0.001 .. 100000 kg"),
        ({"mass_kg": 1e9}, "mass_kg: must be within 0.001 .. 100000 kg"),
        ({"com_offset_m": "[0, 0, 50]"}, "com_offset_m: must be within 10 m of the module centre"),
        (
            {"inertia_kg_m2": "[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]"},
            "inertia_kg_m2: must be symmetric",
        ),
        ({"inertia_kg_m2": "[[1, 0, 0], [0, -1, 0], [0, 0, 1]]"}, "must be positive definite"),
        ({"inertia_kg_m2": "[[1, 0, 0], [0, 1, 0], [0, 0, 3]]"}, "triangle inequality"),
        ({"inertia_kg_m2": "[[1, 0], [0, 1]]"}, "must be 3 numbers (the principal moments"),
        ({"inertia_kg_m2": "[[1, 0], [0, 1], [0, 0]]"}, "must be a 3 x 3 array"),
        ({"com_offset_m": "[0, 0]"}, "com_offset_m: must be a 3 array"),
    ],
)
def test_bad_mass_properties_are_input_errors(tmp_path, fields, message):
    path = tmp_path / "bad.toml"
    path.write_text(_chain_text(**fields))
    with pytest.raises(InputError) as err:
        load_chain(path)
    assert message in str(err.value) and "modules[0]" in str(err.value)
    assert "\n" not in str(err.value)


def _inertial_momentum(chain, q, qd, v_b, w_b, h=1e-3):
    """P and L (and their scales) of all modules, from finite differences of inertial poses.

    The base moves with the twist (v_b, ω_b) from the identity; the joints with qd.
    """
    masses = [m.mass_kg for m in chain.modules]

    def state(t):
        Rb = Rotation.from_rotvec(t * w_b).as_matrix()
        T = module_poses(chain, q + t * qd)
        R = np.einsum("ij,kjl->kil", Rb, T[:, :3, :3])
        c = t * v_b + np.einsum(
            "ij,kj->ki", Rb, T[:, :3, 3] + np.einsum("kij,j->ki", T[:, :3, :3], np.zeros(3))
        )
        return R, c

    ts = np.array([-2, -1, 1, 2]) * h
    wts = np.array([1, -8, 8, -1]) / (12 * h)  # 4th-order central difference
    Rs, cs = zip(*(state(t) for t in ts))
    R0, c0 = state(0.0)
    c_dot = sum(w * c for w, c in zip(wts, cs))
    R_dot = sum(w * R for w, R in zip(wts, Rs))
    P, L = np.zeros(3), np.zeros(3)
    p_scale = l_scale = 0.0
    for k, m in enumerate(chain.modules):
        W = R_dot[k] @ R0[k].T
        omega = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2
        I_world = R0[k] @ m.inertia_kg_m2 @ R0[k].T
        P += masses[k] * c_dot[k]
        L += np.cross(c0[k], masses[k] * c_dot[k]) + I_world @ omega
        p_scale += masses[k] * np.linalg.norm(c_dot[k])
        l_scale += np.linalg.norm(c0[k]) * masses[k] * np.linalg.norm(c_dot[k]) + np.linalg.norm(
            I_world @ omega
        )
    return P, L, p_scale, l_scale


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_momentum_map_keeps_total_momentum_zero(chain, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(chain.q_min_rad, chain.q_max_rad)
    qd = rng.normal(size=chain.n_joints) * 0.2
    Aw, Av, _ = dynamics(chain).map_function(q)
    w_b, v_b = np.array(Aw) @ qd, np.array(Av) @ qd
    P, L, p_scale, l_scale = _inertial_momentum(chain, q, qd, v_b, w_b)
    assert np.linalg.norm(P) < 1e-9 * p_scale
    assert np.linalg.norm(L) < 1e-9 * l_scale
    # and a base that does not move carries momentum: the check can fail
    P0, L0, _, _ = _inertial_momentum(chain, q, qd, np.zeros(3), np.zeros(3))
    assert np.linalg.norm(L0) > 1e-3 * l_scale


def test_generalized_jacobian_matches_finite_differences(chain):
    rng = np.random.default_rng(5)
    q = rng.uniform(chain.q_min_rad, chain.q_max_rad) * 0.5
    qd = rng.normal(size=chain.n_joints) * 0.1
    J = np.array(generalized_jacobian(chain, "a4")(q))
    Aw, Av, _ = dynamics(chain).map_function(q)
    w_b, v_b = np.array(Aw) @ qd, np.array(Av) @ qd
    h = 1e-5
    k = chain.module_index("a4")

    def pos(t):
        Rb = Rotation.from_rotvec(t * w_b).as_matrix()
        return t * v_b + Rb @ module_poses(chain, q + t * qd)[k][:3, 3]

    np.testing.assert_allclose(J[:3] @ qd, (pos(h) - pos(-h)) / (2 * h), atol=1e-8)


def test_closed_loop_turns_the_base_as_the_issue_reports(chain):
    """qa1 0 -> 0.5 rad, then qb2, then back in the other order: 68.6 deg (the issue's
    independent computation), with every joint back at its start."""
    n = chain.n_joints
    ia, ib = chain.joint_names.index("qa1"), chain.joint_names.index("qb2")
    corners = [np.zeros(n) for _ in range(5)]
    corners[1][ia] = 0.5
    corners[2][[ia, ib]] = 0.5
    corners[3][ib] = 0.5

    def loop(samples):
        s = np.linspace(0, 1, samples)[:, None]
        return np.vstack([a + s * (b - a) for a, b in zip(corners[:-1], corners[1:])])

    Q = loop(801)
    poses = base_poses(chain, Q)
    assert poses.attitude_change_deg[-1] == pytest.approx(68.6, abs=0.05)
    assert poses.com_drift_m < 1e-6
    # second order: half the samples per side give the same to about 4x the error
    coarse = base_poses(chain, loop(401))
    assert rotation_angle_deg(coarse.R[-1].T @ poses.R[-1]) < 1e-4
    # the reverse loop turns it back
    back = base_poses(chain, Q[::-1], R0=poses.R[-1])
    assert rotation_angle_deg(back.R[-1]) < 1e-3


def test_equal_modules_rotation_does_not_depend_on_the_mass(tmp_path, chain):
    from smsrs_plan.model.files import bundled_dir

    text = (bundled_dir() / "smsrs9.toml").read_text()
    text = text.replace("mass_kg = 20.0", "mass_kg = 55.0").replace(
        "0.5333333333333333", str(55.0 * 0.16 / 6)
    )
    path = tmp_path / "heavy.toml"
    path.write_text(text)
    heavy = load_chain(path)
    assert heavy.modules[0].mass_kg == 55.0
    q1 = np.random.default_rng(3).uniform(chain.q_min_rad, chain.q_max_rad) * 0.3
    Q = np.linspace(0, 1, 200)[:, None] * q1
    a, b = base_poses(chain, Q), base_poses(heavy, Q)
    assert rotation_angle_deg(a.R[-1].T @ b.R[-1]) < 1e-9
    assert a.attitude_change_deg[-1] > 1.0
    assert math.isfinite(b.com_drift_m)


@pytest.mark.parametrize("fields", [{}, {"com_offset": True}])
def test_the_numeric_momentum_map_is_the_symbolic_one(tmp_path, chain, fields):
    """momentum_maps (numpy, no symbolic build) gives the symbolic model's A_omega, A_v, H, system inertia and
    centre of mass at random configurations, also with a module whose centre of mass is off its
    frame and whose inertia is not diagonal."""
    from smsrs_plan.model.dynamics import momentum_maps

    if fields:
        path = tmp_path / "offset.toml"
        path.write_text(
            _chain_text(
                mass_kg="31.0",
                inertia_kg_m2="[[0.9, 0.1, 0.0], [0.1, 0.7, 0.05], [0.0, 0.05, 0.8]]",
                com_offset_m="[0.05, -0.02, 0.1]",
            )
        )
        chain = load_chain(path)
    rng = np.random.default_rng(11)
    Q = rng.uniform(chain.q_min_rad, chain.q_max_rad, (20, chain.n_joints))
    mm = momentum_maps(chain, Q)
    dyn = dynamics(chain)
    for k, q in enumerate(Q):
        Aw, Av, com = (np.array(v) for v in dyn.map_function(q))
        H = np.array(dyn.hold_function(q))
        I_sys = np.array(ca.Function("I", [dyn.kin.q], [dyn.system_inertia])(q))
        for got, want in ((mm.A_omega[k], Aw), (mm.A_v[k], Av), (mm.H[k], H),
                          (mm.inertia_kg_m2[k], I_sys)):  # fmt: skip
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
        np.testing.assert_allclose(mm.com_m[k], com.ravel(), rtol=0, atol=1e-13)
