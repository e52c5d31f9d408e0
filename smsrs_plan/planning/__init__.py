"""Reconfiguration planning: from a start configuration to the one a task asks for.

- :mod:`.pipeline`: :func:`~.pipeline.plan` and its :class:`~.pipeline.PlanResult`;
- :mod:`.motion_check`: certified collision check of straight joint-space segments;
- :mod:`.pathopt`: collision-free waypoints when the straight segment collides;
- :mod:`.trajectory`: jerk-limited, time-optimal joint trajectories (ruckig);
- :mod:`.outputs`: the plan's files (CSV, JSON), written all or nothing;
- :mod:`.figures`: the plan's pictures.
"""
