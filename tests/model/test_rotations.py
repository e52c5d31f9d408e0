"""model/rotations.py against scipy's Rotation (the same rotations, to rounding)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smsrs_plan.model.rotations import (
    matrix_to_quaternion,
    matrix_to_rotvec,
    quaternion_to_matrix,
    rotvec_to_matrix,
)


@pytest.fixture(scope="module")
def rotvecs():
    rng = np.random.default_rng(5)
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.r_[
        rng.uniform(0, np.pi, 300),
        10.0 ** rng.uniform(-12, -3, 60),
        np.pi - 10.0 ** -rng.uniform(3, 9, 40),
    ]
    v = axes * angles[:, None]
    v[0] = 0.0  # the identity
    return v


def test_rotation_vectors_give_scipys_matrices(rotvecs):
    np.testing.assert_allclose(
        rotvec_to_matrix(rotvecs), Rotation.from_rotvec(rotvecs).as_matrix(), rtol=0, atol=1e-15
    )


def test_matrices_give_scipys_quaternions(rotvecs):
    R = Rotation.from_rotvec(rotvecs).as_matrix()
    xyzw = Rotation.from_matrix(R).as_quat(canonical=True)
    wxyz = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    np.testing.assert_allclose(matrix_to_quaternion(R), wxyz, rtol=0, atol=1e-15)
    np.testing.assert_allclose(quaternion_to_matrix(wxyz), R, rtol=0, atol=1e-15)


def test_matrices_give_scipys_rotation_vectors(rotvecs):
    R = Rotation.from_rotvec(rotvecs).as_matrix()
    inside = np.linalg.norm(rotvecs, axis=1) < np.pi - 1e-6  # at pi the sign of the axis is free
    np.testing.assert_allclose(
        matrix_to_rotvec(R)[inside], Rotation.from_matrix(R).as_rotvec()[inside], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, rtol=0, atol=1e-12)


def test_planning_imports_no_scipy_spatial():
    import subprocess
    import sys

    code = (
        "import sys; import smsrs_plan.planning.pipeline, smsrs_plan.planning.output.files; "
        "print('scipy.spatial' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
