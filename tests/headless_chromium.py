"""A page loaded in headless Chromium over the DevTools protocol: its console errors, requests and a screenshot.

Chromium is driven through ``--remote-debugging-pipe`` (the protocol's JSON messages, each ended by a NUL
byte, on file descriptors 3 and 4 of the browser), so that no websocket client is needed and the browser
opens no port. The console is read from the protocol's events, which tell an error from a log line (the
browser's ``--enable-logging=stderr`` prints both alike): ``Runtime.consoleAPICalled`` of type error or
assert, ``Runtime.exceptionThrown`` (an uncaught exception) and ``Log.entryAdded`` of level error (e.g. a
resource that failed to load). Every request the page makes is recorded (a page that fetches a CDN shows
it there).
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
from dataclasses import dataclass, field
from pathlib import Path

#: The browsers tried, in order (Debian's package installs ``chromium``).
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    """The path of a Chromium on PATH, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass
class PageLoad:
    """What loading a page gave: console errors (text), the URLs requested, the screenshots (PNG bytes: on
    loading, then after each action)."""

    errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    screenshots: list[bytes] = field(default_factory=list)
    results: list = field(default_factory=list)
    ready: bool = False

    @property
    def screenshot(self) -> bytes:
        return self.screenshots[0]


class _Pipe:
    def __init__(self, write_fd: int, read_fd: int, timeout: float):
        self.write_fd, self.read_fd, self.timeout = write_fd, read_fd, timeout
        self.deadline = time.monotonic() + timeout
        self.buffer = b""
        self.next_id = 0
        self.events: list[dict] = []

    def send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self.next_id += 1
        message = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self.write_fd, json.dumps(message).encode() + b"\0")
        return self.next_id

    def _message(self) -> dict:
        while b"\0" not in self.buffer:
            left = self.deadline - time.monotonic()
            if left <= 0 or not select.select([self.read_fd], [], [], left)[0]:
                raise TimeoutError("Chromium did not answer in time")
            chunk = os.read(self.read_fd, 1 << 16)
            if not chunk:
                raise ConnectionError("Chromium closed its pipe")
            self.buffer += chunk
        raw, self.buffer = self.buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self.deadline = time.monotonic() + self.timeout
        wanted = self.send(method, params, session)
        while True:
            message = self._message()
            if message.get("id") == wanted:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_event(self, method: str) -> dict:
        self.deadline = time.monotonic() + self.timeout
        for i, event in enumerate(self.events):
            if event.get("method") == method:
                return self.events.pop(i)
        while True:
            message = self._message()
            if message.get("method") == method:
                return message
            self.events.append(message)


def _record(load: PageLoad, event: dict) -> None:
    method, params = event.get("method"), event.get("params", {})
    if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
        load.errors.append("console." + params["type"] + ": " + " ".join(
            str(a.get("value", a.get("description", ""))) for a in params.get("args", [])))
    elif method == "Runtime.exceptionThrown":
        details = params.get("exceptionDetails", {})
        load.errors.append("uncaught: " + str(details.get("exception", {}).get("description", details.get("text"))))
    elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
        load.errors.append("log: " + params["entry"].get("text", ""))
    elif method == "Network.requestWillBeSent":
        load.requests.append(params.get("request", {}).get("url", ""))


class Page:
    """The loaded page, handed to each action of :func:`load_page`."""

    def __init__(self, pipe: _Pipe, session: str, load: PageLoad):
        self.pipe, self.session, self.load = pipe, session, load

    def evaluate(self, expression: str):
        """The value of a JavaScript expression (JSON-able), awaited if a promise."""
        result = self.pipe.call("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                     "awaitPromise": True}, session=self.session)
        return result.get("result", {}).get("value")

    def mouse(self, x: float, y: float) -> None:
        """Move the mouse to (x, y) px of the viewport."""
        self.pipe.call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y}, session=self.session)


def load_page(url: str, *, ready: str = "document.readyState === 'complete'", actions=(), width: int = 1400,
              height: int = 1300, timeout: float = 30.0, settle: float = 0.2) -> PageLoad:
    """Load ``url`` in headless Chromium, wait until the JavaScript ``ready`` is true, take a screenshot; then
    run each of ``actions`` and take another after each (``ready`` again, ``settle``).

    An action is a JavaScript expression, or a callable given the :class:`Page` (the screenshots so far in
    ``page.load.screenshots``); what it gives is kept in ``results``.

    ``ready`` is polled every 50 ms after the load event (up to ``timeout`` s; ``ready`` of the result says
    whether it became true); ``settle`` s later the screenshot is taken and the console events so far are
    read. Each answer of the browser is waited for ``timeout`` s at most.
    """
    browser = find_chromium()
    if browser is None:
        raise FileNotFoundError(f"no Chromium on PATH (tried {', '.join(BROWSERS)})")
    to_browser_r, to_browser_w = os.pipe()
    from_browser_r, from_browser_w = os.pipe()
    # the browser's ends at 10 or above, so that moving them onto 3 and 4 in the child overwrites neither
    high_r, high_w = fcntl.fcntl(to_browser_r, fcntl.F_DUPFD_CLOEXEC, 10), fcntl.fcntl(from_browser_w,
                                                                                      fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(to_browser_r)
    os.close(from_browser_w)

    def onto_3_and_4():
        os.dup2(high_r, 3)
        os.dup2(high_w, 4)

    profile = tempfile.mkdtemp(prefix="railmc-chromium-")
    args = [browser, "--headless", "--remote-debugging-pipe", "--disable-gpu", "--no-first-run",
            "--no-default-browser-check", "--disable-extensions", "--hide-scrollbars", f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            # the page is a file of the test's own: no sandbox (which refuses root, and needs user namespaces a CI
            # container often lacks), and no /dev/shm (small in containers)
            "--no-sandbox", "--disable-dev-shm-usage"]
    proc = subprocess.Popen(args + ["about:blank"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=onto_3_and_4, pass_fds=(3, 4))
    os.close(high_r)
    os.close(high_w)
    pipe = _Pipe(to_browser_w, from_browser_r, timeout)
    load = PageLoad()
    try:
        target = pipe.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = pipe.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page", "Network"):
            pipe.call(f"{domain}.enable", session=session)
        pipe.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height, "deviceScaleFactor": 1,
                                                         "mobile": False}, session=session)
        pipe.call("Page.navigate", {"url": url}, session=session)
        pipe.wait_event("Page.loadEventFired")
        give_up = time.monotonic() + timeout

        def wait_and_shoot() -> bool:
            became = False
            while time.monotonic() < give_up:
                result = pipe.call("Runtime.evaluate", {"expression": f"Boolean({ready})", "returnByValue": True},
                                   session=session)
                if result.get("result", {}).get("value") is True:
                    became = True
                    break
                time.sleep(0.05)
            time.sleep(settle)
            shot = pipe.call("Page.captureScreenshot", {"format": "png"}, session=session)
            load.screenshots.append(base64.b64decode(shot["data"]))
            return became

        load.ready = wait_and_shoot()
        page = Page(pipe, session, load)
        for action in actions:
            load.results.append(page.evaluate(action) if isinstance(action, str) else action(page))
            load.ready = wait_and_shoot() and load.ready
        for event in pipe.events:
            _record(load, event)
        try:
            pipe.call("Browser.close")
        except (ConnectionError, TimeoutError, RuntimeError):
            pass
    finally:
        os.close(to_browser_w)
        os.close(from_browser_r)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)
    return load


def file_url(path) -> str:
    return Path(path).resolve().as_uri()
