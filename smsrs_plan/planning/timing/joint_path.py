"""Smooth joint paths ``q(s)``, ``s ∈ [0, 1]``: the geometric path a motion follows.

A path is what the base's free-floating attitude depends on (not the timing along it), so a
motion that must end at a given base attitude is planned as a path first and then timed along
itself. :class:`JointPath` is the protocol every path follows: ``path(s, order)`` gives the
``order``-th derivative ``dᵒq/dsᵒ`` (rad) at an array of path parameters, and
``derivative_bound(order)`` a per-joint bound of its magnitude over the whole of ``[0, 1]``
(what a certified check between two evaluated points needs).

:class:`HarmonicPath` is the straight segment from ``q_start_rad`` to ``q_goal_rad`` plus sine
harmonics that vanish at both ends::

    q(s) = q_start + s·(q_goal − q_start) + Σ_k C_k sin(k π s),   k = 1 .. K

Angles in radians; ``s`` has no unit.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

__all__ = ["JointPath", "HarmonicPath"]


class JointPath(Protocol):
    """A joint path ``q(s)``, ``s ∈ [0, 1]``, with ``q(0) = q_start_rad``, ``q(1) = q_goal_rad``."""

    q_start_rad: np.ndarray
    q_goal_rad: np.ndarray

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        """(len(s), n_joints): the ``order``-th derivative of q with respect to s (rad)."""
        ...

    def derivative_bound(self, order: int) -> np.ndarray:
        """(n_joints,): an upper bound of ``|dᵒq_j/dsᵒ|`` over ``s ∈ [0, 1]`` (rad)."""
        ...


class HarmonicPath:
    """``q(s) = q_start + s·Δq + Σ_k C[k-1] sin(k π s)`` (module docstring).

    ``coefficients_rad`` (K, n_joints): the amplitude of harmonic k = 1 .. K per joint (rad);
    K = 0 is the straight segment.
    """

    def __init__(
        self, q_start_rad: np.ndarray, q_goal_rad: np.ndarray, coefficients_rad: np.ndarray
    ) -> None:
        self.q_start_rad = np.asarray(q_start_rad, float).copy()
        self.q_goal_rad = np.asarray(q_goal_rad, float).copy()
        n = self.q_start_rad.size
        C = np.asarray(coefficients_rad, float)
        self.coefficients_rad = C.reshape(-1, n) if C.size else np.zeros((0, n))
        self._k_pi = np.pi * np.arange(1, len(self.coefficients_rad) + 1)

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        C, kpi = self.coefficients_rad, self._k_pi
        phase = np.outer(s, kpi)  # (len(s), K)
        # d^o/ds^o sin(x) = sin(x + o·π/2), times (kπ)^o
        harmonics = np.sin(phase + order * math.pi / 2) * kpi**order
        out = harmonics @ C
        dq = self.q_goal_rad - self.q_start_rad
        if order == 0:
            out += self.q_start_rad + np.outer(s, dq)
        elif order == 1:
            out += dq
        return out

    def derivative_bound(self, order: int) -> np.ndarray:
        bound = (self._k_pi**order) @ np.abs(self.coefficients_rad)
        if order == 0:
            return bound + np.maximum(np.abs(self.q_start_rad), np.abs(self.q_goal_rad))
        if order == 1:
            return bound + np.abs(self.q_goal_rad - self.q_start_rad)
        return bound
