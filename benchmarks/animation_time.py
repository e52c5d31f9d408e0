"""How long the plan's animation takes to write, beside the plan and its other files.

For `current -> case1` (or --to), each round, interleaved in one process: `plan()` itself (IK,
nearest solution, motion check, ruckig), the two PNG figures, trajectory.csv + plan.json, and
the film (animation.gif, or animation.mp4 when ffmpeg is present). Then what a user waits for:
the `smsrs-plan plan` command in a new process, with and without `--no-animation`, alternated.
Prints the medians of --rounds rounds, the time per frame and the ratios.

    .venv/bin/python benchmarks/animation_time.py [--to case1] [--rounds 3]

Wall times depend on the machine and its load (printed first); the ratios less so.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import describe_machine  # noqa: E402

from smsrs_plan import plan  # noqa: E402
from smsrs_plan.planning.output.figures import configuration_figure, png_bytes, trajectory_figure  # noqa: E402
from smsrs_plan.planning.output.files import plan_document, trajectory_csv  # noqa: E402
from smsrs_plan.planning.output.film import film  # noqa: E402
from smsrs_plan.planning.output.scenes import (  # noqa: E402
    configuration_scene,
    film_scene,
    trajectory_scene,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="from_", default="current")
    parser.add_argument("--to", default="case1")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # the paper's printed rotations are projected onto SO(3)
    print(describe_machine())
    plan(args.from_, args.to)  # compile and cache once: not part of any round
    times = {"plan": [], "figures": [], "csv+json": [], "animation": []}
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        res = plan(args.from_, args.to)
        t1 = time.perf_counter()
        png_bytes(configuration_figure(configuration_scene(res)))
        png_bytes(trajectory_figure(trajectory_scene(res)))
        t2 = time.perf_counter()
        trajectory_csv(res), json.dumps(plan_document(res))
        t3 = time.perf_counter()
        scene = film_scene(res)
        name, data = film(scene)
        t4 = time.perf_counter()
        for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            times[key].append(dt)
    med = {k: statistics.median(v) for k, v in times.items()}
    frames = len(scene.t_s)
    print(
        f"{args.from_} -> {args.to}: trajectory {res.trajectory.duration_s:.2f} s, "
        f"{res.trajectory.t_s.size} samples; {name} {frames} frames, {len(data) / 1e6:.2f} MB"
    )
    print(f"median of {args.rounds} rounds (s):")
    for key, value in med.items():
        print(f"  {key:<10} {value:7.2f}")
    print(
        f"  animation per frame: {med['animation'] / frames * 1e3:.0f} ms; animation / plan = "
        f"{med['animation'] / med['plan']:.2f}; animation / (plan + figures + files) = "
        f"{med['animation'] / (med['plan'] + med['figures'] + med['csv+json']):.2f}"
    )
    cli = {"with animation": [], "--no-animation": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for key, extra in (("with animation", []), ("--no-animation", ["--no-animation"])):
                t0 = time.perf_counter()
                subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "smsrs_plan.cli",
                        "plan",
                        "--from",
                        args.from_,
                        "--to",
                        args.to,
                        "--out",
                        f"{tmp}/{r}-{len(extra)}",
                        "--quiet",
                        *extra,
                    ],
                    check=True,
                    capture_output=True,
                )
                cli[key].append(time.perf_counter() - t0)
    with_, without = (statistics.median(v) for v in cli.values())
    print(
        f"smsrs-plan plan --from {args.from_} --to {args.to} (new process, median of "
        f"{args.rounds}): {with_:.2f} s with the animation, {without:.2f} s with --no-animation "
        f"(x{with_ / without:.2f})"
    )


if __name__ == "__main__":
    main()
