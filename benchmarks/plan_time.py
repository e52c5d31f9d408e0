"""Where the time of `smsrs-plan plan` goes: the whole command as a new process, stage by stage.

    .venv/bin/python benchmarks/plan_time.py [--rounds 5] [--tree DIR] [--to case1]
        [--out docs/results/plan_time.txt]

Each round runs, in a shuffled order, `python -c "import casadi"` (the floor), `smsrs-plan plan
--from current --to case1 --base-attitude free` with every file and the same with
`--no-animation`, as new processes (this interpreter, cwd and PYTHONPATH set to the tree;
bytecode in one temporary folder filled by a warm-up round, so no measured run compiles). With
`--tree DIR` the same commands run against DIR too (a checkout before a change), interleaved.

The command runs through a small driver (`python -c ...`, then `smsrs_plan.cli.main`) that
wraps, as their modules are imported, `pipeline.plan` (its `timing_s`: IK with the nearest
solution, path, trajectory), `pipeline.free_floating_report`, `drawers.render_files`,
`outputs.write_plan`, and the drawing of each file (the figures' and the film's functions where
they are drawn in the command's process; where the drawer processes draw them, their own times,
from the debug lines the drawers' answers give). The table gives medians (s) of:

- start-up: from the process's launch to the call of `plan()` (the interpreter, the imports);
- IK, path, trajectory, free-floating (inside `plan()`), other: the rest of `plan()`;
- each file's drawing time (in parallel when drawers draw them), the making of plan.html where
  the tree writes it (in the command's process while the drawers draw), the pictures as the command
  waits for them (`render_files`, or from `start_rendering` to the pictures' arrival where
  trajectory.csv and plan.json are made meanwhile), the rest of writing the folder;
- exit: from `main()`'s return to the end of the process (the console script's way out:
  `cli.run` where the tree has it, else `sys.exit(main())`); the whole command and it minus
  the floor.

Wall times depend on the machine and its load (printed before and after); compare the columns.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

HERE = Path(__file__).resolve().parents[1]

DRIVER = r"""
import importlib.abc, json, logging, os, re, sys, time
marks = {"t0": time.time(), "draw": {}, "png": [], "ff": 0.0}

def timed(key, fn):
    def wrapper(*args, **kwargs):
        t = time.time()
        try:
            return fn(*args, **kwargs)
        finally:
            marks.setdefault(key, []).append((t, time.time()))
    return wrapper

def patch_pipeline(m):
    plan = m.plan
    def wrapped(*a, **k):
        marks["plan_enter"] = time.time()
        res = plan(*a, **k)
        marks["plan_exit"] = time.time()
        marks["timing_s"] = dict(res.timing_s)
        return res
    m.plan = wrapped
    ffr = m.free_floating_report
    def ff(*a, **k):
        t = time.perf_counter()
        try:
            return ffr(*a, **k)
        finally:
            marks["ff"] += time.perf_counter() - t
    m.free_floating_report = ff

def patch_render(m):
    m.render_files = timed("render", m.render_files)
    if hasattr(m, "start_rendering"):  # the pictures are started, then waited for
        start, files = m.start_rendering, m.Rendering.files
        def started(*a, **k):
            marks["render_start"] = time.time()
            return start(*a, **k)
        def waited(self):
            try:
                return files(self)
            finally:
                marks["render_end"] = time.time()
        m.start_rendering, m.Rendering.files = started, waited

def patch_outputs(m):
    m.write_plan = timed("write", m.write_plan)

def patch_figures(m):  # where the figures are drawn in this process
    for name in ("configuration_figure", "trajectory_figure", "png_bytes"):
        setattr(m, name, timed(name, getattr(m, name)))

def patch_animation(m):
    if hasattr(m, "animation_file"):
        m.animation_file = timed("animation_file", m.animation_file)

def patch_viewer(m):  # plan.html, made while the drawers draw (issue 26)
    m.plan_page = timed("viewer", m.plan_page)

PATCH = {
    "smsrs_plan.planning.output.viewer": patch_viewer,
    "smsrs_plan.planning.pipeline": patch_pipeline,
    "smsrs_plan.planning.output.render": patch_render,  # before the drawers had their module
    "smsrs_plan.planning.output.drawers": patch_render,
    "smsrs_plan.planning.output.scenes": patch_animation,
    "smsrs_plan.planning.output.files": patch_outputs,
    "smsrs_plan.planning.output.figures": patch_figures,
    "smsrs_plan.planning.output.film": patch_animation,
    # the flat planning/ of the trees before issue 23's rooms (e.g. 33d74ad)
    "smsrs_plan.planning.render": patch_render,
    "smsrs_plan.planning.outputs": patch_outputs,
    "smsrs_plan.planning.figures": patch_figures,
    "smsrs_plan.planning.animation": patch_animation,
}

class Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name not in PATCH:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        run = spec.loader.exec_module
        def exec_module(module, run=run, name=name):
            run(module)
            PATCH[name](module)
        spec.loader.exec_module = exec_module
        return spec

sys.meta_path.insert(0, Hook())

class Drawn(logging.Handler):  # the drawers' (or this process's) own drawing times
    def emit(self, record):
        m = re.match(r"drew (\S+) in ([0-9.]+) s", record.getMessage())
        if m:
            marks["draw"][m.group(1)] = float(m.group(2))

from smsrs_plan import cli
configure = cli._configure_logging
def configure_and_listen(*args):  # (args) before issue 20, (args, stream) after
    configure(*args)
    log = logging.getLogger("smsrs_plan")
    for h in log.handlers:
        h.setLevel(log.level)
    log.setLevel(logging.DEBUG)
    log.addHandler(Drawn(logging.DEBUG))
cli._configure_logging = configure_and_listen
main, out_json = cli.main, sys.argv[1]
def main_and_record(argv=None):
    code = main(argv)
    marks["main_exit"] = time.time()
    with open(out_json, "w") as f:
        json.dump(marks, f)
    return code
cli.main = main_and_record
args = sys.argv[2:]
if hasattr(cli, "run"):  # the console script's entry (and its exit), where the tree has one
    sys.argv = ["smsrs-plan", *args]
    cli.run()
sys.exit(cli.main(args))
"""

FLOOR = 'python -c "import casadi"'


def run(tree: Path, args: list[str], pycache: str, out_json: str | None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONPYCACHEPREFIX": pycache}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    t_launch = time.time()
    proc = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True)
    t_end = time.time()
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {args[-6:]} exited {proc.returncode}: {proc.stderr[-600:]!r}")
    out = {"whole": t_end - t_launch}
    if out_json is None:
        return out
    m = json.loads(Path(out_json).read_text())
    t = m["timing_s"]
    if "render_end" in m:  # from the start of the drawing to the pictures' arrival
        render = m["render_end"] - m["render_start"]
    else:
        render = m["render"][0][1] - m["render"][0][0]
    write = m["write"][0][1] - m["write"][0][0]
    out.update(
        {
            "start-up": m["plan_enter"] - t_launch,
            "IK (with the nearest solution)": t["ik"],
            "path": t["path"],
            "trajectory": t["trajectory"] - m["ff"],
            "free-floating": m["ff"],
            "other in plan()": (m["plan_exit"] - m["plan_enter"])
            - t["ik"]
            - t["path"]
            - t["trajectory"],
            "between plan() and the files": m["write"][0][0] - m["plan_exit"],
        }
    )
    out.update({f"draw {k}": v for k, v in _drawn(m).items()})
    if m.get("viewer"):  # made in the command's process while the drawers draw
        out["make plan.html (meanwhile)"] = m["viewer"][0][1] - m["viewer"][0][0]
    out.update(
        {
            "pictures (the command waits)": render,
            "the rest of write_plan (csv, json, folder)": write - render,
            "exit": t_end - m["main_exit"],
        }
    )
    return out


def _drawn(m: dict) -> dict[str, float]:
    """Each file's drawing time: the drawers' (or this process's) debug lines, else the wrapped
    figure and film functions of a tree that draws in the command's process."""
    if m["draw"]:
        return {name: m["draw"][name] for name in sorted(m["draw"])}
    span = {k: [b - a for a, b in m.get(k, [])] for k in m if isinstance(m.get(k), list)}
    out = {}
    if span.get("configuration_figure"):
        out["configuration.png"] = span["configuration_figure"][0] + span["png_bytes"][0]
        out["trajectory.png"] = span["trajectory_figure"][0] + span["png_bytes"][1]
    if span.get("animation_file"):
        out["animation.gif"] = span["animation_file"][0]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--tree", type=Path, default=None, help="a tree to compare (the before)")
    parser.add_argument("--from", dest="from_", default="current")
    parser.add_argument("--to", default="case1")
    parser.add_argument("--seed", type=int, default=0, help="seed of the shuffled order")
    parser.add_argument("--out", type=Path, default=None, help="also write the report here")
    args = parser.parse_args()
    trees = {"this tree": HERE} | ({"--tree": args.tree.resolve()} if args.tree else {})
    lines = [
        f"$ {' '.join([Path(sys.executable).name, *sys.argv])}",
        f"date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M UTC}",
        f"machine before: {describe_machine()}",
    ]
    if args.tree:
        lines.append(f"--tree: {args.tree}")
    print("\n".join(lines), flush=True)
    tmp = tempfile.mkdtemp(prefix="smsrs-plan-time-")
    pycache = os.path.join(tmp, "pycache")
    plan = ["plan", "--from", args.from_, "--to", args.to, "--base-attitude", "free", "-q"]
    commands = {
        FLOOR: lambda out, js: ["-c", "import casadi"],
        "plan (every file)": lambda out, js: ["-c", DRIVER, js, *plan, "--out", out],
        "plan --no-animation": lambda out, js: [
            "-c",
            DRIVER,
            js,
            *plan,
            "--out",
            out,
            "--no-animation",
        ],
    }
    jobs = [(t, c) for t in trees for c in commands]
    times: dict = {job: [] for job in jobs}
    rng = random.Random(args.seed)
    for r in range(args.rounds + 1):  # round 0 warms the bytecode and the compiled cache
        rng.shuffle(jobs)
        for k, (tree, command) in enumerate(jobs):
            js = None if command == FLOOR else os.path.join(tmp, f"{r}-{k}.json")
            out = os.path.join(tmp, f"out-{r}-{k}")
            sample = run(trees[tree], commands[command](out, js), pycache, js)
            if r:
                times[(tree, command)].append(sample)
    floor = {t: statistics.median(s["whole"] for s in times[(t, FLOOR)]) for t in trees}
    columns = [(t, c) for t in trees for c in commands if c != FLOOR]
    rows = list(dict.fromkeys(k for col in columns for s in times[col] for k in s))
    rows.remove("whole")
    header = "| stage (median s) | " + " | ".join(f"{t}: {c}" for t, c in columns) + " |"
    table = [header, "|---|" + "---|" * len(columns)]

    def cell(col, key):
        values = [s[key] for s in times[col] if key in s]
        return f"{statistics.median(values):.3f}" if values else "-"

    for key in rows:
        table.append(f"| {key} | " + " | ".join(cell(col, key) for col in columns) + " |")
    table.append(
        "| **whole command** | " + " | ".join(cell(col, "whole") for col in columns) + " |"
    )
    table.append(f"| {FLOOR} | " + " | ".join(f"{floor[t]:.3f}" for t, _ in columns) + " |")
    table.append(
        "| **whole − floor** | "
        + " | ".join(
            f"{statistics.median(s['whole'] for s in times[col]) - floor[col[0]]:.3f}"
            for col in columns
        )
        + " |"
    )
    report = [
        *lines,
        f"{args.rounds} rounds (and one warm-up), commands in a shuffled order per round; "
        f"`{' '.join(plan)}`",
        "",
        *table,
        "",
        f"machine after: {describe_machine()}",
    ]
    print("\n".join(report[len(lines) :]))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(report) + "\n")
        print(f"written: {args.out}")


if __name__ == "__main__":
    main()
