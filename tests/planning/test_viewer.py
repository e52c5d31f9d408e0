"""plan.html (issue 26): what the page holds, `smsrs-plan view`, and the page in a real browser.

The browser tests load the page in Debian's headless Chromium (selenium and chromedriver, the
network refused; benchmarks/viewer_page.py's set-up) and skip, saying why, where Chromium,
chromedriver or selenium is missing (.ci/run installs them as root).
"""

import base64
import io
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import cli
from smsrs_plan.model.kinematics import module_poses
from smsrs_plan.model.rotations import quaternion_to_matrix
from smsrs_plan.planning.output import viewer

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import viewer_page  # noqa: E402 - the browser's set-up, shared with the benchmark
from small_chain import WHEELS, small_chain_text, write_pair  # noqa: E402 - tests/

PAGE_LIMIT_BYTES = 5_000_000  # issue 26: a 10 s plan's page at most 5 MB


def page_data(path: Path) -> dict:
    """The data a plan.html holds, its packed arrays unpacked (float32 -> float)."""
    text = path.read_text(encoding="utf-8")
    found = re.search(r'<script type="application/json" id="smsrs-plan-data">(.*?)</script>', text)
    assert found is not None
    data = json.loads(found.group(1))
    for key, value in data.items():
        if isinstance(value, dict) and "f32" in value:
            flat = np.frombuffer(base64.b64decode(value["f32"]), dtype="<f4").astype(float)
            data[key] = flat.reshape(value["shape"])
    return data


def csv_rows(path: Path, chain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """trajectory.csv's t_s, joint angles (rad) and base quaternions (w, x, y, z)."""
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    q_deg = table[:, 1 : 1 + 4 * chain.n_joints].reshape(len(table), chain.n_joints, 4)[:, :, 0]
    return table[:, 0], np.radians(q_deg), table[:, -4:]


def relative_centres(chain, q_rad, quaternion_wxyz) -> np.ndarray:
    """Module centres minus the base module's, in Σ_I, from one row of trajectory.csv."""
    return (quaternion_to_matrix(quaternion_wxyz) @ module_poses(chain, q_rad)[:, :3, 3].T).T


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer") / "case1"
    argv = ["plan", "--from", "current", "--to", "case1", "--out", str(out), "--no-animation"]
    assert cli.main([*argv, "--iterations", "150", "-q"]) == 0
    return out


def test_plan_writes_plan_html_and_lists_it(folder):
    files = json.loads((folder / "plan.json").read_text())["files"]
    assert "plan.html" in files and files[-1] == "plan.json"
    assert (folder / "plan.html").is_file()


def test_no_viewer_skips_the_page(tmp_path):
    out = tmp_path / "no-page"
    argv = ["plan", "--from", "current", "--to", "case3", "--out", str(out), "-q"]
    assert cli.main([*argv, "--iterations", "150", "--no-animation", "--no-viewer"]) == 0
    assert "plan.html" not in {p.name for p in out.iterdir()}
    assert "plan.html" not in json.loads((out / "plan.json").read_text())["files"]


def test_page_is_small_and_self_contained(folder):
    page = folder / "plan.html"
    assert page.stat().st_size <= PAGE_LIMIT_BYTES
    text = page.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]*\bsrc=|<link\b|<img\b|<iframe\b", text)  # nothing fetched
    assert text.count("<script") == 3  # plotly.js, the data, the page's script
    assets = Path(viewer.__file__).with_name("viewer_page")
    plotly = (assets / viewer.PLOTLY_FILE).read_text(encoding="utf-8")
    assert "</script" not in plotly.lower()  # so page_html inlines it as it is
    assert plotly in text and "MIT" in (assets / "LICENSE-plotly.js").read_text()


def test_page_positions_are_the_csv_samples(folder, chain):
    data = page_data(folder / "plan.html")
    t_s, Q, quaternions = csv_rows(folder / "trajectory.csv", chain)
    rows = np.asarray(data["sample_index"])
    assert rows[0] == 0 and rows[-1] == len(t_s) - 1
    np.testing.assert_allclose(data["t_s"], t_s[rows], atol=1e-9)
    base = chain.module_index("base")
    P = data["positions_m"]
    assert P.shape == (len(rows), len(chain.modules), 3)
    for k, row in enumerate(rows):
        want = relative_centres(chain, Q[row], quaternions[row])
        np.testing.assert_allclose(P[k] - P[k, base], want, atol=2e-6)  # float32 on metres


def test_view_writes_the_same_page_from_the_folder(folder, tmp_path, capsys):
    made = page_data(folder / "plan.html")
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("plan.json", "trajectory.csv"):
        (copy / name).write_bytes((folder / name).read_bytes())
    assert cli.main(["view", str(copy), "--no-open"]) == 0
    assert capsys.readouterr().out.strip() == str(copy / "plan.html")
    again = page_data(copy / "plan.html")
    assert set(again) == set(made)
    for key, value in made.items():
        if isinstance(value, np.ndarray):  # the base's position integrated again: 1e-6 m
            np.testing.assert_allclose(again[key], value, atol=2e-6, err_msg=key)
        elif key != "clearance":
            assert again[key] == value, key
    assert again["clearance"]["pair"] == made["clearance"]["pair"]
    np.testing.assert_allclose(again["clearance"]["moving_m"], made["clearance"]["moving_m"])


@pytest.mark.parametrize("browser_there", [True, False])
def test_view_opens_the_page_in_the_browser(folder, monkeypatch, capsys, browser_there):
    import webbrowser

    opened = []
    monkeypatch.setattr(webbrowser, "open", lambda uri: opened.append(uri) or browser_there)
    assert cli.main(["view", str(folder)]) == 0
    assert opened == [(folder / "plan.html").resolve().as_uri()]
    warned = "no web browser found: open file://" in capsys.readouterr().err
    assert warned is not browser_there


def test_view_refuses_what_is_not_a_plan(tmp_path, run_cli):
    res = run_cli("view", tmp_path, "--no-open")
    assert res.returncode == 2 and res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "plan.json" in lines[0] and "not a plan folder" in lines[0]


def test_view_cannot_write_the_page(folder, tmp_path, run_cli):
    copy = tmp_path / "blocked"
    copy.mkdir()
    for name in ("plan.json", "trajectory.csv"):
        (copy / name).write_bytes((folder / name).read_bytes())
    (copy / "plan.html").mkdir()  # a folder where the page goes
    res = run_cli("view", copy, "--no-open")
    assert res.returncode == 4, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "plan.html" in res.stderr
    assert [p.name for p in (copy / "plan.html").iterdir()] == []


def test_page_text_cannot_end_its_script(folder):
    data = page_data(folder / "plan.html")
    data["texts"]["title"] = "a </script><b>name</b> & more"
    for key, value in data.items():
        if isinstance(value, np.ndarray):
            data[key] = viewer._packed(value)
    page = folder.parent / "odd.html"
    page.write_bytes(viewer.page_html(data))
    assert page_data(page)["texts"]["title"] == "a </script><b>name</b> & more"
    assert "<title>a &lt;/script&gt;&lt;b&gt;name&lt;/b&gt; &amp; more</title>" in page.read_text()


def test_optional_band_and_wheels_go_into_the_data(folder):
    data = viewer.page_data(
        **_page_inputs(folder),
        attitude_band_deg=2.5,
        wheels=viewer._wheels(*_wheel_source(n=len(page_data(folder / "plan.html")["t_s"]))),
    )
    assert data["attitude"]["band_deg"] == 2.5
    w = data["wheels"]
    assert np.shape(w["momentum_N_m_s"]) == (len(data["t_s"]), 3)
    assert w["momentum_capacity_N_m_s"] == 12.0 and w["torque_capacity_N_m"] == 0.5


def _wheel_source(n: int) -> tuple:
    t = np.linspace(0, 1, n)[:, None]
    return (
        np.sin(np.pi * t) * np.array([8.0, -3.0, 1.0]),
        np.cos(np.pi * t) * np.array([0.4, -0.2, 0.1]),
        {"momentum_max_N_m_s": 12.0, "torque_max_N_m": 0.5},
    )


@pytest.fixture(scope="module")
def hold_folders(tmp_path_factory):
    """The small uneven chain (tests/planning/small_chain.py) planned with --base-attitude hold
    and a 0.5 deg band, without and with reaction wheels (0.5 N m s, 0.05 N m per axis), and
    with keep."""
    where = tmp_path_factory.mktemp("hold-viewer")
    out = {}
    for name, text, mode in (("band", small_chain_text(), "hold"),
                             ("wheels", small_chain_text(WHEELS), "hold"),
                             ("keep", small_chain_text(), "keep")):  # fmt: skip
        _, start, goal = write_pair(where, text, name)
        out[name] = where / f"{name}-plan"
        argv = ["plan", "--from", str(start), "--to", str(goal), "--base-attitude", mode]
        argv += ["--attitude-band-deg", "0.5", "--out", str(out[name]), "--no-animation", "-q"]
        assert cli.main(argv) == 0
    return out


def _view_again(folder: Path, tmp_path: Path) -> dict:
    """The page `smsrs-plan view` writes from the folder's plan.json and trajectory.csv."""
    copy = tmp_path / folder.name
    copy.mkdir()
    for name in ("plan.json", "trajectory.csv"):
        (copy / name).write_bytes((folder / name).read_bytes())
    assert cli.main(["view", str(copy), "--no-open"]) == 0
    return page_data(copy / "plan.html")


def test_a_hold_plans_page_carries_its_band(hold_folders, folder, tmp_path):
    hold = json.loads((hold_folders["band"] / "plan.json").read_text())["free_floating"]["hold"]
    assert hold["band_deg"] == pytest.approx(0.5)
    for data in (page_data(hold_folders["band"] / "plan.html"),
                 _view_again(hold_folders["band"], tmp_path)):  # fmt: skip
        assert data["attitude"]["band_deg"] == pytest.approx(0.5)
        assert data["wheels"] is None
        assert 0.1 < max(data["attitude"]["excursion_deg"]) <= 0.5  # the base turns, within it
    keep = page_data(hold_folders["keep"] / "plan.html")
    assert keep["attitude"]["band_deg"] is None and keep["wheels"] is None  # keep: no band
    assert page_data(folder / "plan.html")["attitude"]["band_deg"] == pytest.approx(1.0)  # default


def test_a_wheels_plans_page_carries_the_wheel_curves(hold_folders, folder, tmp_path):
    doc = json.loads((hold_folders["wheels"] / "plan.json").read_text())
    hold = doc["free_floating"]["hold"]
    assert hold["held_by"] == "reaction wheels"
    for data in (page_data(hold_folders["wheels"] / "plan.html"),
                 _view_again(hold_folders["wheels"], tmp_path)):  # fmt: skip
        w, idx = data["wheels"], data["sample_index"]
        assert w["momentum_capacity_N_m_s"] == 0.5 and w["torque_capacity_N_m"] == [0.05] * 3
        for key, planned in (("momentum_N_m_s", "wheel_momentum_N_m_s"),
                             ("torque_N_m", "wheel_torque_N_m")):  # fmt: skip
            want = np.asarray(hold[planned])[idx]
            assert np.abs(want).max() > 1e-3  # the wheels do work
            np.testing.assert_allclose(w[key], want, atol=1e-6, err_msg=key)
        assert max(data["attitude"]["excursion_deg"]) < 1e-6  # they hold the base
    assert page_data(folder / "plan.html")["wheels"] is None


def _page_inputs(folder: Path) -> dict:
    """page_data's inputs rebuilt from a plan folder as `smsrs-plan view` reads it."""
    from smsrs_plan.planning.attitude.physics import base_poses
    from smsrs_plan.sim.mujoco import read_plan_folder

    f = read_plan_folder(folder)
    R = quaternion_to_matrix(f.base_quaternion_wxyz)
    p = base_poses(f.chain, f.q_rad, qd_rad_s=f.qd_rad_s, t_s=f.t_s, R0=f.R_start).p_m
    doc = f.document
    return {
        "chain": f.chain,
        "t_s": f.t_s,
        "q_rad": f.q_rad,
        "qd_rad_s": f.qd_rad_s,
        "R_base": R,
        "p_base_m": p,
        "targets": {},
        "position_only": False,
        "texts": {"title": "wheels", "base_attitude": "hold", "certified": True},
        "clearance_margin_m": doc["clearance_margin_m"],
        "clearance_lower_bound_m": doc["clearance_lower_bound_m"],
    }


# --- in a real browser ----------------------------------------------------------------------


def _browser_missing() -> str | None:
    missing = [p for p in (viewer_page.CHROMIUM, viewer_page.CHROMEDRIVER) if not Path(p).exists()]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium (the test extra)")
    if missing:
        return (
            f"no {', '.join(missing)}: apt-get install -y chromium chromium-driver "
            "(.ci/run does as root) and pip install -e '.[test]'"
        )
    return None


needs_browser = pytest.mark.skipif(_browser_missing() is not None, reason=str(_browser_missing()))


@pytest.fixture(scope="module")
def browser(folder, tmp_path_factory):
    driver = viewer_page.chromium(tmp_path_factory.mktemp("chromium-profile"))
    try:
        meshes = viewer_page.open_page(driver, folder / "plan.html")
        yield driver, meshes
    finally:
        driver.quit()


@needs_browser
def test_browser_draws_the_satellite(browser, chain):
    from PIL import Image

    driver, meshes = browser
    assert meshes == len(chain.modules)
    shot = Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB")
    w, h = shot.size
    scene = np.asarray(shot.crop((0, h // 8, w // 2, h * 7 // 8)))  # the 3D view's part
    colours = np.unique(scene.reshape(-1, 3), axis=0)
    assert len(colours) > 100, "the 3D view is blank"
    orange = np.array([255, 127, 14])  # side b's cubes, shaded: hue and saturation kept
    ratio = scene.astype(float) / np.maximum(scene.max(axis=2, keepdims=True), 1)
    cubes = np.all(np.abs(ratio - orange / 255) < 0.12, axis=2) & (scene.max(axis=2) > 60)
    assert cubes.sum() > 500, "no side-b cube drawn"


@needs_browser
def test_browser_slider_moves_the_satellite_to_the_csv_sample(browser, folder, chain):
    driver, _ = browser
    data = page_data(folder / "plan.html")
    t_s, Q, quaternions = csv_rows(folder / "trajectory.csv", chain)
    base = chain.module_index("base")
    n = len(data["t_s"])
    for k in (n // 3, n - 1, 2 * n // 3, 0):
        assert viewer_page.move_slider(driver, k) == k
        drawn = np.array(driver.execute_script("return window.smsrsPlan.moduleCentres()"))
        row = data["sample_index"][k]
        want = relative_centres(chain, Q[row], quaternions[row])
        np.testing.assert_allclose(drawn - drawn[base], want, atol=2e-6)
        np.testing.assert_allclose(drawn[base], data["positions_m"][k, base], atol=1e-9)
        shown = driver.find_element("id", "time").text
        assert shown.startswith(f"t = {t_s[row]:.2f} s"), shown


@needs_browser
def test_browser_click_on_a_curve_moves_the_cursor(browser, folder):
    from selenium.webdriver.common.action_chains import ActionChains

    driver, _ = browser
    data = page_data(folder / "plan.html")
    k = len(data["t_s"]) // 2
    # where the attitude panel's curve passes at sample k, from the chart's own axes (pixels)
    x, y = driver.execute_script(
        "const gd = document.getElementById('charts'), k = arguments[0];"
        "const n = window.smsrsPlan.panels().indexOf('base attitude (deg)') + 1;"
        "const xa = gd._fullLayout.xaxis, ya = gd._fullLayout['yaxis' + (n > 1 ? n : '')];"
        "const D = window.smsrsPlan.data;"
        "return [xa._offset + xa.l2p(D.t_s[k]), ya._offset + ya.l2p(D.attitude.excursion_deg[k])];",
        k,
    )
    chart = driver.find_element("id", "charts")
    size = chart.size
    ActionChains(driver).move_to_element_with_offset(
        chart, int(x - size["width"] / 2), int(y - size["height"] / 2)
    ).pause(0.5).click().perform()
    driver.execute_async_script(
        "const done = arguments[arguments.length - 1], t0 = Date.now();"
        "const wait = () => (window.smsrsPlan.sample() !== 0 || Date.now() - t0 > 20000)"
        " ? done() : setTimeout(wait, 50); wait();"
    )
    assert abs(driver.execute_script("return window.smsrsPlan.sample()") - k) <= 1


@needs_browser
def test_browser_logs_no_error_and_requests_nothing(browser):
    driver, _ = browser
    assert driver.execute_script("return window.smsrsPlan.errors") == []
    severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == []
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        params = message["params"]
        # the page's own requests (not the browser's new-tab page, chrome://...)
        if message["method"] == "Network.requestWillBeSent" and params.get(
            "documentURL", ""
        ).startswith("file:"):
            urls.append(params["request"]["url"])
    assert any(u.endswith("/plan.html") for u in urls), urls
    assert all(u.split(":", 1)[0] in ("file", "data", "blob") for u in urls), urls


@needs_browser
def test_browser_shows_the_band_and_the_wheels_when_the_plan_has_them(browser, folder):
    driver, _ = browser
    n = len(page_data(folder / "plan.html")["t_s"])
    data = viewer.page_data(
        **_page_inputs(folder), attitude_band_deg=2.5, wheels=viewer._wheels(*_wheel_source(n))
    )
    page = folder.parent / "wheels.html"
    page.write_bytes(viewer.page_html(data))
    try:
        assert viewer_page.open_page(driver, page) == 9
        panels = driver.execute_script("return window.smsrsPlan.panels()")
        assert panels[-2:] == ["wheel momentum (N m s)", "wheel torque (N m)"]
        names = driver.execute_script(
            "return document.getElementById('charts').data.map((t) => t.name)"
        )
        assert {"attitude band", "momentum x", "momentum capacity", "torque z"} <= set(names)
        assert driver.execute_script("return window.smsrsPlan.errors") == []
    finally:
        viewer_page.open_page(driver, folder / "plan.html")  # as the other tests expect
