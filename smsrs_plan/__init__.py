"""smsrs-plan: reconfiguration planning for space modular self-reconfigurable satellites.

The IK API needs neither ruckig nor matplotlib::

    from smsrs_plan import load_chain, load_case, solve_ik
    res = solve_ik(load_case("case1"), seed=0)

The names below are imported on first use (PEP 562), so ``import smsrs_plan`` loads no solver.
Where things are: :mod:`smsrs_plan.model` (files, chain, kinematics, cases, fitness),
:mod:`smsrs_plan.search` (global methods), :mod:`smsrs_plan.ik` (IPOPT stages, ``solve_ik``),
:mod:`smsrs_plan.planning` (motion check, paths, trajectories, ``plan``), :mod:`smsrs_plan.bench`.
"""

from .lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "load_chain": "model.chain",
    "load_case": "model.cases",
    "load_state": "model.cases",
    "make_case": "model.cases",
    "module_poses": "model.kinematics",
    "InputError": "model.files",
    "solve_ik": "ik.solve",
    "IKResult": "ik.solve",
    "plan": "planning.pipeline",
    "PlanResult": "planning.result",
    "PlanningError": "planning.result",
    "CompromiseError": "planning.result",
    "PlanOptions": "planning.options",
    "write_plan": "planning.output.files",
    "describe_plan": "planning.output.report",
    "base_poses": "planning.attitude.physics",
}
__all__ = [*_EXPORTS, "__version__"]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
