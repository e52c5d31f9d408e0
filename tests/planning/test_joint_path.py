"""Joint paths (planning/joint_path.py): derivatives and their bounds."""

import numpy as np

from smsrs_plan.planning.timing.joint_path import HarmonicPath


def test_harmonic_path_ends_derivatives_and_bounds():
    rng = np.random.default_rng(0)
    q0, q1 = rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 5)
    path = HarmonicPath(q0, q1, 0.1 * rng.standard_normal((3, 5)))
    assert np.allclose(path(np.array([0.0, 1.0])), [q0, q1], atol=1e-15)
    s = np.linspace(0.0, 1.0, 20001)
    h = s[1] - s[0]
    for order in range(3):  # each derivative is the finite difference of the one before
        fd = np.gradient(path(s, order), h, axis=0)[1:-1]
        assert np.allclose(fd, path(s, order + 1)[1:-1], atol=1e-5)
    for order in range(4):
        assert np.all(np.abs(path(s, order)).max(axis=0) <= path.derivative_bound(order) + 1e-12)


def test_no_harmonics_is_the_straight_segment():
    q0, q1 = np.zeros(3), np.array([0.3, -0.2, 0.1])
    path = HarmonicPath(q0, q1, np.zeros((0, 3)))
    s = np.linspace(0, 1, 7)
    assert np.allclose(path(s), q0 + np.outer(s, q1 - q0))
    assert np.allclose(path(s, 2), 0.0) and np.allclose(path.derivative_bound(1), np.abs(q1 - q0))
