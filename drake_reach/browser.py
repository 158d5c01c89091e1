"""Headless Chromium driven over the DevTools protocol, for screenshots of Meshcat
pages (the replay's HTML file or a live Meshcat server) with no extra packages.

``HeadlessChromium`` starts one browser with ``--remote-debugging-pipe``: the
DevTools protocol's JSON messages go over two pipes (the browser reads commands
on its file descriptor 3 and writes replies and events on 4, each message ended
by a NUL byte), so no WebSocket client is needed. One browser serves many
screenshots: a page is loaded once, then JavaScript moves the scene (seeking a
Meshcat recording to a flight time) and each shot is one ``Page.captureScreenshot``.

Offline pages are opened in a new, empty network namespace (``unshare -rn``):
the page can draw only what it carries. A live Meshcat server on localhost needs
the network, so ``offline=False`` keeps it.

Chromium is not a Python dependency: Debian's ``chromium`` package
(``apt-get install chromium``), or any Chromium/Chrome named by
``DRAKE_REACH_CHROMIUM``.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

#: How to get a browser when there is none (the tests' skip reason says it too).
INSTALL_HINT = ("no Chromium found: install one (Debian/Ubuntu: apt-get install chromium) "
                "or name its executable in DRAKE_REACH_CHROMIUM")

#: Chromium's flags for software-rendered WebGL with no GPU and no sandbox (the
#: sandbox needs privileges a container or CI runner may lack).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--use-angle=swiftshader", "--disable-background-networking",
                  "--no-first-run", "--no-default-browser-check", "--hide-scrollbars",
                  "--mute-audio")


def find_chromium() -> str | None:
    """The Chromium executable: ``DRAKE_REACH_CHROMIUM`` if set, else the first of
    ``chromium``, ``chromium-browser``, ``google-chrome`` on PATH; None if none."""
    named = os.environ.get("DRAKE_REACH_CHROMIUM")
    if named:
        return shutil.which(named)
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class BrowserError(OSError):
    """The browser is missing, died, or answered a command with an error."""


class HeadlessChromium:
    """One headless Chromium tab, driven by DevTools protocol commands.

    Use as a context manager (the browser and its profile are removed on exit)::

        with HeadlessChromium() as browser:
            browser.open(Path("flight.html").resolve().as_uri())
            browser.wait_for("viewer.animator.duration > 0")
            browser.screenshot("shot.png")

    Args:
        window_size: (width, height) of the tab in CSS pixels.
        offline: run the browser in a new network namespace (``unshare -rn``);
            False for pages served on localhost.
        chromium: the executable (default: ``find_chromium()``).
        timeout: seconds any one command may take.

    Raises:
        BrowserError: if there is no browser (``INSTALL_HINT``) or no ``unshare``
            for an offline one.
    """

    def __init__(self, *, window_size=(1024, 768), offline: bool = True,
                 chromium: str | None = None, timeout: float = 120.0):
        self._browser = chromium or find_chromium()
        if self._browser is None:
            raise BrowserError(INSTALL_HINT)
        self._prefix = []
        if offline:
            unshare = shutil.which("unshare")
            if unshare is None:
                raise BrowserError("unshare not found (util-linux): needed to open a page "
                                   "with the network removed")
            self._prefix = [unshare, "-rn"]
        self._window_size = tuple(int(n) for n in window_size)
        self._timeout = float(timeout)
        self._process = None
        self._profile = None
        self._next_id = 0
        self._buffer = b""
        self._events: list[dict] = []
        self._session = None

    def __enter__(self):
        self._start()
        return self

    def __exit__(self, *exception):
        self.close()
        return False

    def _start(self):
        self._profile = tempfile.TemporaryDirectory(prefix="drake_reach_chromium_")
        commands_read, self._commands = os.pipe()
        self._replies, replies_write = os.pipe()

        def at_fds_3_and_4():
            # The protocol's fixed descriptors, in the child only. Copied above 10
            # first, in case either pipe end is itself 3 or 4. (Python's own
            # descriptors are not inherited, PEP 446, so close_fds=False leaks none.)
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (commands_read, replies_write)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        width, height = self._window_size
        self._process = subprocess.Popen(
            [*self._prefix, self._browser, *CHROMIUM_FLAGS, "--remote-debugging-pipe",
             f"--window-size={width},{height}", f"--user-data-dir={self._profile.name}",
             "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            preexec_fn=at_fds_3_and_4, close_fds=False)
        os.close(commands_read)
        os.close(replies_write)
        target = self._command("Target.createTarget", url="about:blank")["targetId"]
        self._session = self._command("Target.attachToTarget", targetId=target,
                                      flatten=True)["sessionId"]
        self._command("Emulation.setDeviceMetricsOverride", width=width, height=height,
                      deviceScaleFactor=1, mobile=False)
        self._command("Page.enable")

    def close(self):
        """Ends the browser and removes its profile (safe to call twice)."""
        if self._process is not None:
            try:
                self._command("Browser.close", timeout=10.0, in_session=False)
            except BrowserError:
                pass
            try:
                self._process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
            if self._process.stderr is not None:
                self._process.stderr.close()
            for descriptor in (self._commands, self._replies):
                os.close(descriptor)
            self._process = None
        if self._profile is not None:
            self._profile.cleanup()
            self._profile = None

    def _command(self, method: str, *, timeout: float | None = None, in_session=None,
                 **params) -> dict:
        """Sends one command and returns its result (events met meanwhile are kept)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        session = self._session if in_session is None else (self._session if in_session
                                                             else None)
        if session is not None and not method.startswith(("Target.", "Browser.")):
            message["sessionId"] = session
        os.write(self._commands, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + (self._timeout if timeout is None else timeout)
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message', reply)}")
                return reply.get("result", {})
            if "method" in reply:
                self._events.append(reply)

    def _read(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BrowserError("the browser did not answer in time")
            ready, _, _ = select.select([self._replies], [], [], remaining)
            if not ready:
                continue
            chunk = os.read(self._replies, 1 << 20)
            if not chunk:
                error = self._process.stderr.read().decode(errors="replace").strip()
                tail = " ".join(error.splitlines()[-2:])
                raise BrowserError(f"the browser exited ({self._browser}): {tail}")
            self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(message)

    def open(self, url: str) -> None:
        """Loads ``url`` and waits for its load event."""
        self._events = [event for event in self._events
                        if event.get("method") != "Page.loadEventFired"]
        self._command("Page.navigate", url=url)
        deadline = time.monotonic() + self._timeout
        while not any(event.get("method") == "Page.loadEventFired" for event in self._events):
            reply = self._read(deadline)
            if "method" in reply:
                self._events.append(reply)

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self._command("Runtime.evaluate", expression=expression, awaitPromise=True,
                               returnByValue=True)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise BrowserError(f"JavaScript error in {expression[:60]!r}: {text}")
        return result.get("result", {}).get("value")

    def wait_for(self, condition: str, *, timeout: float | None = None) -> None:
        """Polls the JavaScript ``condition`` until it is true."""
        deadline = time.monotonic() + (self._timeout if timeout is None else timeout)
        while not self.evaluate(f"Boolean({condition})"):
            if time.monotonic() > deadline:
                raise BrowserError(f"the page never satisfied {condition!r}")
            time.sleep(0.05)

    def screenshot(self, image) -> Path:
        """Writes the tab as a PNG to ``image`` after two rendered frames."""
        self.evaluate("new Promise(done => requestAnimationFrame("
                      "() => requestAnimationFrame(() => done(true))))")
        data = self._command("Page.captureScreenshot", format="png")["data"]
        image = Path(image)
        image.write_bytes(base64.b64decode(data))
        return image
