"""smsrs-plan: reconfiguration planning for space modular self-reconfigurable satellites.

The IK API needs neither ruckig nor matplotlib::

    from smsrs_plan import load_chain, load_case, solve_ik
    res = solve_ik(load_case("case1"), seed=0)

The names below are imported on first use (PEP 562), so ``import smsrs_plan`` loads no solver.
Where things are: :mod:`smsrs_plan.model` (files, chain, kinematics, cases, fitness),
:mod:`smsrs_plan.search` (global methods), :mod:`smsrs_plan.ik` (IPOPT stages, ``solve_ik``),
:mod:`smsrs_plan.planning` (motion check, paths, trajectories, ``plan``), :mod:`smsrs_plan.bench`.
"""

from importlib import import_module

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
    "PlanResult": "planning.pipeline",
    "PlanningError": "planning.pipeline",
    "CompromiseError": "planning.pipeline",
    "PlanOptions": "planning.options",
    "write_plan": "planning.output.files",
    "describe_plan": "planning.output.report",
    "base_poses": "planning.attitude.physics",
}
__all__ = [*_EXPORTS, "__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
