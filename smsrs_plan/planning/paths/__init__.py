"""Paths: certified collision-free waypoints when the straight joint-space motion collides.

- :mod:`.detour`: :func:`~.detour.find_detour`, OMPL RRTConnect with the certified edge check;
- :mod:`.pathopt`: :func:`~.pathopt.find_path` (CasADi path optimisation) and
  :func:`~.pathopt.shorten_path` (a given path shortened by IPOPT);
- :mod:`.knots`: the knot NLP both optimisations are built on.
"""

from ...lazy import lazy_exports

_EXPORTS = {
    "find_detour": "detour",
    "find_path": "pathopt",
    "shorten_path": "pathopt",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
