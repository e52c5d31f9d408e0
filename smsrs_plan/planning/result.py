"""What a plan answers: :class:`PlanResult`, and the errors of a plan that cannot be made.

:class:`PlanningError`: no plan exists (the CLI prints its one line and exits 3);
:class:`CompromiseError`: ``strict`` refused a goal met only as a best compromise (exit 1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model.result import Result

if TYPE_CHECKING:
    from ..ik.solve import IKResult

__all__ = ["PlanResult", "PlanningError", "CompromiseError"]


class PlanningError(RuntimeError):
    """No plan exists for the given start and goal (the CLI prints the message and exits 3)."""


class CompromiseError(PlanningError):
    """``plan(..., strict=True)``: the IK of a case met its task only as a best compromise (the
    CLI's ``--strict`` prints the message, writes nothing and exits 1). ``ik`` is that IKResult."""

    def __init__(self, message: str, ik: IKResult):
        super().__init__(message)
        self.ik = ik


class PlanResult(Result):
    """The answer of :func:`plan` (attribute access).

    - ``success``: the goal is met (not a best compromise) and the motion is certified
      collision-free; ``message``: one line saying so
    - ``start``, ``goal``: :class:`~smsrs_plan.planning.endpoints.Endpoint`; ``q_start_rad``,
      ``q_goal_rad`` (rad); ``options``: the :class:`~smsrs_plan.planning.options.PlanOptions`
    - ``ik``: the goal's IKResult at the chosen configuration (None for a goal state);
      ``ik_best``: the first stage's; ``nearest``: the NearestResult (None with ``best``);
      ``start_ik``: the start case's IKResult (None for a start state)
    - ``direct``: the straight segment from start to goal is certified collision-free (no
      waypoints were needed); ``direct_check``: its MotionCheck; ``path``: the DetourResult or
      PathResult when it was not (``options.path_method`` says which)
    - ``waypoints_rad`` (K, n_joints); ``trajectory``: TrajectoryResult (samples, duration;
      ``trajectory.mode``: ``rest-to-rest``, ``nonstop`` or, with keep/target, ``along-path``)
    - ``check``: MotionCheck of the whole motion as executed (the timed motion of a non-stop
      or along-path trajectory, else the piecewise straight path; its clearance is that of the
      pairs that count, ``kinematics(chain).counted_pairs``, and its closest pair);
      ``path_check``: that of the piecewise straight path through the waypoints;
      ``sample_clearance_m``: smallest pair clearance at each trajectory sample (m);
      ``sample_clearance_varying_m``: the same over the pairs that count
    - ``joint_motion_rad`` = q_goal − q_start; ``chain``; ``timing_s`` (ik, path, trajectory,
      attitude, total)
    - ``free_floating``: the base's motion in Σ_I along the trajectory
      (:func:`~smsrs_plan.planning.attitude.physics.free_floating_report`), with
      ``R_start``/``p_start_m`` (the start's base pose: a state's ``base_T_inertial_m``, where an
      earlier plan left the base, else the identity), ``R_goal``, ``goal_matches``,
      ``goal_attitude_error_deg`` (where the executed motion ends from it) and
      ``goal_tolerance_deg`` (keep/target; None for free), ``attitude_path`` (keep/target: the
      AttitudePathResult) and
      ``free_reference`` (keep/target: duration, joint path length and base attitude change of
      the free motion, for comparison)
    """

    @property
    def total_joint_motion_rad(self) -> float:
        return float(np.sum(np.abs(self.joint_motion_rad)))
