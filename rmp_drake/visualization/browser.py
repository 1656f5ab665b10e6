"""Screenshots of saved HTML pages (e.g. a Meshcat ``playback.html``) with headless Chromium.

Chromium renders WebGL in software here (SwiftShader through ANGLE), so no GPU or display
is needed. Every run uses a fresh profile and has background networking, component
updates and sync disabled: the page is a local file and nothing else is fetched.

Example::

    from rmp_drake.visualization.browser import screenshot_html

    screenshot_html("out/demo/playback.html", "out/demo/playback.png")
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pydrake.geometry import Meshcat

#: Executable names tried, in order, by :func:`find_chromium`.
CHROMIUM_NAMES: tuple[str, ...] = (
    "chromium",
    "chromium-browser",
    "google-chrome",
    "google-chrome-stable",
)

#: Flags of every headless run (besides window size, profile, budget and output file).
CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",  # running as root in a container
    "--use-angle=swiftshader",  # WebGL in software
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--no-first-run",
    "--no-default-browser-check",
    "--hide-scrollbars",
    "--mute-audio",
)

#: Default camera of :func:`frame_camera`, Drake world frame (z up), metres.
CAMERA_IN_WORLD: tuple[float, float, float] = (1.35, -0.95, 0.85)
#: Default view target of :func:`frame_camera`: the middle of the YuMi's workspace.
TARGET_IN_WORLD: tuple[float, float, float] = (0.35, 0.0, 0.25)


class ChromiumNotFoundError(RuntimeError):
    """Raised when no Chromium executable is on ``PATH``."""


def find_chromium() -> str | None:
    """Finds a Chromium (or Chrome) executable on ``PATH``.

    Returns:
        The path of the first of :data:`CHROMIUM_NAMES` found, or ``None``.
    """
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot_html(
    html_path: Path | str,
    png_path: Path | str,
    width: int = 1280,
    height: int = 800,
    budget_ms: int = 5000,
    *,
    chromium: str | None = None,
    timeout_s: float = 120.0,
) -> Path:
    """Opens a local HTML file in headless Chromium and saves a screenshot.

    The page gets ``budget_ms`` of virtual time (``--virtual-time-budget``) before the
    screenshot: Chromium runs the page's scripts, pending loads and animation frames for
    that long (skipping idle waits, so it usually takes less wall time). A Meshcat static
    page decodes its scene from ``data:`` URLs after loading; from about 500 ms of budget
    on, the screenshot of a short recording was the same image every time here. Longer
    recordings are animated: the screenshot shows the state about ``budget_ms`` into the
    playback.

    Args:
        html_path: The page to open (a local file).
        png_path: Where to write the PNG (its folder is created).
        width: Viewport width in pixels.
        height: Viewport height in pixels.
        budget_ms: Virtual time the page gets to load and render, in milliseconds.
        chromium: The browser executable (default: :func:`find_chromium`).
        timeout_s: Wall-clock limit of the browser run, in seconds.

    Returns:
        ``png_path`` as a :class:`~pathlib.Path`.

    Raises:
        ChromiumNotFoundError: when no Chromium is installed (Debian: ``apt-get install
            chromium``).
        FileNotFoundError: when ``html_path`` does not exist.
        RuntimeError: when Chromium fails, times out or writes no screenshot.
    """
    browser = chromium or find_chromium()
    if browser is None:
        raise ChromiumNotFoundError(
            f"no Chromium on PATH (tried {', '.join(CHROMIUM_NAMES)}); "
            "install it, e.g. `apt-get install -y chromium chromium-driver` on Debian"
        )
    html = Path(html_path).resolve()
    if not html.is_file():
        raise FileNotFoundError(f"no HTML file at {html}")
    png = Path(png_path).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(
        prefix="rmp_drake_chromium_", ignore_cleanup_errors=True
    ) as profile:
        command = [
            browser,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            f"--virtual-time-budget={int(budget_ms)}",
            f"--screenshot={png}",
            html.as_uri(),
        ]
        returncode, stderr = _run_browser(command, html, timeout_s)
    if returncode != 0 or not png.is_file() or png.stat().st_size == 0:
        tail = "\n".join(stderr.strip().splitlines()[-15:])
        raise RuntimeError(
            f"Chromium (exit code {returncode}) wrote no screenshot of {html}:\n{tail}"
        )
    return png


def _run_browser(command: list[str], html: Path, timeout_s: float) -> tuple[int, str]:
    """Runs the browser ``command`` on ``html``; returns its exit code and stderr.

    Raises:
        RuntimeError: when it runs longer than ``timeout_s`` (it is killed then).
    """
    # Own process group: on a timeout, the browser and its helpers are killed together.
    with subprocess.Popen(
        command,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    ) as process:
        try:
            _, stderr = process.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired as error:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            raise RuntimeError(f"Chromium timed out after {timeout_s:g} s on {html}") from error
    return process.returncode, stderr


def frame_camera(
    meshcat: Meshcat,
    camera_in_world: tuple[float, float, float] = CAMERA_IN_WORLD,
    target_in_world: tuple[float, float, float] = TARGET_IN_WORLD,
) -> None:
    """Points Meshcat's camera at the YuMi's workspace (call before ``StaticHtml()``).

    Meshcat's own default camera sees the robot from its side, small (about 200 x 150
    pixels of a 1280 x 800 page), with the arms and the cylinders hiding each other. The
    default pose here stands in front of the robot, to its right and above: body, both
    arms, the obstacles and most of the table fill the view. The pose is part of the
    scene, so it is saved in the static HTML (calling it before or after the recording
    both work).

    Args:
        meshcat: A :class:`pydrake.geometry.Meshcat`.
        camera_in_world: Camera position in Drake's world frame (z up), metres.
        target_in_world: The point the camera looks at, metres.
    """
    meshcat.SetCameraPose(
        np.asarray(camera_in_world, dtype=float), np.asarray(target_in_world, dtype=float)
    )
