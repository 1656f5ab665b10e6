"""The saved Meshcat playback renders in a browser (issue 6): headless Chromium screenshot.

A short demo run writes ``playback.html``; headless Chromium (WebGL in software) opens it
and takes a screenshot, which must not be blank and must show the robot (pixels of its
rendered main colour) and the obstacles (brick-red pixels). Skipped, saying so, only where
no Chromium is installed (``.ci/run`` installs Debian's ``chromium``).

Colour tolerances, measured on screenshots of this scene (Debian Chromium 156, SwiftShader
WebGL, Meshcat's default lights and background), with ground-truth masks from renders of
the same recording with the robot, or the cylinders, hidden:

* Robot. :data:`~rmp_drake.yumi.model.YUMI_VISUAL_RGBA` is (204, 209, 219) in 8 bits, but lit
  and shaded it renders as about (191, 194, 199) (median), from (57, 61, 66) in shadow to
  (223, 225, 228) in highlights, with the channel differences squeezed: g - r = 1..4 and
  b - g = 3..7 (1st..99th percentile of 7k-19k robot pixels). Meshcat's background gradient
  is a blue-grey too, (207, 207, 219) at the top to (98, 98, 106) at the bottom: a box of
  ±20 around the nominal colour marks 17-34 % of the screenshot (mostly background) and
  only 43-70 % of the robot. What tells them apart is the channel order of the robot's
  colour, r < g < b, while the background has r = g exactly. Hence :func:`robot_mask`:
  ``1 <= g - r <= 6`` and ``1 <= b - g <= 11`` (the nominal differences are 5 and 10)
  and ``r >= 100``. It marks 84-88 % of the robot's pixels (the rest: amber accents and
  deep shadow) and at most 1 other pixel (in renders with the robot hidden).
* Obstacles. :data:`~rmp_drake.yumi.model.OBSTACLE_RGBA` is (199, 56, 46), rendered darker and
  more saturated: median about (141-186, 5-34, 16-33), g/r below 0.33 and b/r below 0.26
  in 95 % of the pixels (the rest: whitish highlights). The control points of the nearest
  distance bin, Rgba(0.9, 0.1, 0.1), and the targets' x axes, Rgba(1, 0, 0), are red too
  but render with g ~ 0. Hence
  :func:`obstacle_mask`: ``r >= 90`` and ``0.03 r <= g <= 0.35 r`` and ``b <= 0.40 r``. It
  marks 47-73 % of the cylinders' pixels (not the darkest side, where g = 0) and excludes
  the table (g/r ~ 0.77), the amber accents (~ 0.75), the orange and yellow control
  points, greys and the background; in renders with the cylinders hidden it still marks
  0.01-0.04 % of the screenshot (red control points), depending on camera and state.

Measured fractions of a 1280 x 800 screenshot (demo scenario): robot 0.72 % with
Meshcat's default camera (1.80 % with :func:`~rmp_drake.visualization.browser.frame_camera`);
obstacle red 0.10 % (0.45 %), of which the cylinders 0.09 % (0.44 %). The thresholds below
keep a margin of 3.6x (robot) and 2x (obstacles) on the default camera.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rmp_drake.visualization.browser import (
    ChromiumNotFoundError,
    find_chromium,
    screenshot_html,
)
from rmp_drake.yumi.model import (
    OBSTACLE_RGBA,
    YUMI_VISUAL_RGBA,
)

#: Screenshot size (pixels).
WIDTH, HEIGHT = 1280, 800
#: Virtual time for the page to load the recording and render, then the retry's.
BUDGET_MS, RETRY_BUDGET_MS = 5000, 20000
#: Smallest fraction of robot-coloured pixels (measured: 0.72 %, default camera).
MIN_ROBOT_FRACTION = 0.002
#: Smallest fraction of obstacle-red pixels (measured: 0.10 %, default camera, of which
#: the cylinders 0.09 %; 0.01-0.04 % with the cylinders hidden).
MIN_OBSTACLE_FRACTION = 0.0005
#: Smallest standard deviation of the pixel values of a screenshot that is not blank
#: (measured: 35.7).
MIN_STD = 10.0


def robot_mask(rgb: np.ndarray) -> np.ndarray:
    """Marks pixels of the robot's rendered main colour (see the module docstring).

    Args:
        rgb: An ``(H, W, 3)`` image, 8-bit values.

    Returns:
        An ``(H, W)`` boolean mask.
    """
    r, g, b = np.moveaxis(rgb.astype(int), -1, 0)
    return (g - r >= 1) & (g - r <= 6) & (b - g >= 1) & (b - g <= 11) & (r >= 100)


def obstacle_mask(rgb: np.ndarray) -> np.ndarray:
    """Marks pixels of the obstacles' rendered brick red (see the module docstring).

    Args:
        rgb: An ``(H, W, 3)`` image, 8-bit values.

    Returns:
        An ``(H, W)`` boolean mask.
    """
    r, g, b = np.moveaxis(rgb.astype(int), -1, 0)
    return (r >= 90) & (100 * g >= 3 * r) & (100 * g <= 35 * r) & (100 * b <= 40 * r)


def load_rgb(png: Path) -> np.ndarray:
    """Reads a PNG as an ``(H, W, 3)`` uint8 array."""
    with Image.open(png) as image:
        return np.asarray(image.convert("RGB"))


def screenshot_stats(png: Path) -> dict[str, float]:
    """Size, standard deviation and colour fractions of a screenshot."""
    rgb = load_rgb(png)
    return {
        "width": rgb.shape[1],
        "height": rgb.shape[0],
        "std": float(rgb.std()),
        "robot": float(robot_mask(rgb).mean()),
        "obstacle": float(obstacle_mask(rgb).mean()),
    }


def shows_scene(stats: dict[str, float]) -> bool:
    """Whether a screenshot is not blank and shows the robot and the obstacles."""
    return (
        stats["std"] >= MIN_STD
        and stats["robot"] >= MIN_ROBOT_FRACTION
        and stats["obstacle"] >= MIN_OBSTACLE_FRACTION
    )


@pytest.fixture(scope="module")
def chromium() -> str:
    """The Chromium executable; skips the test where none is installed."""
    path = find_chromium()
    if path is None:
        pytest.skip(
            "Chromium is not installed here and could not be installed (.ci/run runs "
            "`apt-get install -y chromium chromium-driver`); the browser test needs it"
        )
    return path


@pytest.fixture(scope="module")
def playback_html(tmp_path_factory) -> Path:
    """``playback.html`` of a short demo run (phase 0 only, 0.3 s)."""
    from rmp_drake.scenario.io import load_scenario
    from rmp_drake.simulation.runner import (
        default_scenario_path,
        run_scenario,
    )

    scenario = load_scenario(default_scenario_path())
    scenario.duration = 0.3
    scenario.targets = [t for t in scenario.targets if t.phase == 0]
    out = tmp_path_factory.mktemp("playback")
    result = run_scenario(scenario, out, quiet=True, plots=False)
    assert result.html is not None and result.html.is_file()
    return result.html


# -- the colour classes, on colours measured in screenshots ---------------------------------


def test_tolerances_were_measured_for_these_colours():
    """The masks were tuned on renders of these colours; re-measure if they change."""
    assert YUMI_VISUAL_RGBA == pytest.approx((0.80, 0.82, 0.86, 1.0))
    assert OBSTACLE_RGBA == pytest.approx((0.78, 0.22, 0.18, 1.0))


@pytest.mark.parametrize(
    ("rgb", "robot", "obstacle"),
    [
        ((191, 194, 199), True, False),  # robot, lit (median)
        ((202, 205, 209), True, False),  # robot, body box
        ((223, 225, 228), True, False),  # robot, highlight
        ((207, 207, 219), False, False),  # background, top
        ((182, 182, 192), False, False),  # background, middle
        ((98, 98, 106), False, False),  # background, bottom
        ((204, 209, 219), True, False),  # nominal robot colour (unlit)
        ((173, 133, 91), False, False),  # table
        ((213, 160, 54), False, False),  # amber accent
        ((60, 182, 73), False, False),  # green control point
        ((240, 150, 20), False, False),  # orange control point
        ((173, 20, 25), False, True),  # cylinder, lit
        ((137, 5, 16), False, True),  # cylinder (median)
        ((190, 56, 45), False, True),  # cylinder, near nominal
        ((205, 0, 18), False, False),  # red control point (nearest distance bin)
        ((227, 0, 12), False, False),  # target x axis
        ((255, 255, 255), False, False),  # white (blank page)
        ((0, 0, 0), False, False),  # black
    ],
)
def test_colour_classes(rgb, robot, obstacle):
    pixel = np.array(rgb, dtype=np.uint8).reshape(1, 1, 3)
    assert bool(robot_mask(pixel)[0, 0]) is robot
    assert bool(obstacle_mask(pixel)[0, 0]) is obstacle


# -- the helper ---------------------------------------------------------------------------


def test_screenshot_html_without_chromium_raises(tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert find_chromium() is None
    page = tmp_path / "page.html"
    page.write_text("<html></html>")
    with pytest.raises(ChromiumNotFoundError, match="apt-get install"):
        screenshot_html(page, tmp_path / "page.png")


def test_screenshot_html_missing_page(tmp_path):
    with pytest.raises(FileNotFoundError, match="no HTML file"):
        screenshot_html(tmp_path / "missing.html", tmp_path / "out.png", chromium="unused")


def _fake_browser(folder: Path, script: str) -> str:
    """A stand-in for Chromium: a shell script."""
    path = folder / "fake-chromium"
    path.write_text(f"#!/bin/sh\n{script}\n")
    path.chmod(0o755)
    return str(path)


def test_screenshot_html_failing_browser(tmp_path):
    page = tmp_path / "page.html"
    page.write_text("<html></html>")
    browser = _fake_browser(tmp_path, "echo broken >&2; exit 3")
    with pytest.raises(RuntimeError, match="exit code 3"):
        screenshot_html(page, tmp_path / "page.png", chromium=browser)


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (killed, not yet reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def test_screenshot_html_timeout(tmp_path):
    """A browser that never finishes is stopped at the time limit with its helpers (its
    process group), and the error names the limit."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("no /proc to look the browser's processes up in")
    page = tmp_path / "page.html"
    page.write_text("<html></html>")
    pids = tmp_path / "pids"
    # A busy "browser" (shell builtins only) with a helper process; both pids are written
    # first thing (2 s is ample for two echoes, even on a loaded machine).
    helper = "sleep 1000 >/dev/null 2>&1 &"  # no pipes of the browser's held open
    script = f"{helper} echo $! >> {pids}; echo $$ >> {pids}; while :; do :; done"
    browser = _fake_browser(tmp_path, script)
    with pytest.raises(RuntimeError, match=r"Chromium timed out after 2 s"):
        screenshot_html(page, tmp_path / "page.png", chromium=browser, timeout_s=2.0)
    recorded = [int(pid) for pid in pids.read_text().split()]
    assert len(recorded) == 2
    # SIGKILL to the group is final: at most a moment until the kernel has removed them
    # (the loop below is a guard against a hang, not a speed claim).
    for _ in range(600):
        if not any(_alive(pid) for pid in recorded):
            break
        time.sleep(0.05)
    survivors = [pid for pid in recorded if _alive(pid)]
    for pid in survivors:  # a failing run leaves nothing behind
        os.kill(pid, signal.SIGKILL)
    assert survivors == [], "the browser's process group outlived the time limit"


def test_screenshot_of_a_plain_page(tmp_path, chromium):
    """Size and colours of the screenshot are exact for a page without WebGL."""
    page = tmp_path / "plain.html"
    page.write_text(
        "<html><body style='margin:0;background:rgb(10,200,30)'>"
        "<div style='width:50vw;height:100vh;background:rgb(250,20,120)'></div>"
        "</body></html>"
    )
    png = screenshot_html(page, tmp_path / "plain.png", width=320, height=200, budget_ms=500)
    rgb = load_rgb(png)
    assert rgb.shape == (200, 320, 3)
    assert tuple(rgb[100, 40]) == (250, 20, 120)
    assert tuple(rgb[100, 280]) == (10, 200, 30)


# -- the acceptance: the saved playback renders and shows the scene -------------------------


def test_playback_html_renders_robot_and_obstacles(playback_html, chromium, tmp_path):
    """Issue 6: the saved HTML, opened in headless Chromium, shows the robot and obstacles."""
    png = tmp_path / "playback.png"
    screenshot_html(playback_html, png, WIDTH, HEIGHT, BUDGET_MS, chromium=chromium)
    stats = screenshot_stats(png)
    attempts = [(BUDGET_MS, stats)]
    if not shows_scene(stats):  # slow machine: give the page more time once
        screenshot_html(playback_html, png, WIDTH, HEIGHT, RETRY_BUDGET_MS, chromium=chromium)
        stats = screenshot_stats(png)
        attempts.append((RETRY_BUDGET_MS, stats))
    report = f"screenshot {png}: " + "; ".join(
        f"budget {budget} ms: std {s['std']:.1f}, robot {100 * s['robot']:.2f} %, "
        f"obstacle {100 * s['obstacle']:.2f} %"
        for budget, s in attempts
    )
    print(report)
    assert (stats["width"], stats["height"]) == (WIDTH, HEIGHT), report
    assert stats["std"] >= MIN_STD, f"blank screenshot: {report}"
    assert stats["robot"] >= MIN_ROBOT_FRACTION, f"robot not visible: {report}"
    assert stats["obstacle"] >= MIN_OBSTACLE_FRACTION, f"obstacles not visible: {report}"
