"""Global search: the paper's SHCP and the 15 algorithms it is compared with, on one protocol.

- :mod:`.registry`: the catalogue (name, label, family, cost per iteration, callable);
- :mod:`.base`: the batched objective, :class:`~.base.SearchResult`, the evaluation recorder;
- :mod:`.swarm`: the particle swarm and its variants (LIW-PSO, SPSO, NLIW-PSO, CPSO, IPSO, PSOPC);
- :mod:`.cmaes`: CMA-ES from the ``cma`` package; :mod:`.shcp`: SHCP;
- :mod:`.metaheuristics`: DE (scipy), GWO, BA, BOA, ABC and the hybrids.

Importing this package loads only the registry; a method's module is imported when it runs.
"""

from .registry import GLOBAL_METHODS, IK_METHODS, Method

__all__ = ["GLOBAL_METHODS", "IK_METHODS", "Method"]
