"""Timing: jerk-limited joint trajectories (ruckig) inside every joint limit.

- :mod:`.trajectory`: :class:`~.trajectory.TrajectoryResult`, the one ruckig segment builder,
  :func:`~.trajectory.plan_trajectory` (rest to rest at every waypoint), sampling;
- :mod:`.nonstop`: :func:`~.nonstop.plan_nonstop_trajectory`, through the waypoints without
  stopping, certified as timed;
- :mod:`.joint_path`: smooth joint paths ``q(s)`` (the :class:`~.joint_path.JointPath` protocol);
- :mod:`.along_path`: :func:`~.along_path.plan_along_path`, a smooth path timed along itself.
"""

from ...lazy import lazy_exports

_EXPORTS = {
    "TrajectoryResult": "trajectory",
    "plan_trajectory": "trajectory",
    "plan_nonstop_trajectory": "nonstop",
    "plan_along_path": "along_path",
    "JointPath": "joint_path",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
