"""The reproduce page and a 3D replay in a real browser: headless Chromium (Debian's
``chromium``) driven through Selenium and Debian's ``chromedriver``. Both render without a
console error; the page has its tables, figures and replay link; the replay's WebGL canvas
is drawn and its animation moves the arm. The screenshots are kept as test artifacts in
``test-artifacts/`` (or ``$MASSAGE_OPT_ARTIFACTS``).

Without Chromium the tests skip, unless ``MASSAGE_OPT_REQUIRE_BROWSER=1`` (``.ci/run`` sets
it, after installing both packages): then they fail.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image

pytestmark = pytest.mark.xdist_group("tiny-reproduce")  # the one quick reproduce (conftest)

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = Path(os.environ.get("MASSAGE_OPT_ARTIFACTS", ROOT / "test-artifacts"))


@pytest.fixture(scope="module")
def browser():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        webdriver = None
    if not (chromium and driver_path and webdriver):
        why = "needs chromium, chromedriver (apt-get install chromium chromium-driver), selenium"
        if os.environ.get("MASSAGE_OPT_REQUIRE_BROWSER") == "1":
            pytest.fail(why)
        pytest.skip(why)
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    # WebGL without a GPU: SwiftShader, which Chromium allows only when asked to
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--window-size=1280,800"):  # fmt: skip
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


def _open(browser, path: Path) -> None:
    browser.get(path.resolve().as_uri())
    for _ in range(100):  # the page's scripts have run
        if browser.execute_script("return document.readyState") == "complete":
            break
        time.sleep(0.1)


def _errors(browser) -> list[str]:
    """The console's errors since the last call (uncaught exceptions included)."""
    return [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]


def _screenshot(browser, name: str) -> np.ndarray:
    """Save the window as ``ARTIFACTS/name`` and return its RGB pixels (H, W, 3) in 0..1."""
    png = browser.get_screenshot_as_png()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / name).write_bytes(png)
    return image.imread(io.BytesIO(png), format="png")[..., :3]


def _colours(pixels: np.ndarray) -> int:
    quantized = (pixels * 31).astype(int)
    return len(np.unique(quantized.reshape(-1, 3), axis=0))


def test_the_report_page_renders_with_its_tables_figures_and_replay_link(browser, tiny):
    _, folder, _ = tiny
    _open(browser, folder / "index.html")
    assert _errors(browser) == []
    assert "massage_opt reproduce" in browser.title
    text = browser.execute_script("return document.body.innerText")
    assert "Synthetic data" in text and "Table II analog" in text and "Safety" in text
    rows = browser.execute_script("return document.querySelectorAll('table tr').length")
    assert rows >= 8  # the press's seven features under their header, at least
    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.complete, i.naturalWidth])"
    )
    assert images and all(done and width > 100 for done, width in images)  # decoded
    links = browser.execute_script(
        "return Array.from(document.links).map(a => a.getAttribute('href'))"
    )
    assert "press_replay.html" in links and "report.json" in links
    pixels = _screenshot(browser, "index.png")
    assert _colours(pixels) > 20  # text, coloured cells, a figure: not a blank page


def test_the_replay_draws_the_scene_and_its_animation_moves_the_arm(browser, tiny):
    _, folder, _ = tiny
    _open(browser, folder / "press_replay.html")
    assert browser.execute_script("return document.body.dataset.loaded") == "yes"
    assert browser.execute_script(
        "const c = document.querySelector('canvas');"
        "return !!c && !!(c.getContext('webgl2') || c.getContext('webgl'))"
    )
    duration = browser.execute_script("return viewer.animator.duration")
    assert duration > 1.0
    frames = []
    for k, t in enumerate((0.0, 0.6 * duration)):
        browser.execute_script(
            "viewer.animator.play(); viewer.animator.pause(); viewer.animator.seek(arguments[0]);",
            t,
        )
        time.sleep(1.0)  # a few animation frames
        frames.append(_screenshot(browser, f"press_replay_{k}.png"))
    assert _errors(browser) == []
    first, later = frames
    assert _colours(first) > 50  # the room, the arm, the mannequin: drawn, not blank
    moved = np.mean(np.any(np.abs(first - later) > 0.05, axis=-1))
    assert moved > 0.002  # the arm is elsewhere at 60 % of the run
