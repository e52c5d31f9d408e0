"""The free-floating base: where it goes when the joints move, and paths that put it where a
plan asks (``--base-attitude``).

- :mod:`.physics`: the base's poses in the inertial frame along a joint path
  (:func:`~.physics.base_poses`), the report of a trajectory, the attitude a case implies;
- :mod:`.spline`: the path family, clamped quintic B-splines (:class:`~.spline.SplinePath`);
- :mod:`.magnus`: the compiled model maps, the attitude along a spline by Magnus steps and its
  exact derivative in the control points (at the end, and after every step);
- :mod:`.problem`: the keep/target problem apart from any solver: variables, the time
  surrogate, the end-attitude rows, the growing set of clearance rows;
- :mod:`.solver`: the SQP that takes such a problem;
- :mod:`.smooth`: :func:`~.smooth.smooth_attitude_path`, the entry (attempts, defect
  correction, certification, the one :class:`~.smooth.AttitudePathResult`).

Data flows one way: spline → magnus → problem → solver → smooth.
"""

from ...lazy import lazy_exports

_EXPORTS = {
    "base_poses": "physics",
    "free_floating_report": "physics",
    "target_attitude": "physics",
    "ATTITUDE_TOL_DEG": "physics",
    "SplinePath": "spline",
    "compile_attitude_model": "magnus",
    "AttitudeProblem": "problem",
    "smooth_attitude_path": "smooth",
    "certify_spline": "smooth",
    "AttitudePathResult": "smooth",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
