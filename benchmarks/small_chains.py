"""keep on two- and three-module chains (issue 25 item 2): smooth_attitude_path from the zero
configuration to a few goals on same_results' small chains, with the looped restarts of a
failed attempt (planning/attitude/smooth.py). Prints per goal: success, planning time, the time
surrogate (a multiple of the straight motion's time at top speed) and the message.

    .venv/bin/python benchmarks/small_chains.py
"""

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402
from same_results import small_chain  # noqa: E402

from smsrs_plan import load_chain  # noqa: E402
from smsrs_plan.planning.attitude.smooth import smooth_attitude_path  # noqa: E402

GOALS_RAD = {
    2: ["0.3,0,0", "0,0.3,0", "0,0,0.3", "0.3,0.3,0", "0.5,-0.4,0.3", "1,0,0"],
    3: ["0.3,0,0,0,0,0", "0,0,0,0.3,0,0", "0.52,-0.35,0.17,0,0.44,0", "0.3,0.3,0.3,0.3,0.3,0.3",
        "1,0,0,0,0,0"],
}  # fmt: skip


def main() -> None:
    print(describe_machine(), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for modules, goals in GOALS_RAD.items():
            chain = load_chain(small_chain(Path(tmp), modules))
            for text in goals:
                q1 = np.array([float(v) for v in text.split(",")])
                t = time.perf_counter()
                r = smooth_attitude_path(
                    chain, np.zeros(chain.n_joints), q1, attitude_change=np.eye(3)
                )
                print(
                    f"{modules} modules, goal [{text}] rad: {'planned' if r.success else 'refused'}"
                    f" in {time.perf_counter() - t:.1f} s, T {r.duration_factor:.1f}: {r.message}",
                    flush=True,
                )
    print(describe_machine(), flush=True)


if __name__ == "__main__":
    main()
