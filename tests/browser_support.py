"""The browser the screenshot tests need: headless Chromium, run with the network
removed (``unshare -rn``).

Without one a browser test is skipped, with a reason that says how to install
it; with ``DRAKE_REACH_REQUIRE_BROWSER`` set (``.ci/run`` sets it) it fails
instead, so a machine that is meant to run them cannot pass without them.
"""

import functools
import os
import shutil
import subprocess

import numpy as np
import pytest

from drake_reach.browser import INSTALL_HINT, find_chromium

REQUIRE = "DRAKE_REACH_REQUIRE_BROWSER"


@functools.cache
def _missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    if find_chromium() is None:
        return INSTALL_HINT
    unshare = shutil.which("unshare")
    if unshare is None:
        return "no unshare (util-linux; Debian: apt-get install util-linux)"
    probe = subprocess.run([unshare, "-rn", "true"], capture_output=True, check=False)
    if probe.returncode != 0:
        return ("unshare -rn fails here (user namespaces disabled?): "
                + probe.stderr.decode(errors="replace").strip())
    return None


def require_browser() -> str:
    """The Chromium executable; skips the calling test when there is none (fails
    when ``DRAKE_REACH_REQUIRE_BROWSER`` is set)."""
    reason = _missing()
    if reason is not None:
        if os.environ.get(REQUIRE):
            pytest.fail(f"{reason} ({REQUIRE} is set)", pytrace=False)
        pytest.skip(f"browser test: {reason}")
    return find_chromium()


@pytest.fixture(scope="session")
def chromium():
    """The Chromium executable (``require_browser``)."""
    return require_browser()


def changed_pixels(first, second, threshold: int = 40) -> int:
    """How many pixels of two same-size PNGs differ by more than ``threshold`` in
    some channel."""
    import numpy as np
    from PIL import Image

    a, b = (np.asarray(Image.open(path).convert("RGB")).astype(int) for path in (first, second))
    return int(np.sum(np.abs(a - b).max(axis=2) > threshold))


def pixels_of_each(browser, directory, paths: dict) -> dict:
    """{name: pixels that change when the Meshcat object at ``paths[name]`` (a scene
    path such as ``drake_reach/quadrotor``) is hidden}, in the page open in
    ``browser`` (a ``drake_reach.browser.HeadlessChromium``), as it is now."""
    import json

    reference = browser.screenshot(directory / "all.png")
    seen = {}
    for name, path in paths.items():
        parts = json.dumps(path.strip("/").split("/"))
        for visible, image in (("false", f"without_{name}.png"), ("true", None)):
            browser.evaluate(f"(viewer.set_property({parts}, 'visible', {visible}), "
                             "viewer.set_dirty(), true)")
            if image is not None:
                shot = browser.screenshot(directory / image)
        seen[name] = changed_pixels(reference, shot)
    return seen


def set_colour_pixels(pixels) -> int:
    """Pixels of the reach set's orange (meshcat_scene.SET_COLOUR, unlit, alpha 0.6
    over any background): red above green well above blue. The obstacles'
    translucent red and the plan have green about equal to blue; the flown path,
    the rotors and the goals have red below green or blue; the background is grey
    (Meshcat's axes triad, orange in part, is hidden by the scene)."""
    pixels = np.asarray(pixels).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return int(np.sum((r - b > 90) & (g - b > 40) & (r - g > 20)))
