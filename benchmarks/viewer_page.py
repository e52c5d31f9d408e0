"""plan.html (issue 26): the page's size and writing time, and its screenshot in headless Chromium.

    .venv/bin/python benchmarks/viewer_page.py [--rounds 5] [--out docs/results/viewer_page.txt]
        [--screenshot docs/results/viewer_current_to_case1.png]

Three plans, each made once in this process: current -> case1 (the default options: the base's
attitude held within its band), the first colliding pair of ``benchmarks/detours.colliding_pairs``
(seed 0, a detour) and a pair of random states on the 25-module chain of ``benchmarks/scale.py``
(seed 0, every module pair at least 50 mm apart), these two with ``base_attitude="free"`` as
those benchmarks plan them (the attitude modes' smooth path has a time limit, which a loaded
machine can reach). Per plan: the samples, the page's size (bytes), and the median over
``--rounds`` of the time to make it (``viewer.plan_page``: the page's data from the PlanResult,
then the HTML); the time the plan command waits for it is less, since the drawers draw the
pictures meanwhile (benchmarks/plan_time.py measures the whole command).

The screenshot: current -> case1's page loaded from a file:// URL in Debian's headless
Chromium with the network refused (:func:`chromium`, the browser test's set-up), the cursor
moved to the middle of the motion.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

HERE = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # no request leaves the page: every host name resolves to nothing, any proxy use fails
    "--proxy-server=127.0.0.1:9",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    # WebGL on the CPU (SwiftShader): --disable-gpu leaves no other WebGL in a headless run
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
)
READY_S = 180  # the longest a page may take to be drawn (SwiftShader on a loaded 2-core machine)


def chromium(user_data_dir: str | Path, *, width: int = 1500, height: int = 800):
    """A selenium driver of Debian's headless Chromium with a fresh ``user_data_dir``, the
    network refused (flags, and the DevTools protocol's offline emulation) and the console and
    network logs kept (``get_log("browser")``, ``get_log("performance")``)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}"):
        options.add_argument(flag)
    options.add_argument(f"--window-size={width},{height}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_script_timeout(READY_S)
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd(
        "Network.emulateNetworkConditions",
        {"offline": True, "latency": 0, "downloadThroughput": 0, "uploadThroughput": 0},
    )
    return driver


def open_page(driver, page: Path) -> int:
    """Load ``page`` (file://) and wait until it is drawn; returns the module meshes in its
    WebGL scene."""
    driver.get(page.resolve().as_uri())
    return driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "window.smsrsPlan.ready.then(() => done(window.smsrsPlan.moduleMeshCount()),"
        " (err) => done('error: ' + err));"
    )


def move_slider(driver, k: int) -> int:
    """Move the page's time slider to sample ``k`` as a user's drag does (an input event) and
    wait until the scene shows it; returns the sample drawn."""
    return driver.execute_async_script(
        "const k = arguments[0], done = arguments[arguments.length - 1];"
        "const s = document.getElementById('slider'); s.value = String(k);"
        "s.dispatchEvent(new Event('input'));"
        "const wait = () => window.smsrsPlan.sample() === k ? done(k) : setTimeout(wait, 20);"
        "wait();",
        k,
    )


def _plans():
    import warnings

    import numpy as np
    from detours import colliding_pairs
    from scale import MIN_GAP_M, symmetric_chain

    from smsrs_plan import load_chain, plan
    from smsrs_plan.model.files import bundled_dir
    from smsrs_plan.model.kinematics import pair_clearances_m

    warnings.simplefilter("ignore")  # case1's SO(3) projection
    chain9 = load_chain("smsrs9")
    q0, q1, _ = colliding_pairs(chain9, 1, 0, MIN_GAP_M)[0]
    out = {"current -> case1": plan("current", "case1")}
    out["detour pair (detours.colliding_pairs, seed 0)"] = plan(
        q0, q1, chain=chain9, base_attitude="free"
    )
    tmp = Path(tempfile.mkdtemp(prefix="smsrs-viewer-"))
    path = tmp / "smsrs25.json"
    path.write_text(json.dumps(symmetric_chain(12, bundled_dir())))
    chain25 = load_chain(path)
    rng = np.random.default_rng([0, 25])
    states = []
    while len(states) < 2:
        q = chain25.q_min_rad + (chain25.q_max_rad - chain25.q_min_rad) * rng.random(
            chain25.n_joints
        )
        if pair_clearances_m(chain25, q).min() >= MIN_GAP_M:
            states.append(q)
    out["25 modules (scale.symmetric_chain, random states, seed 0)"] = plan(
        states[0], states[1], chain=chain25, base_attitude="free"
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--screenshot", type=Path, default=None)
    args = parser.parse_args()
    from smsrs_plan.planning.output import viewer

    lines = [
        f"$ {' '.join([Path(sys.executable).name, *sys.argv])}",
        f"date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M UTC}",
        f"machine before: {describe_machine()}",
        "",
        "| plan | modules | duration (s) | samples | plan.html (MB) | making it (median s) |",
        "|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    plans = _plans()
    pages = {}
    for name, res in plans.items():
        times = []
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            pages[name] = viewer.plan_page(res)
            times.append(time.perf_counter() - t0)
        row = (
            f"| {name} | {len(res.chain.modules)} | {res.trajectory.duration_s:.2f} | "
            f"{res.trajectory.t_s.size} | {len(pages[name]) / 1e6:.2f} | "
            f"{statistics.median(times):.3f} |"
        )
        lines.append(row)
        print(row, flush=True)
    if args.screenshot:
        with tempfile.TemporaryDirectory() as tmp:
            page = Path(tmp) / "plan.html"
            page.write_bytes(pages["current -> case1"])
            driver = chromium(Path(tmp) / "profile")
            try:
                meshes = open_page(driver, page)
                n = len(plans["current -> case1"].trajectory.t_s)
                move_slider(driver, n // 2)
                args.screenshot.parent.mkdir(parents=True, exist_ok=True)
                driver.save_screenshot(str(args.screenshot))
            finally:
                driver.quit()
        lines.append(f"\nscreenshot: {args.screenshot} (module meshes drawn: {meshes})")
    lines.append(f"machine after: {describe_machine()}")
    print("\n".join(lines[-2:]))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(lines) + "\n")
        print(f"written: {args.out}")


if __name__ == "__main__":
    main()
