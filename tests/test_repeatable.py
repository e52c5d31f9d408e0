"""Same seed, same plan, bit for bit (issue 25 item 5; design.md §7): three plans in one fresh
process, and another process, with a cold and then a warm compile cache.

The first plan of a process used to differ from the next by 2.7e-9 rad: the keep path's SQP
imported scipy inside its one-BLAS-thread limit, so scipy's OpenBLAS, loaded there, kept two
threads in the first plan and had one from the second on (smsrs_plan/blas.py). A fresh process
is needed to see it: this test process has long imported scipy.
"""

import json
import os
import subprocess
import sys

import numpy as np

SCRIPT = """
import hashlib, json, sys, warnings
warnings.simplefilter("ignore")
import numpy as np
from smsrs_plan import plan

def digest(res):
    parts = [res.q_goal_rad, res.waypoints_rad, res.trajectory.q_rad,
             res.free_floating.R_final, res.free_floating.p_final_m]
    return hashlib.sha256(b"".join(np.ascontiguousarray(p, float).tobytes() for p in parts)).hexdigest()

runs = [plan("current", "case1", seed=0) for _ in range(int(sys.argv[1]))]
print(json.dumps({"digests": [digest(r) for r in runs],
                  "q_rad": [r.trajectory.q_rad.tolist() for r in runs]}))
"""


def _plans(n, cache, env_base):
    env = dict(env_base, SMSRS_PLAN_CACHE=str(cache))
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(n)], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(out.stdout.splitlines()[-1])


def test_plans_repeat_bit_for_bit_in_a_process_and_across_processes(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    cold = _plans(3, tmp_path / "cache", env)  # an empty compile cache: what compiles, compiles
    warm = _plans(2, tmp_path / "cache", env)  # the same cache, now filled
    for runs in (cold, warm):  # the first plan of a process is the next ones' (was 2.7e-9 rad
        first, *others = runs["q_rad"]  # off with keep, 8.9e-6 rad with hold and a warm cache)
        for other in others:
            assert np.abs(np.array(first) - np.array(other)).max() == 0.0
    assert len(set(cold["digests"] + warm["digests"])) == 1
