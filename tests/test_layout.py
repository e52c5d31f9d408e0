"""The architecture's rules, checked on the source: one symbolic chain, one catalogue of methods,
no private imports across modules, no path outside the repository; the import graph (no cycle,
one way, an output that loads no solver); short functions; verbose output through logging."""

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "smsrs_plan"


def _sources():
    return sorted(PACKAGE.rglob("*.py"))


def test_one_construction_of_the_joint_symbol():
    hits = [
        (p.relative_to(ROOT).as_posix(), n)
        for p in _sources()
        for n, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(r"\b[SM]X\.sym\(\s*[\"']q[\"']", line)
    ]
    assert [h[0] for h in hits] == ["smsrs_plan/model/kinematics.py"], hits


def test_one_catalogue_of_methods():
    """Only the registry lists the methods: no other source names both ends of the catalogue."""
    listing = [
        p.name
        for p in _sources()
        if all(f'"{name}"' in p.read_text() for name in ("spso", "psogwo", "hpsoboa"))
    ]
    assert listing == ["registry.py"]


def test_no_module_imports_another_modules_private_names():
    pattern = re.compile(r"^\s*from\s+[\w.]+\s+import\s+\(?([^)\n]*)", re.M)
    for p in _sources():
        for names in pattern.findall(p.read_text()):
            for name in (n.strip().split(" as ")[0] for n in names.split(",")):
                assert not name.startswith("_") or name == "__version__", (p, name)


def test_nothing_refers_outside_the_repository():
    files = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    # built from pieces: the pattern's own text must not match it (this file is tracked too)
    outside = re.compile("|".join([r"\.\./shared", "/" + "work/", r"DESIGN\.md"]))
    offenders = [
        f
        for f in files
        if (ROOT / f).is_file()
        and not f.endswith((".png", ".npz"))
        and outside.search((ROOT / f).read_text(errors="ignore"))
    ]
    assert offenders == []


# ---- the import graph ---------------------------------------------------------------------------


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


_MODULES = {_module_name(p): p for p in _sources()}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """The ids of every node under an ``if TYPE_CHECKING:`` (imports for type hints only)."""
    nodes: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            nodes.update(id(n) for n in ast.walk(node))
    return nodes


def _at_import_time(tree: ast.AST) -> set[int]:
    """The ids of the nodes that run when the module is imported: all but function bodies."""
    nodes: set[int] = set()
    todo = list(ast.iter_child_nodes(tree))
    while todo:
        node = todo.pop()
        nodes.add(id(node))
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            todo.extend(ast.iter_child_nodes(node))
    return nodes


def _imports(name: str, *, import_time: bool = False) -> tuple[set[str], set[str]]:
    """(smsrs_plan modules, other top-level packages) that module ``name`` imports, type hints
    aside; ``import_time``: only the imports that run when it is imported."""
    path = _MODULES[name]
    tree = ast.parse(path.read_text())
    skip = _type_checking_nodes(tree)
    keep = _at_import_time(tree) if import_time else None
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    ours, others = set(), set()
    for node in ast.walk(tree):
        if id(node) in skip or (keep is not None and id(node) not in keep):
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            # "from . import figures" imports the module figures; "from .x import f" module x
            subs = [f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in _MODULES]
            targets = subs or [module]
        else:
            continue
        for target in targets:
            if target.split(".")[0] != "smsrs_plan":
                others.add(target.split(".")[0])
                continue
            while target not in _MODULES:
                target = target.rsplit(".", 1)[0]
            if target != name:
                ours.add(target)
    return ours, others


def test_no_import_cycle_among_the_modules():
    """Imports inside functions count too: a cycle there is one concept split across two."""
    graph = {name: _imports(name)[0] for name in _MODULES}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles = []

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for other in sorted(graph[name]):
            if state.get(other) == 1:
                cycles.append(path[path.index(other) :] + [other])
            elif other not in state:
                visit(other, path + [other])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert cycles == []


# the one-way flow: a module imports only from its own layer or a lower one
_LAYERS = {"model": 0, "search": 1, "export": 1, "ik": 2, "planning": 3, "bench": 3, "sim": 3}
_TOP = {"cli": 4, "__main__": 4}  # the command line; the package's helper modules are layer 0
# inside planning: the orchestration's shared pieces, the motion check, paths and timing (which
# use it), the attitude (which uses their results), the pipeline; output reads a PlanResult only
_ROOMS = {"result": 0, "options": 0, "motion_check": 1, "endpoints": 1, "paths": 2, "timing": 2}
_ROOMS |= {"attitude": 3, "pipeline": 4, "output": 5}


def _layer(name: str) -> tuple[int, int, str]:
    parts = name.split(".")[1:]
    if not parts:
        return (0, 0, "")
    if parts[0] in _TOP:
        return (_TOP[parts[0]], 0, "")
    layer = _LAYERS.get(parts[0], 0)
    if parts[0] != "planning" or len(parts) == 1:
        return (layer, 0, "")
    return (layer, _ROOMS[parts[1]], parts[1])


def test_imports_flow_one_way():
    """model -> search -> ik -> planning -> cli, and inside planning from the motion check to the
    pipeline: no module imports one of a later layer, nor (in planning) of another room of its
    own rank."""
    wrong = []
    for name in _MODULES:
        here = _layer(name)
        for other in _imports(name)[0]:
            there = _layer(other)
            later = there[:2] > here[:2]
            beside = there[:2] == here[:2] and there[2] != here[2]
            if later or beside:
                wrong.append(f"{name} -> {other}")
    assert wrong == []


def test_output_reads_a_finished_plan_only():
    """planning.output imports, of planning, only the PlanResult (and itself)."""
    outside = {
        other
        for name in _MODULES
        if name.startswith("smsrs_plan.planning.output")
        for other in _imports(name)[0]
        if other.startswith("smsrs_plan.planning")
        and not other.startswith("smsrs_plan.planning.output")
    }
    assert outside <= {"smsrs_plan.planning", "smsrs_plan.planning.result"}, outside


SOLVERS = {"casadi", "ruckig", "ompl", "scipy", "mujoco", "cma"}


def _loaded_at_import(name: str) -> tuple[set[str], set[str]]:
    """Every smsrs_plan module and other package importing ``name`` loads (its import-time
    imports, theirs, and the packages above each module)."""
    todo, ours, others = [name], set(), set()
    while todo:
        module = todo.pop()
        if module in ours:
            continue
        ours.add(module)
        parts = module.split(".")
        todo += [".".join(parts[:k]) for k in range(1, len(parts))]  # its packages run first
        found, external = _imports(module, import_time=True)
        todo += sorted(found)
        others |= external
    return ours, others


def test_output_imports_no_solver_module():
    output = [name for name in _MODULES if name.startswith("smsrs_plan.planning.output")]
    assert len(output) >= 7  # the package, files, report, scenes, drawers, figures, film
    for name in output:
        ours, others = _loaded_at_import(name)
        assert not others & SOLVERS, (name, others & SOLVERS)
        assert "smsrs_plan.model.kinematics" not in ours, name


def test_importing_output_loads_no_casadi():
    """What the static test above says, in a real interpreter."""
    modules = ["smsrs_plan.planning.output"] + [
        f"smsrs_plan.planning.output.{m}"
        for m in ("files", "report", "scenes", "drawers", "figures", "film")
    ]
    code = "import sys\n" + "".join(f"import {m}\n" for m in modules)
    code += f"print(sorted(m for m in {sorted(SOLVERS)!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


# ---- short functions ----------------------------------------------------------------------------

MAX_FUNCTION_LINES = 80  # from the def line to the last line, docstring included


def _function_lengths():
    for path in _sources():
        tree = ast.parse(path.read_text())
        todo = [(node, "") for node in ast.iter_child_nodes(tree)]
        while todo:
            node, prefix = todo.pop()
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = prefix + node.name
                if not isinstance(node, ast.ClassDef):
                    where = f"{path.relative_to(ROOT).as_posix()}:{name}"
                    yield where, node.end_lineno - node.lineno + 1
                todo += [(n, name + ".") for n in ast.iter_child_nodes(node)]


def test_no_function_is_longer_than_80_lines():
    over = {name: n for name, n in _function_lengths() if n > MAX_FUNCTION_LINES}
    assert over == {}


def test_verbose_output_goes_through_logging():
    """No print outside the command line's own output (cli.py prints results; the rest logs)."""
    allowed = {"smsrs_plan/cli.py"}
    printing = {
        p.relative_to(ROOT).as_posix()
        for p in _sources()
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print"
    }
    assert printing <= allowed, printing - allowed
