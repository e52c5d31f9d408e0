"""Output: what a finished plan writes and shows; it imports no solver.

- :mod:`.files`: plan.json and trajectory.csv; :func:`~.files.write_plan`, the whole folder,
  all or nothing;
- :mod:`.report`: :func:`~.report.describe_plan`, the text report;
- :mod:`.scenes`: what each picture shows, plain data from the PlanResult;
- :mod:`.drawers`: the processes that draw the scenes (started before the plan is computed);
- :mod:`.figures`: configuration.png and trajectory.png; :mod:`.film`: the film;
- :mod:`.viewer`: plan.html, the plan in a browser (its data, and the page with plotly.js
  from ``viewer_page/``).
"""

from ...lazy import lazy_exports

_EXPORTS = {
    "write_plan": "files",
    "describe_plan": "report",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
