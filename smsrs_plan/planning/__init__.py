"""Reconfiguration planning: from a start configuration to the one a task asks for.

The orchestration lives here; each concept of a plan has a room of its own:

- :mod:`.pipeline`: :func:`~.pipeline.plan`, a short sequence of stages with typed results;
  :mod:`.result`: its :class:`~.result.PlanResult` and the errors of a plan that cannot be made;
- :mod:`.options`: :class:`~.options.PlanOptions`, every choice with its default and check;
- :mod:`.endpoints`: start and goal read and checked once;
- :mod:`.motion_check`: the certified core (the clearance bound and the one bisection);
- :mod:`.paths`: collision-free waypoints when the straight motion collides;
- :mod:`.timing`: jerk-limited trajectories through waypoints or along a smooth path;
- :mod:`.attitude`: the free-floating base: its motion, and paths that put it where it must be;
- :mod:`.output`: the plan's files, text report, figures and film (imports no solver).

Data flows one way: paths and timing use the motion check; attitude uses paths' and timing's
results; output reads a finished :class:`~.result.PlanResult`.
"""
