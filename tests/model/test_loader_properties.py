"""Property-based tests (hypothesis) of the loaders and the command line's argument handling.

The property, for any mutation of a bundled case, state or chain file (a field replaced by a
hostile value, a key removed or added, written as JSON): either the file loads and the solver's
pieces can use it (finite fitness, clearances, Lipschitz bounds, a ruckig segment), or loading
raises the project's InputError whose message is one line naming the file. For any argument
list: either argparse accepts it and every bounded value lies within its stated bound, or it
exits 2 with one line (0 for --help / --version).

``make test`` runs a small number of examples (derandomized: the same ones every run); set
SMSRS_PLAN_EXAMPLES for more.
"""

import contextlib
import io
import itertools
import json
import math
import os
import tempfile
import tomllib
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smsrs_plan import cli
from smsrs_plan.model import bounds
from smsrs_plan.model.files import InputError, bundled_dir

EXAMPLES = int(os.environ.get("SMSRS_PLAN_EXAMPLES", "25"))
SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
WORK = Path(tempfile.mkdtemp(prefix="smsrs-props-"))
_names = itertools.count()

HOSTILE = st.one_of(
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-20, max_value=20),
    st.sampled_from([0, -1, 1e-300, 1e300, 1e155, 10**309, 1e-9, 5e-324, True, "", "a4", "base"]),
    st.text(max_size=12),
    st.booleans(),
    st.none(),
    st.lists(st.floats(min_value=-5, max_value=5), max_size=5),
    st.recursive(st.integers(-3, 3), lambda inner: st.lists(inner, max_size=3), max_leaves=20),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


def _bundled(name):
    return tomllib.loads((bundled_dir() / f"{name}.toml").read_text())


def _paths(node, prefix=()):
    """Every path to a value inside a document (dict keys, list indices)."""
    yield prefix
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for key, value in items:
        yield from _paths(value, prefix + (key,))


@st.composite
def mutated(draw, name):
    doc = _bundled(name)
    if name == "case1":
        doc["chain"] = "smsrs9"
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
        if action == "delete" and isinstance(parent, dict):
            del parent[path[-1]]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(HOSTILE)
        else:
            parent[path[-1]] = draw(HOSTILE)
    return doc


def _write(doc) -> Path:
    path = WORK / f"m{next(_names)}.json"
    path.write_text(json.dumps(doc))  # NaN / Infinity too: the JSON reader accepts them
    return path


def _one_line_error(err: InputError, path: Path) -> None:
    text = str(err)
    assert "\n" not in text and path.name in text, text


@SETTINGS
@given(mutated("case1"))
def test_a_mutated_case_loads_and_evaluates_or_is_an_input_error(doc):
    from smsrs_plan.model.cases import load_case
    from smsrs_plan.model.fitness import build_fitness

    path = _write(doc)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            case = load_case(path)
    except InputError as err:
        _one_line_error(err, path)
        return
    fit = build_fitness(case, compiled=False)
    q = np.random.default_rng(0).uniform(fit.lower_rad, fit.upper_rad)
    assert math.isfinite(fit(q)) and math.isfinite(fit(np.zeros(fit.n_joints)))


@SETTINGS
@given(mutated("current"))
def test_a_mutated_state_loads_within_limits_or_is_an_input_error(doc):
    from smsrs_plan.model.cases import load_state
    from smsrs_plan.model.chain import load_chain
    from smsrs_plan.model.kinematics import pair_clearances_m

    chain = load_chain()
    path = _write(doc)
    try:
        q = load_state(path, chain)
    except InputError as err:
        _one_line_error(err, path)
        return
    assert q.shape == (chain.n_joints,) and np.all(chain.within_limits(q))
    assert np.all(np.isfinite(pair_clearances_m(chain, q)))


@settings(SETTINGS, max_examples=max(EXAMPLES // 2, 5))
@given(mutated("smsrs9"))
def test_a_mutated_chain_loads_and_plans_a_segment_or_is_an_input_error(doc):
    from smsrs_plan.model.chain import load_chain
    from smsrs_plan.model.kinematics import lipschitz_matrix, pair_clearances_m
    from smsrs_plan.planning.timing.trajectory import plan_trajectory

    path = _write(doc)
    try:
        chain = load_chain(path)
    except InputError as err:
        _one_line_error(err, path)
        return
    assert chain.n_joints <= bounds.MAX_JOINTS and len(chain.modules) <= bounds.MAX_MODULES
    mid = (chain.q_min_rad + chain.q_max_rad) / 2
    assert np.all(np.isfinite(pair_clearances_m(chain, mid)))
    assert np.all(np.isfinite(lipschitz_matrix(chain)))
    traj = plan_trajectory(np.vstack([chain.q_min_rad, mid]), chain, dt_s=1.0)
    assert np.isfinite(traj.duration_s) and traj.t_s.size <= bounds.MAX_SAMPLES


# --- the command line's arguments --------------------------------------------------------------

TOKENS = st.one_of(
    st.sampled_from(
        [
            "--dt",
            "--iterations",
            "--runs",
            "--seed",
            "--evaluations",
            "--jobs",
            "--time-budget",
            "--reached-tol",
            "--method",
            "--out",
            "--from",
            "--to",
            "--chain",
            "--first-seed",
            "--json",
            "-q",
            "-v",
            "--ik-select",
            "case1",
            "current",
            "fast",
            "1e-5",
            "1e-9",
            "0",
            "-1",
            "nan",
            "inf",
            "1e300",
            "1000000000000",
            str(10**400),
            "0.001",
            "60",
            "100000",
            "\n",
            "é\x00",
        ]
    ),
    st.text(max_size=10),
    st.integers(-(10**20), 10**20).map(str),
    st.floats().map(str),
)


def _parse(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            return cli.build_parser().parse_args(argv), 0, ""
        except SystemExit as exit_:
            return None, exit_.code, err.getvalue()


@SETTINGS
@given(st.sampled_from(["ik", "plan", "bench"]), st.lists(TOKENS, max_size=8))
def test_any_argument_list_parses_within_bounds_or_exits_2_with_one_line(command, tokens):
    args, code, err = _parse([command, *tokens])
    if args is None:
        assert code in (0, 2)
        if code == 2:
            assert len(err.strip().splitlines()) == 1, err
        return
    if command == "plan":
        assert bounds.DT_MIN_S <= args.dt <= bounds.DT_MAX_S
    if command == "bench":
        assert 1 <= args.runs <= bounds.MAX_RUNS and 1 <= args.jobs <= bounds.MAX_JOBS
    assert args.iterations is None or 1 <= args.iterations <= bounds.MAX_ITERATIONS  # None: default
    assert 0 <= getattr(args, "seed", getattr(args, "first_seed", 0)) <= bounds.SEED_MAX


def test_the_mutations_reach_both_outcomes():
    """The property tests are not vacuous: with these strategies some mutated files load and
    some are refused (a fixed sample of 40 chain-free state mutations)."""
    from smsrs_plan.model.cases import load_state
    from smsrs_plan.model.chain import load_chain

    chain = load_chain()
    outcomes = set()
    for k in range(40):
        doc = _fixed_state_mutation(k)
        try:
            load_state(_write(doc), chain)
            outcomes.add("loads")
        except InputError:
            outcomes.add("refused")
    assert outcomes == {"loads", "refused"}


def _fixed_state_mutation(k):
    doc = _bundled("current")
    values = [0.5, float("nan"), 10**400, 1e300, "x", -89.0, None, [1.0], 90.0, 91.0]
    if values[k % len(values)] is None:
        del doc["q_deg"]
    else:
        doc["q_deg"][k % 24] = values[k % len(values)]
    return doc


# --- issue 20: plan.json readers and chains with mass properties --------------------------------

PLAN_JSON = Path(__file__).resolve().parents[1] / "data" / "plan_current_to_case1.json"
NAMES = st.one_of(
    st.sampled_from(["../../x", "/abs", "..", ".", "a/b", "x\ny", "é" * 300, "n" * 5000, ""]),
    st.text(max_size=40),
    HOSTILE,
)


@st.composite
def mutated_plan(draw):
    doc = json.loads(PLAN_JSON.read_text())
    if draw(st.booleans()):
        doc[draw(st.sampled_from(["goal", "start"]))]["name"] = draw(NAMES)
    for _ in range(draw(st.integers(0, 2))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = draw(HOSTILE)
    return doc


@SETTINGS
@given(mutated_plan())
def test_a_mutated_plan_json_gives_its_end_name_and_base_pose_or_an_input_error(doc):
    """The plan.json readers a start from an earlier plan goes through (model/cases.py): the
    name (bounded, and never a path once it names a folder) and where the plan left the base."""
    from smsrs_plan.model.cases import base_pose_from_plan, plan_end_name
    from smsrs_plan.writing import name_as_file_part

    path = WORK / f"p{next(_names)}" / "plan.json"
    path.parent.mkdir()
    path.write_text(json.dumps(doc))
    try:
        name = plan_end_name(path, doc)
        T = base_pose_from_plan(path, doc)
    except InputError as err:
        _one_line_error(err, path)
        return
    assert isinstance(name, str) and 0 < len(name) <= bounds.NAME_MAX_CHARS["endpoint"]
    part = name_as_file_part(name)
    assert "/" not in part and not part.startswith(".") and len(part.encode()) <= 100
    if T is not None:
        R = T[:3, :3]
        assert np.all(np.isfinite(T)) and np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) > 0 and np.linalg.norm(T[:3, 3]) <= bounds.POSITION_MAX_M


MASSES = st.one_of(
    st.sampled_from([1e308, 1e300, 1e103, 1e9, 2e5, 1e5, 20.0, 1e-3, 1e-9, 1e-300, 5e-324, 0.0]),
    st.floats(min_value=1e-12, max_value=1e12),
    HOSTILE,
)


@st.composite
def chain_with_mass_properties(draw):
    doc = _bundled("smsrs9")
    modules = doc["modules"]
    for i in draw(st.lists(st.integers(0, len(modules) - 1), min_size=1, max_size=4)):
        field = draw(  # half of them bodies around the bounds, half hostile values
            st.sampled_from(["mass_kg", "inertia33", "inertia3", "com_offset_m"] + ["gyration"] * 4)
        )
        v = draw(MASSES)
        if field == "gyration":  # a body of mass m and radius of gyration k, around the bounds
            m = draw(st.sampled_from([1e-3, 20.0, 1e5]))
            k = 10.0 ** draw(st.floats(min_value=-7, max_value=2.5))
            modules[i]["mass_kg"], modules[i]["inertia_kg_m2"] = m, [m * k * k] * 3
        elif field == "inertia33":
            modules[i]["inertia_kg_m2"] = [[v, 0, 0], [0, v, 0], [0, 0, v]]
        elif field == "inertia3":
            modules[i]["inertia_kg_m2"] = [v, v, draw(MASSES)]
        elif field == "com_offset_m":
            modules[i]["com_offset_m"] = [0.0, 0.0, v]
        else:
            modules[i]["mass_kg"] = v
    return doc


@settings(SETTINGS, max_examples=max(EXAMPLES // 2, 5))
@given(chain_with_mass_properties())
def test_a_chain_with_mass_properties_loads_with_a_right_momentum_map_or_is_an_input_error(doc):
    """What the loader accepts, the physics computes right: the base's angular-velocity map
    within 1e-9 of the 60-digit reference (tests/model/momentum_reference.py) on the straight
    chain and at a random configuration."""
    from momentum_reference import omega_map

    from smsrs_plan.model.chain import load_chain
    from smsrs_plan.model.dynamics import dynamics

    path = _write(doc)
    try:
        chain = load_chain(path)
    except InputError as err:
        _one_line_error(err, path)
        return
    omega = dynamics(chain).omega_function
    rng = np.random.default_rng(0)
    for q in (np.zeros(chain.n_joints), rng.uniform(chain.q_min_rad, chain.q_max_rad)):
        A, ref = np.array(omega(q)), omega_map(chain, q)
        assert np.all(np.isfinite(A))
        assert np.linalg.norm(A - ref) <= 1e-9 * np.linalg.norm(ref)
