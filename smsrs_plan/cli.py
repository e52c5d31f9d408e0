"""The ``smsrs-plan`` command line.

Every exit code means one thing (:data:`EXIT_CODES`, listed in ``--help``): 0 done; 1 the answer
is not what was asked or planned (``ik``'s best compromise, ``simulate``'s replay off the plan);
2 bad input (a file, a field, a value: one line ``smsrs-plan: error: ...``); 3 no plan exists;
4 an output cannot be written; 70 an internal error (one line; the traceback with
``--verbose``); 130 interrupted. On every code but 0 and 1 nothing is written.

Messages go to stderr through the ``smsrs_plan`` logger: progress at INFO, warnings as
``smsrs-plan: warning: ...``; ``--quiet`` keeps only errors, ``--verbose`` adds debug lines.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m smsrs_plan.cli: the interrupt policy before the imports
    from smsrs_plan import interrupts as _interrupts

    _interrupts.early()

import argparse
import contextlib
import dataclasses
import functools
import io
import json
import logging
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NoReturn, TextIO

from . import interrupts, memory, sim
from .model import bounds
from .model.files import InputError, printable
from .writing import OutputError

__all__ = ["main", "run", "build_parser", "EXIT_CODES"]

EXIT_OK, EXIT_COMPROMISE, EXIT_INPUT, EXIT_NO_PLAN, EXIT_OUTPUT = 0, 1, 2, 3, 4
EXIT_INTERNAL, EXIT_INTERRUPTED = 70, 130
EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_COMPROMISE: "the answer is not what was asked or planned: ik: the target cannot be "
    "met, the answer is the best compromise; plan --strict: the same, and nothing is written; "
    "simulate: the physics engine's replay differs from the plan (base attitude by more than "
    f"{sim.ATTITUDE_TOL_DEG:g} deg, position {sim.POSITION_TOL_M * 1e3:g} mm, a joint "
    f"{sim.TRACKING_TOL_DEG:g} deg), or the base of a hold plan leaves the band by more than "
    f"{sim.EXCURSION_TOL_DEG:g} deg",
    EXIT_INPUT: "bad input: one line names the file or option, the field and what is wrong",
    EXIT_NO_PLAN: "plan: no collision-free plan exists (nothing is written)",
    EXIT_OUTPUT: "an output cannot be written (one line: which path, why; nothing is written)",
    EXIT_INTERNAL: "internal error (one line; the traceback with --verbose)",
    EXIT_INTERRUPTED: "interrupted",
}
log = logging.getLogger("smsrs_plan")


def _prepare_memory(*, with_scipy: bool = False) -> None:
    """Before a command computes (its input checked), the work buffers of the BLAS libraries it
    will use are allocated (:func:`memory.warm_blas`): memory too short for them is a
    MemoryError now, not an exit 1 from inside OpenBLAS later. ``with_scipy``: scipy's too (a plan
    whose base attitude is kept or targeted: its smooth path imports scipy.linalg anyway)."""
    import numpy  # noqa: F401 (the command loads it anyway)

    if with_scipy:
        import scipy.linalg  # noqa: F401

    memory.warm_blas()


def _ik(args: argparse.Namespace) -> int:
    from .ik.solve import describe, solve_ik
    from .model.cases import load_case
    from .model.chain import load_chain
    from .planning.options import DEFAULT_ITERATIONS

    chain = load_chain(args.chain) if args.chain else None
    case = load_case(args.case, chain)
    _prepare_memory()
    compiled = {None: None, "cached": "cached", "yes": True, "no": False}[args.compiled]
    res = solve_ik(
        case,
        chain,
        method=args.method,
        seed=args.seed,
        iterations=DEFAULT_ITERATIONS if args.iterations is None else args.iterations,
        reached_tol=args.reached_tol,
        time_budget_s=args.time_budget_s,
        clearance_margin_m=args.clearance_margin_m,
        compiled=compiled,
    )
    if args.json:
        print(json.dumps(res.to_json_dict(), indent=2))
    else:
        print(describe(res))
    _say_ignored(args)
    return EXIT_OK if res.success else EXIT_COMPROMISE


def _say_ignored(args: argparse.Namespace) -> None:
    """After a run: the options the method took no notice of."""
    if args.iterations is not None and args.method == "fast":
        log.warning(
            "warning: --iterations was ignored: --method fast has no global search "
            "(--time-budget limits it)"
        )


def _bench(args: argparse.Namespace) -> int:
    from .bench.runs import parse_algorithms, progress_to_stderr, run_bench, write_outputs
    from .model.cases import load_case
    from .writing import check_output_dir, staged_files

    check_output_dir(args.out)  # a bad --out fails now, not after the runs
    algorithms = parse_algorithms(args.algorithms)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if not cases:
        raise InputError("--cases", None, "no case given")
    case_files: dict[str, str] = {}  # a case's name -> the name or path it was given as
    for case in cases:
        case_files.setdefault(load_case(case).name, case)  # bad names fail here, before any run
    _prepare_memory()  # the pool's workers inherit the buffers
    rows, histories = run_bench(
        cases,
        algorithms,
        runs=args.runs,
        iterations=args.iterations,
        evaluations=args.evaluations,
        jobs=args.jobs,
        first_seed=args.first_seed,
        progress=progress_to_stderr,
        scheduler=args.scheduler,
    )
    with staged_files(args.out) as stage:  # all of the files or (an error, Ctrl-C) none
        written = write_outputs(stage, rows, histories)
        if args.plots:
            from .bench.figures import plot_bench

            written += plot_bench(stage, case_files=case_files)
    for path in written:
        print(Path(args.out) / path.name)
    return EXIT_OK


def _plan(args: argparse.Namespace) -> int:
    from .planning.output.drawers import start_drawers

    start_drawers(animation=args.animation)  # they import matplotlib while this plans
    from .planning.output.files import check_plan_dir, write_plan
    from .planning.output.report import describe_plan
    from .planning.pipeline import CompromiseError, PlanningError, plan
    from .writing import check_output_dir

    out = Path(args.out) if args.out else None
    # a bad --out fails in milliseconds, before the solve (the default one: its parent "out")
    check_plan_dir(out) if out is not None else check_output_dir(Path("out"))
    _prepare_memory(with_scipy=args.base_attitude != "free")
    try:
        res = plan(args.from_, args.to, chain=args.chain, options=_plan_options(args))
    except CompromiseError as err:
        print(
            f"smsrs-plan: not planned (--strict): {_one_line(err)}; nothing written",
            file=sys.stderr,
        )
        return EXIT_COMPROMISE
    except PlanningError as err:
        print(f"smsrs-plan: no plan: {err}", file=sys.stderr)
        return EXIT_NO_PLAN
    if res.ik is not None and not res.ik.reached:
        log.warning(
            f"warning: the goal {res.goal.name} is only {res.ik.compromise()}; the plan goes there "
            "(--strict refuses)"
        )
    written = write_plan(res, out, animation=args.animation, viewer=args.viewer)
    out, doc = written.path, written.document
    where = f"files in {printable(out)}/: {', '.join(doc['files'])}"
    if args.json:
        print(json.dumps(doc, indent=2))
        print(where, file=sys.stderr)
    else:
        print(describe_plan(res))
        print(where)
    _say_ignored(args)
    return EXIT_OK


def _export(args: argparse.Namespace) -> int:
    from .export.urdf import urdf_text, write_urdf
    from .model.chain import load_chain
    from .writing import name_as_file_part

    chain = load_chain(args.chain)
    if args.out == "-":
        sys.stdout.write(urdf_text(chain))
        return EXIT_OK
    # the chain's name is a name, never a path (files.name_as_file_part: "../x" stays here)
    out = Path(args.out) if args.out else Path(f"{name_as_file_part(chain.name)}.urdf")
    print(write_urdf(chain, out))
    return EXIT_OK


def _view(args: argparse.Namespace) -> int:
    import webbrowser

    from .planning.attitude.physics import base_poses
    from .planning.output.viewer import VIEWER_FILE, folder_page_data, page_html
    from .sim.mujoco import read_plan_folder
    from .writing import write_atomic

    folder = read_plan_folder(args.plan_dir)  # exit 2 for a folder that is not a plan
    path = Path(folder.path) / VIEWER_FILE
    p_base_m = base_poses(  # the base's position in Σ_I, integrated again along the samples
        folder.chain,
        folder.q_rad,
        qd_rad_s=folder.qd_rad_s,
        t_s=folder.t_s,
        R0=folder.R_start,
        p0_m=folder.p_start_m,
    ).p_m
    try:
        write_atomic(path, page_html(folder_page_data(folder, p_base_m)))
    except OSError as err:
        raise OutputError(path, f"cannot be written ({err.strerror or err})") from None
    print(path)
    if args.open:
        uri = path.resolve().as_uri()
        try:
            opened = webbrowser.open(uri)
        except webbrowser.Error:
            opened = False
        if not opened:
            log.warning(f"warning: no web browser found: open {uri}")
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    from .sim.mujoco import EngineMissing, describe_simulation, simulate_plan

    _prepare_memory()
    try:
        rep = simulate_plan(args.plan_dir)
    except EngineMissing as err:  # an optional extra not installed: exit 2, one line
        raise InputError("simulate", None, err.problem) from None
    if args.json:
        print(json.dumps(rep.to_json_dict(), indent=2))
    else:
        print(describe_simulation(rep))
    return EXIT_OK if rep.success else EXIT_COMPROMISE


def _short(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _typed(
    whole: bool,
    check: Callable[[Any], Any],
    name: str,
    scale: float = 1.0,
    out_of: Callable[[str], str] | None = None,
):
    """An argparse type: the text read as a whole number (``whole``) or a number (times
    ``scale``: a value in degrees for a field in radians), then checked by ``check`` (a check of
    :mod:`~smsrs_plan.model.bounds` or of an option, whose messages start with ``name``; a
    refusal says ``out_of(text)`` when given): one rule for the API and the command line."""

    def parse(text: str):
        try:
            value = int(text) if whole else float(text) * scale
        except ValueError:
            what = "a whole number" if whole else "a number"
            raise argparse.ArgumentTypeError(f"must be {what}, not {_short(text)}") from None
        try:
            return check(value)
        except (TypeError, ValueError) as err:
            message = out_of(text) if out_of else str(err).removeprefix(f"{name} ")
            raise argparse.ArgumentTypeError(message) from None

    return parse


def _bounded(whole: bool, check: Callable[..., Any], **limits: Any):
    """An argparse type checked by one of :mod:`~smsrs_plan.model.bounds`' checks."""
    return _typed(whole, functools.partial(check, name="value", **limits), "value")


_positive_float = _bounded(False, bounds.check_real, minimum=0.0, strict_minimum=True)
_seed = _bounded(True, bounds.check_seed)


def _count(maximum: int):
    return _bounded(True, bounds.check_count, maximum=maximum)


def _option_type(name: str, scale: float = 1.0):
    """An argparse type for option ``name`` of PlanOptions: the text parsed as the option's kind
    (times ``scale``: a value in degrees for a field in radians), then checked by the option's
    own check (one rule for the API and the command line)."""
    from .planning.options import check_option, option_kind

    def out_of(text: str) -> str:  # the bounds in the command line's unit
        low, high = _bound(name, "minimum", scale), _bound(name, "maximum", scale)
        return f"must be within {low} .. {high}, not {text}"

    whole = option_kind(name) in ("seed", "count")
    check = functools.partial(check_option, name)
    return _typed(whole, check, name, scale, out_of if scale != 1.0 else None)


def _bound(name: str, which: str, scale: float) -> str:
    """Option ``name``'s ``which`` bound (``minimum``/``maximum``) in the command line's unit."""
    from .planning.options import PlanOptions

    meta = {f.name: f.metadata for f in dataclasses.fields(PlanOptions)}[name]
    return f"{meta[which] / scale:g}"


def _add_plan_options(
    parser: argparse.ArgumentParser,
    names: list[str],
    *,
    defaults: dict | None = None,
    helps: dict | None = None,
) -> None:
    """The PlanOptions named ``names`` as command-line options: flag, choices, check and help
    from :func:`~smsrs_plan.planning.options.option_specs` (``defaults`` / ``helps``: the
    command's own). An option whose command-line default is None (``--iterations``) is left
    out of PlanOptions when not given, so that its own default holds."""
    from .planning.options import option_specs

    specs = {spec.name: spec for spec in option_specs()}
    for name in names:
        spec = specs[name]
        default = (defaults or {}).get(name, spec.default)
        text = (helps or {}).get(name, spec.help)
        if spec.kind == "bool":
            parser.add_argument(spec.flag, dest=name, action="store_true", help=text)
        elif spec.choices is not None:
            metavar = "METHOD" if name == "method" else None
            parser.add_argument(
                spec.flag, dest=name, default=default, choices=spec.choices, metavar=metavar,
                help=text,
            )  # fmt: skip
        else:
            metavar = {"real": "SECONDS" if name.endswith("_s") else "METRES"}.get(spec.kind or "")
            if name.endswith("_rad"):
                metavar = "DEGREES"
            parser.add_argument(
                spec.flag, dest=name, type=_option_type(name, spec.scale), default=default,
                metavar=metavar, help=text,
            )  # fmt: skip


_IK_OPTIONS = ["method", "seed", "iterations", "time_budget_s", "clearance_margin_m"]
_PLAN_OPTIONS = [*_IK_OPTIONS, "ik_select", "path_method", "trajectory", "dt_s", "base_attitude",
                 "attitude_band_rad", "strict"]  # fmt: skip


def _plan_options(args: argparse.Namespace):
    """The PlanOptions of a ``plan`` command line."""
    from .planning.options import PlanOptions

    given = {name: getattr(args, name) for name in _PLAN_OPTIONS}
    return PlanOptions(**{k: v for k, v in given.items() if v is not None or k == "time_budget_s"})


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of a usage block."""

    def error(self, message: str) -> NoReturn:
        text = " ".join(printable(message).split())  # one line, whatever the value held
        self.exit(EXIT_INPUT, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


NAMES_RULE = (
    "names and paths: a bundled name ({names}: no folder, no .toml/.json suffix) is "
    "always the bundled file; anything else is a path (write ./case1 for a file named "
    "case1 in the working folder)"
)


def _exit_code_text() -> str:
    import textwrap

    from .model.files import bundled_names

    rule = textwrap.fill(NAMES_RULE.format(names=", ".join(bundled_names())), width=90)
    return (
        rule
        + "\n\nexit codes:\n"
        + "\n".join(f"  {code:>3}  {text}" for code, text in EXIT_CODES.items())
    )


def _common_options() -> _Parser:
    """--quiet and --verbose, accepted by every command: the parent of each subcommand's parser,
    hence of their class."""
    common = _Parser(add_help=False)
    group = common.add_mutually_exclusive_group()
    group.add_argument(
        "-q", "--quiet", action="store_true", help="print only errors (no warnings, no progress)"
    )
    group.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="print debug lines too, and the traceback of an internal error",
    )
    return common


def _ik_command(command: Callable[..., _Parser]) -> None:
    """The ``ik`` subcommand's options (``command``: :func:`build_parser`'s factory)."""
    ik = command(
        "ik",
        help="solve the inverse kinematics of a case",
        description="Solve the inverse kinematics of a case (bundled name such as "
        "case1, or a path to a case file).",
    )
    ik.add_argument("case", help="bundled case name (case1, case2, case3, contact) or a case file")
    ik.add_argument("--chain", help="chain file or bundled name (default: the one the case names)")
    _add_plan_options(
        ik,
        _IK_OPTIONS,
        defaults={"iterations": None, "clearance_margin_m": 0.0},
        helps={
            "clearance_margin_m": "gap (m) every pair of modules that move relative to each "
            "other must keep (default 0: the paper's test, spheres apart)"
        },
    )
    ik.add_argument(
        "--reached-tol",
        type=_positive_float,
        default=1e-10,
        help="fitness up to which the target counts as reached (default 1e-10)",
    )
    ik.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ik.add_argument(
        "--compiled",
        choices=("cached", "yes", "no"),
        default=None,
        help="how the fitness and fast's Levenberg-Marquardt residual are evaluated: "
        "'yes' compiles them to C (gcc: seconds, once per machine and task "
        "structure; kept in the cache), 'cached' uses compiled C only when the "
        "cache has it (fast's default), 'no' the CasADi virtual machine; the "
        "answer is the same (default: the method's own)",
    )
    ik.set_defaults(run=_ik)


def _plan_command(command: Callable[..., _Parser]) -> None:
    """The ``plan`` subcommand's options (``command``: :func:`build_parser`'s factory)."""
    pl = command(
        "plan",
        help="plan the motion from a configuration to the one a task asks for",
        description="Plan a collision-free, jerk-limited joint trajectory from a start "
        "configuration to the configuration a task asks for, and write "
        "trajectory.csv, plan.json, configuration.png, trajectory.png, "
        "animation.gif (animation.mp4 when ffmpeg is present) and plan.html (the plan in a "
        "web browser).",
    )
    pl.add_argument(
        "--from",
        dest="from_",
        required=True,
        metavar="START",
        help="start: 'current' (cases/current.toml), a state file (q_deg), the "
        "plan.json of an earlier plan (its end configuration), or a case (its "
        "IK is solved first)",
    )
    pl.add_argument(
        "--to",
        required=True,
        metavar="GOAL",
        help="goal: a case (bundled name or file; its IK is solved) or a state file",
    )
    pl.add_argument(
        "--out",
        help="output folder (default out/<from>-to-<to>/; a plan.json "
        "start is named after that plan's goal)",
    )
    pl.add_argument("--chain", help="chain file or bundled name (default: the one the files name)")
    _add_plan_options(pl, _PLAN_OPTIONS, defaults={"iterations": None})
    pl.add_argument(
        "--no-animation",
        dest="animation",
        action="store_false",
        help="skip animation.gif (animation.mp4 with ffmpeg), the film of the motion "
        "(drawn beside the figures, in a process of its own: benchmarks/plan_time.py)",
    )
    pl.add_argument(
        "--no-viewer",
        dest="viewer",
        action="store_false",
        help="skip plan.html, the plan in a browser (smsrs-plan view writes it later)",
    )
    pl.add_argument("--json", action="store_true", help="print plan.json's content on stdout too")
    pl.set_defaults(run=_plan)


def _bench_command(command: Callable[..., _Parser]) -> None:
    """The ``bench`` subcommand's options (``command``: :func:`build_parser`'s factory)."""
    bench = command(
        "bench",
        help="compare the IK algorithms over many seeded runs",
        description="The paper's comparison: every algorithm on every case, "
        "--runs seeded runs each; writes runs.csv, tables.md, "
        "history_<case>.npz and plots into --out.",
    )
    bench.add_argument(
        "--cases",
        default="case1,case2,case3",
        help="comma-separated cases (default case1,case2,case3)",
    )
    bench.add_argument(
        "--algorithms",
        default="all",
        help="comma-separated methods (the names of ik --help: pso is LIW-PSO, "
        "cma is CMA-ES, ...) or groups: paper (SHCP and the 15 compared "
        "algorithms), gradient (ipopt and every <algorithm>+ipopt), all "
        "(default)",
    )
    bench.add_argument(
        "--runs",
        type=_count(bounds.MAX_RUNS),
        default=10,
        help=f"seeded runs per case and algorithm (default 10, at most {bounds.MAX_RUNS})",
    )
    bench.add_argument("--first-seed", type=_seed, default=0, help="seed of the first run")
    bench.add_argument(
        "--iterations",
        type=_count(bounds.MAX_ITERATIONS),
        default=1000,
        help=f"iterations per run (default 1000, as in the paper; at most {bounds.MAX_ITERATIONS})",
    )
    bench.add_argument(
        "--evaluations",
        type=_count(bounds.MAX_EVALUATIONS),
        default=None,
        help="instead: the same number of fitness evaluations for every run",
    )
    bench.add_argument(
        "--jobs",
        type=_count(bounds.MAX_JOBS),
        default=os.cpu_count() or 1,
        help="worker processes (default: the machine's CPU count)",
    )
    bench.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on a Dask distributed cluster: its scheduler's address "
        "(tcp://host:8786) or scheduler file; --jobs is then ignored "
        "(needs pip install 'smsrs-plan[cluster]')",
    )
    bench.add_argument("--out", default="out/bench", help="output folder (default out/bench)")
    bench.add_argument(
        "--no-plots", dest="plots", action="store_false", help="skip the PNG figures"
    )
    bench.set_defaults(run=_bench)


def _export_command(command: Callable[..., _Parser]) -> None:
    """The ``export`` subcommand's options (``command``: :func:`build_parser`'s factory)."""
    export = command(
        "export",
        help="write the chain in another tool's format (URDF)",
        description="Write the chain as a URDF robot description: one link per "
        "module, named as the module, whose frame is the module "
        "frame; revolute joints named qa1..qb12 as in plan.json.",
    )
    export.add_argument("format", choices=("urdf",), help="urdf (the only format so far)")
    export.add_argument(
        "--chain", default="smsrs9", help="chain file or bundled name (default smsrs9)"
    )
    export.add_argument("--out", help="file to write (default <chain name>.urdf; - for stdout)")
    export.set_defaults(run=_export)


def _simulate_command(command: Callable[..., _Parser]) -> None:
    """The ``simulate`` subcommand's options (``command``: :func:`build_parser`'s factory)."""
    simulate = command(
        "simulate",
        help="replay a plan in the MuJoCo physics engine and compare the base's motion",
        description="Replay the plan of a plan folder in MuJoCo (the exported URDF of the "
        "plan's chain, a free base, zero gravity, no contacts, the joints driven along "
        "trajectory.csv by joint torques alone) and compare the base's final attitude and "
        "position with plan.json, its attitude with trajectory.csv's; report the joints' "
        "tracking error, the momentum drift and the base's largest angle from its start "
        "attitude over every step of the replay. Exit 1 when they differ by more than "
        f"{sim.ATTITUDE_TOL_DEG:g} deg / {sim.POSITION_TOL_M * 1e3:g} mm, or when the base of a "
        f"hold plan leaves its band by more than {sim.EXCURSION_TOL_DEG:g} deg (needs pip "
        "install 'smsrs-plan[sim]').",
    )
    simulate.add_argument(
        "plan_dir", metavar="PLAN_DIR", help="a folder written by smsrs-plan plan"
    )
    simulate.add_argument("--json", action="store_true", help="print the report as JSON")
    simulate.set_defaults(run=_simulate)


def _view_command(command: Callable[..., _Parser]) -> None:
    """The ``view`` subcommand's options (``command``: :func:`build_parser`'s factory)."""
    view = command(
        "view",
        help="write plan.html for a plan folder and open it in the web browser",
        description="Write (or refresh) PLAN_DIR/plan.html from its plan.json and "
        "trajectory.csv: one self-contained page that works offline, the satellite in 3D "
        "on a time slider beside the joint angles and rates, the clearance and the base's "
        "attitude; then open it in the default web browser, when there is one.",
    )
    view.add_argument("plan_dir", metavar="PLAN_DIR", help="a folder written by smsrs-plan plan")
    view.add_argument(
        "--no-open", dest="open", action="store_false", help="write plan.html, do not open it"
    )
    view.set_defaults(run=_view)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    common = _common_options()
    parser = _Parser(
        prog="smsrs-plan",
        description="Inverse kinematics and reconfiguration planning for space modular "
        "self-reconfigurable satellites.",
        epilog=_exit_code_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"smsrs-plan {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    epilog = _exit_code_text()

    def command(name: str, *, help: str, description: str) -> _Parser:
        """A subcommand: the common options, the exit codes after its help."""
        return sub.add_parser(
            name,
            help=help,
            description=description,
            parents=[common],
            epilog=epilog,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )

    for add in (
        _ik_command,
        _plan_command,
        _bench_command,
        _export_command,
        _simulate_command,
        _view_command,
    ):
        add(command)
    return parser


def _configure_logging(args: argparse.Namespace, stream: TextIO | None) -> None:
    level = logging.ERROR if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    handler = logging.StreamHandler(stream if stream is not None else io.StringIO())
    handler.setFormatter(logging.Formatter("smsrs-plan: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False


@contextlib.contextmanager
def _logging_to(args: argparse.Namespace, stream: TextIO | None) -> Iterator[None]:
    """The ``smsrs_plan`` logger writes to ``stream`` while the command runs
    (:func:`_configure_logging`), and is as it was afterwards: a program that runs
    :func:`main` and then the API does not log to a stream that has since closed."""
    handlers, level, propagate = log.handlers[:], log.level, log.propagate
    _configure_logging(args, stream)
    try:
        yield
    finally:
        log.handlers[:] = handlers
        log.setLevel(level)
        log.propagate = propagate


def _one_line(text: object) -> str:
    return " ".join(printable(text).split())


# --- the standard streams -----------------------------------------------------------------------
# One owner for what reaches stdout and stderr while a command runs (_output_streams): a result
# is printed whole or the run fails with exit 4 (a closed pipe, a full disk, a closed stdout);
# nothing is printed after an interrupt; with --quiet only the program's own error lines reach
# stderr, whatever the libraries underneath write there.

STDOUT = "standard output"


class _Stdout(io.TextIOBase):
    """``sys.stdout`` while a command runs: each write goes out at once (flushed), none after an
    interrupt (:func:`interrupts.check`), and one that fails is an OutputError naming standard
    output. ``stream`` None: stdout was closed when the program started."""

    def __init__(self, stream: TextIO | None):
        self._stream = stream
        self.broken = False

    def writable(self) -> bool:
        return True

    @property
    def encoding(self) -> str:  # type: ignore[override]
        return getattr(self._stream, "encoding", None) or "utf-8"

    def isatty(self) -> bool:
        return bool(self._stream is not None and self._stream.isatty())

    def write(self, text: str) -> int:
        interrupts.check()
        if self._stream is None:
            raise OutputError(STDOUT, "is closed: nowhere to print the result")
        if self.broken:
            raise OutputError(STDOUT, "could not be written before")
        try:
            self._stream.write(text)
            self._stream.flush()
        except OSError as err:
            self.broken = True
            raise OutputError(STDOUT, f"cannot be written ({err.strerror or err})") from None
        return len(text)

    def flush(self) -> None:
        if self._stream is not None and not self.broken:
            try:
                self._stream.flush()
            except OSError as err:
                self.broken = True
                raise OutputError(STDOUT, f"cannot be written ({err.strerror or err})") from None


class _Stderr(io.TextIOBase):
    """``sys.stderr`` while a command runs, line by line: the program's own lines
    (``smsrs-plan: ...``) always pass; what libraries write (CasADi's C++ warnings reach
    Python's sys.stderr through PySys_WriteStderr) passes unless ``quiet``, and never after an
    interrupt (CasADi warns "KeyboardInterruptException" as IPOPT gives up: the one line of an
    interrupted run is ``smsrs-plan: interrupted``)."""

    def __init__(self, stream: TextIO | None, quiet: bool):
        self._stream = stream
        self._quiet = quiet
        self._line = ""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self._line += text
        *lines, self._line = self._line.split("\n")
        for line in lines:
            self._pass(line + "\n")
        return len(text)

    def _pass(self, line: str) -> None:
        own = line.startswith("smsrs-plan:")
        if self._stream is None or not (own or not (self._quiet or interrupts.pending())):
            return
        try:
            self._stream.write(line)
            self._stream.flush()
        except (OSError, ValueError):
            pass

    def flush(self) -> None:
        if self._line:
            self._pass(self._line)
            self._line = ""


def _fileno(stream: TextIO | None) -> int | None:
    try:
        return stream.fileno() if stream is not None else None
    except (OSError, ValueError, io.UnsupportedOperation):
        return None


@contextlib.contextmanager
def _output_streams(quiet: bool) -> Iterator[TextIO | None]:
    """Within the block: ``sys.stdout`` is a :class:`_Stdout` and ``sys.stderr`` a
    :class:`_Stderr`; with ``quiet``, descriptor 2 goes to /dev/null too (the C libraries'
    messages). Yields the stream for the program's own messages (None: stderr is closed). On
    the way out everything is as it was, and a stdout that failed is pointed at /dev/null so
    that the interpreter's last flush of it makes no noise ("Exception ignored ...")."""
    out, err = sys.stdout, sys.stderr
    stdout = _Stdout(out)
    saved_fd, own = None, err
    sys.stdout = stdout
    try:
        if quiet:
            if _fileno(err) == 2:
                err.flush()
                saved_fd = os.dup(2)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                os.close(devnull)
                own = open(  # noqa: SIM115 (closed on the way out)
                    saved_fd, "w", encoding="utf-8", errors="backslashreplace", closefd=False
                )
        sys.stderr = _Stderr(own, quiet)
        yield own
    finally:
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        sys.stdout, sys.stderr = out, err
        if saved_fd is not None:
            own.close()
            os.dup2(saved_fd, 2)
            os.close(saved_fd)
        out_fd = _fileno(out)
        if stdout.broken and out_fd is not None:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, out_fd)
            os.close(devnull)


def _say(stream: TextIO | None, text: str) -> None:
    """One line of the program's own on ``stream`` (stderr); nothing if it cannot be written."""
    if stream is None:
        return
    try:
        stream.write(text + "\n")
        stream.flush()
    except (OSError, ValueError):
        pass


# --- main -----------------------------------------------------------------------------------------


def _start_drawers_early(argv: list[str]) -> None:
    """``plan``: start the drawing processes before this process imports anything else (they
    import matplotlib while it plans; planning/output/drawers.py). Idempotent: ``_plan`` asks again."""
    if argv[:1] == ["plan"] and not {"-h", "--help"} & set(argv):
        from .planning.output.drawers import start_drawers

        start_drawers(animation="--no-animation" not in argv)


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv`` (default: the program's arguments); returns the exit code.

    One interrupt policy (:mod:`smsrs_plan.interrupts`): a SIGINT at any moment -- an import, an
    IPOPT stage, an OMPL callback, the drawing -- ends the command with exit 130 and nothing
    written, whatever exception it became on the way or even if a library swallowed it."""
    code = EXIT_INTERRUPTED
    try:
        with interrupts.handling():
            code = _main(argv)
    except KeyboardInterrupt:  # pending from the start-up's imports (interrupts.early)
        _say(sys.stderr, "smsrs-plan: interrupted")
    return code


_QUICK_EXIT = ("ik", "plan", "export")  # commands that leave no process pool behind


def run() -> None:
    """The ``smsrs-plan`` command (the console script through ``smsrs_plan.__main__``, ``python
    -m smsrs_plan``, ``python -m smsrs_plan.cli``): :func:`main`, then the exit. Its code is
    decided, so SIGINT is ignored from then on. After an interrupt, and after ``ik``, ``plan``
    and ``export``, the process ends without the interpreter's teardown (``os._exit``, every
    output written and the streams flushed): the teardown of casadi, OMPL and numpy is a
    noticeable part of a plan's whole time (why: docs/design.md §5b); after an interrupt the
    atexit hooks could wait on the very work interrupted (a pool's workers), and an interrupt
    that a library's own ``PyRun_*`` call swallowed (OMPL's bindings, during an import) would
    turn a normal exit into a death by SIGINT (CPython's ``_Py_UnhandledKeyboardInterrupt``)."""
    argv = sys.argv[1:]
    memory.one_blas_thread_unless_set()  # before numpy loads: see smsrs_plan/memory.py
    try:
        code = main(argv)
    finally:
        interrupts.ignore_from_now()
    if code == EXIT_INTERRUPTED or any(a in _QUICK_EXIT for a in argv[:1]):
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        logging.shutdown()
        os._exit(code)
    sys.exit(code)


def _main(argv: list[str] | None) -> int:
    try:
        _start_drawers_early(sys.argv[1:] if argv is None else list(argv))
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        interrupts.settle()
        _say(sys.stderr, "smsrs-plan: interrupted")
        return EXIT_INTERRUPTED
    with (
        _output_streams(args.quiet) as err_stream,
        _logging_to(args, err_stream),
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always")
        try:
            code = args.run(args)
            interrupts.check()  # swallowed on the way (by IPOPT, a callback): the run is void
        except (KeyboardInterrupt, Exception) as err:
            interrupts.settle()
            return _failure(err, args, caught, err_stream)
        interrupts.settle()
        _flush_warnings(caught, args, err_stream)
        return code


def _failure(
    err: BaseException, args: argparse.Namespace, caught: list, stream: TextIO | None
) -> int:
    """The exit code of a run that raised ``err``, and its one line on ``stream``."""
    if interrupts.pending() or isinstance(err, KeyboardInterrupt):
        _say(stream, "smsrs-plan: interrupted")
        return EXIT_INTERRUPTED
    _flush_warnings(caught, args, stream, failed=True)
    if isinstance(err, InputError):
        _say(stream, f"smsrs-plan: error: {_one_line(err)}")
        return EXIT_INPUT
    if isinstance(err, OutputError):
        _say(stream, f"smsrs-plan: cannot write output: {_one_line(err)}")
        return EXIT_OUTPUT
    # a bug, not the user's input (or memory ran out): say so in one line
    if args.verbose and stream is not None:
        traceback.print_exception(err, file=stream)
    hint = "" if args.verbose else " (run with --verbose for the traceback)"
    if memory.out_of_memory(err):
        said = _one_line(err) or "out of memory"
        if not isinstance(err, MemoryError):
            said = f"out of memory ({type(err).__name__}: {said})"
        _say(stream, f"smsrs-plan: internal error: MemoryError: {said}")
        return EXIT_INTERNAL
    _say(stream, f"smsrs-plan: internal error: {type(err).__name__}: {_one_line(err)}{hint}")
    return EXIT_INTERNAL


def _flush_warnings(
    caught: list, args: argparse.Namespace, stream: TextIO | None, *, failed: bool = False
) -> None:
    """Print the gathered warnings once each; after an error only with --verbose (the error is
    the one line a failed run prints)."""
    if args.quiet or (failed and not args.verbose):
        return
    seen = set()
    for w in caught:
        text = _one_line(w.message)
        if issubclass(w.category, UserWarning) and (args.verbose or text not in seen):
            seen.add(text)
            _say(stream, f"smsrs-plan: warning: {text}")


if __name__ == "__main__":
    run()
