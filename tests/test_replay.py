"""The HTML replay (``vs_formation_env/replay.py``): its records, its decimation, its bad inputs, and
the page itself in a real headless Chromium (Debian's ``chromium`` and ``chromium-driver``, driven by
Selenium): no console error, nothing loaded, the robots drawn where the record has them, and the
slider and the policy picker changing what is drawn. The browser test saves a screenshot (the docs'
``docs/replay.png`` when ``VFE_REPLAY_SCREENSHOT`` names it)."""

import base64
import json
import os
import pathlib
import shutil

import numpy as np
import pytest

from baselines import evaluate
from vs_formation_env import get_scenario, replay
from vs_formation_env.io import atomic_path

ROOT = pathlib.Path(__file__).resolve().parents[1]


# ---- a hand-made record ------------------------------------------------------------------------
class _Sim:
    """What :func:`replay.write_records` reads of a FormationSim: its scenarios and obstacle counts."""

    def __init__(self, sc, counts):
        self.scenarios = [sc]
        self.obstacle_table = (None, np.asarray(counts))


def _hand_record(folder, steps=4, duration=None):
    """A run of ``steps`` steps of 0.01 s on paper_set2 (3 robots, 3 obstacles in a table of 4 rows):
    robot 2 trapped at steps 1-2, robot 0 in collision at the last step; returns its arrays. With a
    ``duration``, the results (which say so) are given to the writer, which cuts the run there."""
    sc = get_scenario("paper_set2")
    rng = np.random.default_rng(7)
    T, N = steps, 3
    traj = {
        "envs": np.array([0]),
        "t": np.arange(T, dtype=float).reshape(T, 1) * 0.01,
        "pose": rng.uniform(-2, 2, (T, 1, N, 3)),
        "desired_pose": rng.uniform(-2, 2, (T, 1, N, 3)),
        "centre": rng.uniform(-2, 2, (T, 1, 3)),
        "obstacles": np.zeros((T, 1, 4, 4)),
        "f_obj": rng.uniform(0, 1, (T, 1)),
        "gamma": rng.uniform(0, 1, (T, 1)),
        "tracking": rng.uniform(0, 1, (T, 1, N)),
        "s": np.linspace(0, 0.03, T).reshape(T, 1),
        "sdot": np.ones((T, 1)),
        "collided": np.zeros((T, 1, N), dtype=bool),
        "trapped": np.zeros((T, 1, N), dtype=bool),
        "failed": np.zeros((T, 1, N), dtype=bool),
        "formation_error": np.zeros((T, 1, N, 3)),  # recorded, not written: the replay does not use it
    }
    traj["obstacles"][:, 0, :3] = [(o.x, o.y, o.r, o.R) for o in sc.obstacles]
    traj["trapped"][1:3, 0, 2] = True
    traj["collided"][T - 1, 0, 0] = True
    key = (sc.name, "c1", sc.path_law, 0.01, 0.0)
    run = dict(scenario=sc.name, policy="c1", law=sc.path_law, dt=0.01, perturb=0.0, seed=5, n_robots=3)
    run["metrics"] = {"duration": duration or 0.01 * (T - 1), "f_obj_integral": 0.5, "completed": False}
    replay.write_records({key: (traj, _Sim(sc, [3]), [5])}, str(folder), None if duration is None else [run])
    results = {"version": evaluate.SCHEMA_VERSION, "config": {}, "runs": [run], "comparisons": []}
    (folder / "results.json").write_text(json.dumps(results))
    return traj


def _page_data(html: str) -> dict:
    text = html.split('<script type="application/json" id="replay-data">', 1)[1].split("</script>", 1)[0]
    return json.loads(text)


def test_the_results_schema_is_one_the_replay_reads():
    """The package cannot import baselines: its list of schemas must hold the harness's own."""
    assert evaluate.SCHEMA_VERSION in replay.RESULTS_VERSIONS


def test_spells_are_where_a_flag_turns_on_and_off():
    flags = np.zeros((6, 2), dtype=bool)
    flags[1:3, 0] = True  # on at 1, off at 3
    flags[3, 1] = True  # on at 3, off at 4
    flags[4:, 0] = True  # on at 4 to the end
    assert replay.spells(flags) == [(0, 1, 3), (1, 3, 4), (0, 4, None)]


def test_the_frame_period_and_the_shown_steps():
    assert replay.frame_period([(35.0, 0.01, 3), (34.0, 0.01, 3)]) == replay.FRAME_PERIOD  # 0.05 s
    assert replay.frame_period([(1000.0, 0.01, 1)]) == 1000.0 / replay.MAX_FRAMES  # 0.5 s: 2000 frames
    # 300 runs of 100 s with 3 robots: 90,000 item-seconds over 60,000 item-frames: a frame every 1.5 s
    assert replay.frame_period([(100.0, 0.01, 3)] * 300) == pytest.approx(1.5)
    assert replay.frame_steps(101, 0.01, 0.05).tolist() == list(range(0, 101, 5))
    assert replay.frame_steps(103, 0.01, 0.05).tolist() == [*range(0, 101, 5), 102]  # and the last
    assert replay.frame_steps(3, 0.02, 0.01).tolist() == [0, 1, 2]  # never below one step


def test_records_round_trip_and_the_page_data(tmp_path):
    traj = _hand_record(tmp_path)
    entries, arrays = replay.read_records(str(tmp_path))
    assert [e["seed"] for e in entries] == [5] and entries[0]["steps"] == 4
    a = arrays[entries[0]["key"]]
    assert a["obstacles"].shape == (4, 3, 4)  # the table's padding row is not written
    np.testing.assert_array_equal(a["pose"], traj["pose"][:, 0])
    assert a["trapped"].dtype == bool and a["path"].shape == (replay.PATH_POINTS, 2)
    out = tmp_path / "page.html"
    assert replay.main([str(tmp_path), "--out", str(out)]) == 0
    data = _page_data(out.read_text())
    (run,) = data["runs"]
    assert run["steps"] == [0, 3]  # every 5th step of 0.01 s (0.05 s), and the last
    np.testing.assert_allclose(np.reshape(run["pose"], (2, 3, 3)), traj["pose"][[0, 3], 0], atol=0.5e-4)
    # events on every step (not only the frames): robot 2 trapped from step 1 to step 3, where it was
    x, y = np.round(traj["pose"][1, 0, 2, :2], 4)
    assert run["events"]["trapped"] == [{"robot": 2, "t": 0.01, "t_end": 0.03, "x": x, "y": y}]
    assert [(e["robot"], e["t"], e["t_end"]) for e in run["events"]["collided"]] == [(0, 0.03, None)]
    assert run["metrics"] == {"duration": 0.03, "f_obj_integral": 0.5, "completed": False}
    assert run["obstacles"] == [[o.x, o.y, o.r, o.R] for o in get_scenario("paper_set2").obstacles]
    assert run["moving"] == []  # nothing moves


def test_records_end_with_the_episode(tmp_path):
    """A batch runs on until its last env ends: a run's record stops at its own end (0.02 s: 3 steps)."""
    traj = _hand_record(tmp_path, steps=6, duration=0.02)
    (entry,), arrays = replay.read_records(str(tmp_path))
    assert entry["steps"] == 3
    np.testing.assert_array_equal(arrays["r0"]["t"], [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(arrays["r0"]["pose"], traj["pose"][:3, 0])


def _one_line_error(capsys, argv, *needles):
    code = replay.main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


def test_bad_folders_get_one_line_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "page.html"
    _one_line_error(capsys, [str(tmp_path / "missing"), "--out", str(out)], "does not exist")
    bare = tmp_path / "bare"
    bare.mkdir()
    _one_line_error(capsys, [str(bare), "--out", str(out)], "holds no results.json")
    (bare / "results.json").write_text(json.dumps({"version": evaluate.SCHEMA_VERSION, "runs": []}))
    _one_line_error(capsys, [str(bare), "--out", str(out)], "holds no records (records.json)")
    (bare / "results.json").write_text(json.dumps({"version": 2, "runs": []}))
    _one_line_error(capsys, [str(bare), "--out", str(out)], "results schema version 2")
    assert not out.exists() and sorted(p.name for p in bare.iterdir()) == ["results.json"]
    assert not (bare / "replay.html").exists()  # nor the default --out


def test_bad_records_get_one_line_and_nothing_is_written(tmp_path, capsys):
    folder = tmp_path / "run"
    folder.mkdir()
    _hand_record(folder)
    out = tmp_path / "page.html"
    index = json.loads((folder / "records.json").read_text())
    (folder / "records.json").write_text(json.dumps({**index, "version": 99}))
    _one_line_error(capsys, [str(folder), "--out", str(out)], "records version 99")
    (folder / "records.json").write_text(json.dumps({**index, "runs": [{**index["runs"][0], "steps": 5}]}))
    _one_line_error(capsys, [str(folder), "--out", str(out)], "r0.t has shape (4,), its index says (5,)")
    (folder / "records.json").write_text(json.dumps({**index, "runs": [{**index["runs"][0], "seed": True}]}))
    _one_line_error(capsys, [str(folder), "--out", str(out)], "records.json", "run r0: seed must be an integer >= 0")
    (folder / "records.json").write_text(json.dumps({**index, "runs": [{**index["runs"][0], "key": "r9"}]}))
    _one_line_error(capsys, [str(folder), "--out", str(out)], "records.npz: not the arrays records.json names")
    (folder / "records.json").write_text(json.dumps(index))
    _one_line_error(capsys, [str(folder), "--out", str(folder)], "is a folder")
    _one_line_error(capsys, [str(folder), "--out", str(tmp_path / "no" / "p.html")], "does not exist")
    assert not out.exists() and not (tmp_path / "no").exists()


def test_the_page_loads_nothing_and_escapes_its_data(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    _hand_record(folder)
    results = json.loads((folder / "results.json").read_text())
    results["runs"][0]["metrics"]["note"] = "</script><script>alert(1)</script>"
    (folder / "results.json").write_text(json.dumps(results))
    html = replay.build_page(str(folder))
    assert html.count("</script>") == 2  # the data's own text cannot close its element
    assert _page_data(html)["runs"][0]["metrics"]["note"] == "</script><script>alert(1)</script>"
    assert "http://" not in html and "https://" not in html and " src=" not in html  # nothing to fetch


def test_evaluate_writes_records_and_the_page_by_flag(tmp_path, capsys):
    base = ["--scenario", "paper_set1", "--policy", "c1", "--set", "time_limit=1.0", "--quiet"]
    out = tmp_path / "e"
    assert evaluate.main([*base, "--out", str(out), "--no-figures", "--html"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"records.json", "records.npz", "replay.html"} <= names and not any(n.endswith(".png") for n in names)
    # a folder with a page is a previous evaluation's, which the next run replaces whole
    assert evaluate.main([*base, "--out", str(out), "--no-html"]) == 0
    names = {p.name for p in out.iterdir()}
    assert "records.json" in names and "replay.html" not in names and "traj_paper_set1_c1_P1.png" in names
    assert evaluate.main([*base, "--out", str(out), "--no-figures"]) == 0  # no figures: no records, no page
    assert not {"records.json", "records.npz", "replay.html"} & {p.name for p in out.iterdir()}
    capsys.readouterr()


# ---- the page in a browser ---------------------------------------------------------------------
#: The page rounds positions and angles to replay.DECIMALS decimals: at most half a unit of the last
#: decimal (5e-5 m, 0.05 mm) from the record, plus float round-off. One frame later a robot moving at
#: 0.2 m/s has moved 1 cm, 200 times more, so a wrong frame or a wrong robot fails.
TOLERANCE = 0.5 * 10.0**-replay.DECIMALS + 1e-9
#: Where a drawn pixel may be off the transform's value, CSS px (the canvas works in floats).
PIXEL_TOLERANCE = 1e-6
CHOSEN_TIME = 15.0  # s: C1's robot 1 is trapped then (13.9-17.6 s on paper_set2)


@pytest.fixture(scope="module")
def paper_set2(tmp_path_factory):
    """``baselines.evaluate --scenario paper_set2 --policy c1 --policy c1_escape``: one seed, both runs."""
    out = tmp_path_factory.mktemp("replay") / "paper_set2"
    argv = ["--scenario", "paper_set2", "--policy", "c1", "--policy", "c1_escape", "--out", str(out), "--quiet"]
    assert evaluate.main(argv) == 0
    return out


def _chromium():
    """A headless Chromium under Selenium, with every network name unresolvable; fails (never skips)
    with what to install when Debian's chromium, its chromedriver or selenium is missing."""
    browser = shutil.which("chromium")
    driver = shutil.which("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        webdriver = None
    needs = (("chromium", browser), ("chromedriver", driver), ("selenium", webdriver))
    missing = [name for name, found in needs if not found]
    if missing:
        pytest.fail(
            f"the browser test needs {', '.join(missing)}: apt-get install -y --no-install-recommends chromium "
            'chromium-driver, and pip install -e ".[dev]" (selenium); .ci/run installs them',
            pytrace=False,
        )
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in (
        "--headless=new",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        "--window-size=1400,1000",
        "--force-device-scale-factor=1",
        "--hide-scrollbars",
        "--host-resolver-rules=MAP * ~NOTFOUND",  # no name resolves: nothing can be fetched
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    chrome = webdriver.Chrome(service=Service(driver), options=options)
    chrome.execute_cdp_cmd("Network.enable", {})
    chrome.execute_cdp_cmd("Network.setBlockedURLs", {"urls": ["http://*", "https://*", "ws://*", "wss://*"]})
    return chrome


def _errors(chrome) -> list:
    """The console's errors and warnings, less the one Chromium gives for this test's own pixel reads
    (``getImageData``: "Multiple readback operations ... willReadFrequently")."""
    return [
        e
        for e in chrome.get_log("browser")
        if e["level"] in ("SEVERE", "WARNING") and not (e["level"] == "WARNING" and "getImageData" in e["message"])
    ]


def _set_slider(chrome, t: float) -> None:
    """Move the time slider to ``t`` as a user's drag does: its value, then an input event."""
    chrome.execute_script(
        "const s = document.getElementById('slider');"
        "s.value = String(Math.round(arguments[0] / window.replay.state().tick));"
        "s.dispatchEvent(new Event('input', {bubbles: true}));",
        t,
    )


def _pixel(chrome, canvas: str, px: float, py: float) -> list:
    return chrome.execute_script(
        "const c = document.getElementById(arguments[0]), r = window.devicePixelRatio || 1;"
        "const x = Math.floor(arguments[1] * r), y = Math.floor(arguments[2] * r);"
        "return Array.from(c.getContext('2d').getImageData(x, y, 1, 1).data);",
        canvas,
        px,
        py,
    )


def _check_drawn(chrome, records, view: dict) -> np.ndarray:
    """The robots of one view are drawn where the record has them at the view's frame; returns them."""
    (entry,) = [e for e in records[0] if e["policy"] == view["policy"] and e["seed"] == view["seed"]]
    a = records[1][entry["key"]]
    state = chrome.execute_script("return window.replay.state()")
    assert view["t_frame"] <= state["t"] + 1e-6 and state["t"] - view["t_frame"] < state["tick"] + 1e-6
    (k,) = np.flatnonzero(np.isclose(a["t"], view["t_frame"], rtol=0, atol=1e-6))  # the record's step then
    drawn = np.array([[r["x"], r["y"], r["theta"]] for r in view["robots"]])
    assert drawn.shape == (entry["n_robots"], 3)
    np.testing.assert_allclose(drawn, a["pose"][k], rtol=0, atol=TOLERANCE)
    tf = view["transform"]
    assert tf["scale"] > 0
    width, height = chrome.execute_script(
        "const c = document.getElementById(arguments[0]); return [c.clientWidth, c.clientHeight];", view["canvas"]
    )
    everywhere = a["pose"][:, :, :2].reshape(-1, 2)  # the whole run lies on the canvas
    assert ((everywhere[:, 0] - tf["left"]) * tf["scale"]).min() > 0
    assert ((everywhere[:, 0] - tf["left"]) * tf["scale"]).max() < width
    assert ((tf["top"] - everywhere[:, 1]) * tf["scale"]).min() > 0
    assert ((tf["top"] - everywhere[:, 1]) * tf["scale"]).max() < height
    for r in view["robots"]:  # x to the right, y up; and the body's colour is on the canvas there
        assert r["px"] == pytest.approx((r["x"] - tf["left"]) * tf["scale"], abs=PIXEL_TOLERANCE)
        assert r["py"] == pytest.approx((tf["top"] - r["y"]) * tf["scale"], abs=PIXEL_TOLERANCE)
        rgba = _pixel(chrome, view["canvas"], r["px"], r["py"])
        assert rgba == [int(r["colour"][1:3], 16), int(r["colour"][3:5], 16), int(r["colour"][5:7], 16), 255]
    return drawn


#: Where the browser test saves its screenshot: a temporary folder, or this path when set (the docs'
#: picture: ``VFE_REPLAY_SCREENSHOT=docs/replay.png python -m pytest tests/test_replay.py -k browser``),
#: so that a test run never changes a file of the repository.
SCREENSHOT_VAR = "VFE_REPLAY_SCREENSHOT"


@pytest.mark.slow
def test_the_page_in_a_browser_draws_the_record(paper_set2, tmp_path):
    page = paper_set2 / "replay.html"
    assert page.stat().st_size < 5e6  # the documented cap of the command
    mine = tmp_path / "replay.html"
    assert replay.main([str(paper_set2), "--out", str(mine)]) == 0
    records = replay.read_records(str(paper_set2))
    chrome = _chromium()
    try:
        chrome.get(mine.as_uri())
        state = chrome.execute_script("return window.replay && window.replay.state()")
        assert state and state["ready"], "the page did not start"
        assert chrome.execute_script("return performance.getEntriesByType('resource').length") == 0  # loaded nothing
        assert state["sideBySide"] and state["policies"] == ["c1", "c1_escape"]  # both, side by side, at first
        # at a chosen time, every drawn robot of both views is where the record has it
        _set_slider(chrome, CHOSEN_TIME)
        state = chrome.execute_script("return window.replay.state()")
        assert state["t"] == pytest.approx(CHOSEN_TIME)
        first = [_check_drawn(chrome, records, v) for v in state["views"]]
        assert len({v["t_frame"] for v in state["views"]}) == 1  # one clock
        # the slider moves what is drawn (by a drag, then by a key of its own)
        _set_slider(chrome, 25.0)
        later = chrome.execute_script("return window.replay.state()")
        moved = [_check_drawn(chrome, records, v) for v in later["views"]]
        assert all(np.abs(m - f)[:, :2].max() > 0.1 for m, f in zip(moved, first, strict=True))
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys
        from selenium.webdriver.support.ui import Select

        chrome.find_element(By.ID, "slider").send_keys(Keys.ARROW_RIGHT)
        stepped = chrome.execute_script("return window.replay.state()")
        assert stepped["t"] == pytest.approx(25.0 + stepped["tick"])
        # the policy picker changes what is drawn: A becomes c1_escape (and B, to differ, c1)
        Select(chrome.find_element(By.ID, "policy")).select_by_value("c1_escape")
        picked = chrome.execute_script("return window.replay.state()")
        assert picked["policies"] == ["c1_escape", "c1"]
        drawn = _check_drawn(chrome, records, picked["views"][0])
        assert np.abs(drawn - _check_drawn(chrome, records, stepped["views"][0]))[:, :2].max() > 1e-3
        chrome.find_element(By.ID, "side").click()  # one view
        assert chrome.execute_script("return window.replay.state()")["policies"] == ["c1_escape"]
        # the metrics shown are results.json's for the runs shown
        results = json.loads((paper_set2 / "results.json").read_text())
        (escape,) = [r for r in results["runs"] if r["policy"] == "c1_escape"]
        cells = chrome.execute_script(
            "return Array.from(document.querySelectorAll('#metrics tr'))"
            ".map(r => Array.from(r.cells).map(c => c.textContent));"
        )
        row = next(c for c in cells if c[0] == "f_obj_integral")
        assert float(row[1]) == pytest.approx(escape["metrics"]["f_obj_integral"], rel=1e-3)
        # the picture for the docs: both policies side by side when C1's robots are trapped
        chrome.find_element(By.ID, "side").click()
        Select(chrome.find_element(By.ID, "policy")).select_by_value("c1")
        _set_slider(chrome, 30.0)
        _check_drawn(chrome, records, chrome.execute_script("return window.replay.state()")["views"][1])
        assert _errors(chrome) == []  # no console error or warning, from the start to here
        assert chrome.execute_script("return document.documentElement.scrollWidth <= innerWidth")  # no overflow
        width, height = chrome.execute_script(
            "return [document.documentElement.clientWidth, document.documentElement.scrollHeight]"
        )
        clip = {"x": 0, "y": 0, "width": width, "height": height, "scale": 1}
        shot = chrome.execute_cdp_cmd("Page.captureScreenshot", {"captureBeyondViewport": True, "clip": clip})
        picture = pathlib.Path(os.environ.get(SCREENSHOT_VAR) or tmp_path / "replay.png")
        with atomic_path(picture) as tmp:
            pathlib.Path(tmp).write_bytes(base64.b64decode(shot["data"]))  # the whole page
    finally:
        chrome.quit()
    assert os.path.getsize(picture) > 50_000  # a picture, not a blank page
