"""Clearance margins (issue 25 item 1): an end that keeps the margin by a hair is certified, a true
contact at the margin is reported, and plans at margins of 5-50 mm plan and keep them.

Commit 8c124d2 (one bisection certifier) stopped refining at intervals of 1e-6 of a segment; an
IK goal keeps the margin by 1 µm, and approached at the rate of case3's last pair (13 m per unit
of the segment) it needs intervals of 8e-8, so case3 at 20 and 50 mm did not plan (exit 3, "a
grazing contact the bisection cannot settle") in any attitude mode. The full matrix (case1..3 x
margins 5-50 mm x free/keep/target, detour pairs, tight pairs) is `benchmarks/margins.py`
(docs/results/margins.txt); here the rows that failed and one per mode, a few tens of seconds.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan.model.kinematics import pair_clearances_m
from smsrs_plan.planning.motion_check import (
    batch_clearance,
    certify_segment,
    check_path,
    check_segment,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from margins import plan_row, tight_pairs  # noqa: E402


def _end_approach(chain, seed=25):
    """A seeded segment whose moving pairs' smallest clearance (5-50 mm) is at its end, approached
    at a rate well below the Lipschitz bound: (q0, q1, the end's closest pair, its clearance, the
    width an end 1 µm above the margin needs)."""
    clear = batch_clearance(chain)
    rng = np.random.default_rng(seed)
    lo, hi = chain.q_min_rad, chain.q_max_rad
    s = np.linspace(0, 1, 257)
    while True:
        q0, q1 = (lo + (hi - lo) * rng.random(lo.size) for _ in range(2))
        C = clear(q0 + s[:, None] * (q1 - q0))
        least = C.min(axis=1)
        if not 0.006 <= least.min() <= 0.05 or least.argmin() != s.size - 1:
            continue
        p = int(C[-1].argmin())
        beta = float(clear.lipschitz_m[p] @ np.abs(q1 - q0))
        rate = float(C[-2, p] - C[-1, p]) / (s[1] - s[0])
        if beta - rate > 2:
            return q0, q1, p, float(C[-1, p]), 1e-6 / (beta - rate)


def test_an_end_a_micrometre_above_the_margin_is_certified(chain):
    q0, q1, p, c_end, width = _end_approach(chain)
    assert width < 1e-6  # the intervals the former 1e-6 floor refused
    margin = c_end - 1e-6
    res = check_segment(chain, q0, q1, clearance_margin_m=margin)
    assert res.success, res.message
    assert margin <= res.clearance_lower_bound_m <= c_end
    assert certify_segment(batch_clearance(chain), q0, q1, clearance_m=margin)
    back = check_path(chain, np.vstack([q1, q0]), clearance_margin_m=margin)  # a start as close
    assert back.success and back.clearance_lower_bound_m >= margin


def _interior_minimum(chain, seed=26):
    """A seeded segment whose moving pairs' smallest clearance (5-50 mm) lies inside it: (q0, q1,
    that clearance, found to 1e-12 of the segment by scipy's bounded Brent)."""
    from scipy.optimize import minimize_scalar

    clear = batch_clearance(chain)
    rng = np.random.default_rng(seed)
    lo, hi = chain.q_min_rad, chain.q_max_rad
    s = np.linspace(0, 1, 257)
    while True:
        q0, q1 = (lo + (hi - lo) * rng.random(lo.size) for _ in range(2))
        least = clear(q0 + s[:, None] * (q1 - q0)).min(axis=1)
        k = int(least.argmin())
        if 0.006 <= least[k] <= 0.05 and 0 < k < s.size - 1:
            break
    found = minimize_scalar(
        lambda x: float(clear(q0 + x * (q1 - q0)).min()),
        bounds=(s[k - 1], s[k + 1]),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return q0, q1, float(found.fun)


def test_an_interior_minimum_at_the_margin(chain):
    """The margin 10 µm below the segment's smallest clearance: certified, the bound between the
    two; 1 µm above it: a checked point comes within the margin, not certified, not a
    collision."""
    q0, q1, c_min = _interior_minimum(chain)
    clear_of_it = check_segment(chain, q0, q1, clearance_margin_m=c_min - 1e-5)
    assert clear_of_it.success, clear_of_it.message
    assert c_min - 1e-5 <= clear_of_it.clearance_lower_bound_m <= c_min
    inside = check_segment(chain, q0, q1, clearance_margin_m=c_min + 1e-6)
    assert not inside.success and not inside.collision and "closer than" in inside.message


def test_an_end_within_the_resolution_of_the_margin_is_a_contact(chain):
    """The end 1e-12 above the margin: the bisection stops at intervals over which no clearance
    changes by more than 1e-9 m and names the contact (no certified bound)."""
    q0, q1, _, c_end, _ = _end_approach(chain)
    res = check_segment(chain, q0, q1, clearance_margin_m=c_end - 1e-12)
    assert not res.success and not res.collision
    assert "comes within 1e-09 m of the margin" in res.message, res.message
    assert np.isneginf(res.clearance_lower_bound_m)


@pytest.mark.parametrize(
    "case, margin_m, mode",
    [
        ("case3", 0.02, "free"),  # exit 3 from 8c124d2 on, in every mode
        ("case3", 0.05, "free"),
        ("case3", 0.02, "keep"),
        ("case3", 0.05, "target"),
        ("case1", 0.05, "keep"),
        ("case2", 0.02, "free"),
        ("case3", 0.02, "hold"),  # the default mode
        ("case1", 0.05, "hold"),
    ],
)
def test_paper_cases_plan_at_the_margin(case, margin_m, mode):
    row = plan_row("current", case, margin_m, mode)
    assert row["exit"] in (0, 1), row["message"]  # 1: case2's goal is a best compromise
    assert row["ok"] and row["bound_m"] >= margin_m, row
    assert row["samples_m"] >= margin_m


def test_a_detour_between_states_a_micrometre_above_the_margin(chain):
    """The tight pairs of benchmarks/margins.py: the detour's first or last edge starts at an
    end 1 µm above the margin (tight2 did not plan before)."""
    q0, q1, margin_m = tight_pairs(3)[2]
    assert min(pair_clearances_m(chain, q).min() for q in (q0, q1)) >= margin_m
    row = plan_row(q0, q1, margin_m, "free")
    assert row["exit"] == 0 and row["route"] == "detour", row["message"]
    assert row["bound_m"] >= margin_m and row["samples_m"] >= margin_m
