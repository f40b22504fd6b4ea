"""The live web view in a real headless browser (Debian's chromium + chromedriver, driven by selenium).

A simulated Create runs ``onboard run --mode map --teleop web --web ...`` on the wall clock in a
subprocess; the test opens the page as a person would, holds a key, closes the tab, and reads
what the robot did from the run's own state endpoint. Skipped only where chromium or
chromedriver is not installed (``.ci/run`` installs both, so CI runs it).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[3]
CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                                reason="needs chromium and chromedriver (apt-get install chromium chromium-driver)")
CLI = [sys.executable, "-c", "import sys; from onboard.cli import main; sys.exit(main())"]
#: a start pose in the bottom corridor, facing along it
START = ["--set", "sim.start_x_m=3.0", "--set", "sim.start_y_m=0.9", "--set", "sim.start_theta_deg=0"]


def wait_for(what: str, fn: Callable[[], Any], timeout_s: float = 60.0) -> Any:
    """Poll ``fn`` until it returns something truthy (bounded)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = fn()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


class Run:
    """``onboard run`` with the web view, in a subprocess; the URL it prints."""

    def __init__(self, tmp: Path, listen: str) -> None:
        args = [*CLI, "run", "--config", "configs/sim-create.yaml", *START, "--mode", "map", "--teleop", "web",
                "--web", listen, "--real-time", "--max-seconds", "300", "--map", str(tmp / "map.sqlite"),
                "--runlog", str(tmp / "run.jsonl")]
        self.proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.proc.stderr is not None
        line = wait_for("the live view's URL", lambda: self._line())
        self.url = line.split("live view: ", 1)[1].strip()
        self.base = re.match(r"http://[^/]+", self.url).group(0).replace("0.0.0.0", "127.0.0.1")
        wait_for("the first tick", lambda: self.state().get("seq"))

    def _line(self) -> str | None:
        assert self.proc.stderr is not None
        if self.proc.poll() is not None:
            raise AssertionError(f"run exited {self.proc.returncode}: {self.proc.stderr.read()}")
        line = self.proc.stderr.readline()
        return line if "live view: " in line else None

    def state(self) -> dict[str, Any]:
        with urllib.request.urlopen(self.base + "/api/state", timeout=10) as r:
            return json.loads(r.read())

    def record(self) -> dict[str, Any]:
        return self.state()["record"]

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture
def browser() -> Iterator[Any]:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--window-size=1280,1000"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    run = Run(tmp_path_factory.mktemp("web"), "127.0.0.1:0")
    try:
        yield run
    finally:
        run.stop()


def _image(driver: Any) -> tuple[int, int] | None:
    """(frame seq, natural width) of the camera image on the page, read in one script (the page
    replaces the image's source at up to 10 Hz), or None while none has loaded."""
    got = driver.execute_script("const i = document.getElementById('cam'); return i.complete && i.naturalWidth ? "
                                "[i.currentSrc, i.naturalWidth] : null;")
    m = re.search(r"seq=(\d+)", got[0]) if got else None
    return (int(m.group(1)), int(got[1])) if m else None


def test_the_page_shows_a_live_camera_image(local_run: Run, browser: Any) -> None:
    browser.get(local_run.url)
    first, width = wait_for("a camera image", lambda: _image(browser))
    assert width == 320
    wait_for("a newer camera image", lambda: (_image(browser) or (0, 0))[0] > first)
    assert wait_for("teleop enabled", lambda: "teleop enabled" in browser.find_element("id", "access").text)


def test_a_held_key_drives_and_closing_the_page_stops(local_run: Run, browser: Any) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    browser.get(local_run.url)
    wait_for("the page's WebSocket", lambda: browser.find_element("id", "conn").text == "live")
    x0 = local_run.record()["x"]
    ActionChains(browser).key_down(Keys.ARROW_UP).perform()
    wait_for("the robot to drive forward", lambda: (local_run.record()["u1"] or 0) > 0)
    wait_for("the robot to move 5 cm", lambda: local_run.record()["x"] - x0 > 0.05)
    # close the page while the key is still held: the WebSocket closes, the deadman stops the robot
    browser.execute_script("window.open('about:blank', 'other');")
    handles = browser.window_handles
    browser.close()
    browser.switch_to.window(handles[-1])
    wait_for("the robot to stop", lambda: local_run.record()["u1"] == 0.0, timeout_s=10.0)
    x_stopped, seq = local_run.record()["x"], local_run.state()["seq"]
    wait_for("five more ticks", lambda: local_run.state()["seq"] >= seq + 5)
    assert local_run.record()["u1"] == 0.0
    assert local_run.record()["x"] == pytest.approx(x_stopped, abs=0.02)


def test_without_the_token_a_public_bind_is_read_only(tmp_path: Path, browser: Any) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    run = Run(tmp_path, "0.0.0.0:0")
    try:
        assert "token=" in run.url  # a token was made and printed
        browser.get(run.base + "/")  # no token
        wait_for("the page's WebSocket", lambda: browser.find_element("id", "conn").text == "live")
        assert browser.find_element("id", "access").text == "read-only"
        x0 = run.record()["x"]
        ActionChains(browser).key_down(Keys.ARROW_UP).perform()
        wait_for("the refusal", lambda: "read-only" in browser.find_element("id", "msg").text)
        seq = run.state()["seq"]
        wait_for("ten more ticks", lambda: run.state()["seq"] >= seq + 10)
        assert run.record()["u1"] in (0.0, None) and run.record()["x"] == pytest.approx(x0, abs=1e-6)
        ActionChains(browser).key_up(Keys.ARROW_UP).perform()
        browser.get(run.url.replace("0.0.0.0", "127.0.0.1"))  # with the printed token
        assert wait_for("teleop enabled", lambda: browser.find_element("id", "access").text == "teleop enabled")
    finally:
        run.stop()
