"""The free-floating base: where it goes when the joints move, and paths that put it where a
plan asks (``--base-attitude``).

- :mod:`.physics`: the base's poses in the inertial frame along a joint path
  (:func:`~.physics.base_poses`), the report of a trajectory, the attitude a case implies;
- :mod:`.smooth`: :func:`~.smooth.smooth_attitude_path`, the smooth joint path along which the
  base ends at a given attitude (keep, target).
"""

from ...lazy import lazy_exports

_EXPORTS = {
    "base_poses": "physics",
    "free_floating_report": "physics",
    "target_attitude": "physics",
    "ATTITUDE_TOL_DEG": "physics",
    "smooth_attitude_path": "smooth",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
