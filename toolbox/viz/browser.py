"""Open a page in headless Chromium and report what it did (for tests and benchmarks).

The browser is driven over the Chrome DevTools protocol on ``--remote-debugging-pipe``
(JSON messages separated by NUL bytes on file descriptors 3 and 4), with the standard
library only.  :func:`open_page` returns a screenshot, the console messages, uncaught
exceptions, every URL the page requested, and the time the page took to load and to
become ready.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toolbox.errors import HybridError

__all__ = ["BrowserNotFoundError", "PageReport", "find_chromium", "open_page", "CHROMIUM_FLAGS"]

#: flags under which headless Chromium renders WebGL on a machine without a GPU, and does
#: no background networking of its own
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                  "--enable-unsafe-swiftshader", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run",
                  "--disable-default-apps", "--mute-audio", "--hide-scrollbars")

_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")


class BrowserNotFoundError(HybridError, FileNotFoundError):
    """No Chromium executable was found; the message says how to install one."""


class BrowserError(HybridError, RuntimeError):
    """The browser exited or did not answer in time."""


def find_chromium() -> str:
    """Path of a Chromium (or Chrome) executable: ``$HMPC_CHROMIUM`` or the first of the
    usual names on ``PATH``.

    Raises
    ------
    BrowserNotFoundError
        When none is found.
    """
    env = os.environ.get("HMPC_CHROMIUM")
    if env:
        if shutil.which(env):
            return shutil.which(env)
        raise BrowserNotFoundError(f"HMPC_CHROMIUM={env!r} is not an executable")
    for name in _NAMES:
        found = shutil.which(name)
        if found:
            return found
    raise BrowserNotFoundError("no Chromium found on PATH (tried " + ", ".join(_NAMES) +
                               "); install it, e.g. `apt-get install -y chromium`, or set "
                               "HMPC_CHROMIUM to its path")


@dataclass(frozen=True)
class PageReport:
    """What a page did in the browser.

    Attributes
    ----------
    screenshot : bytes
        PNG of the viewport once the page was ready.
    console : list of (str, str)
        Console messages and log entries, as (level, text).
    errors : list of str
        Uncaught exceptions, ``console.error`` calls and error log entries.
    requests : list of str
        Every URL the page requested (the page itself included).
    load_s : float
        Wall time from navigation to the load event, s.
    ready_s : float
        Wall time from navigation until ``ready`` held and two frames were drawn, s.
    value : Any
        Value of the ``evaluate`` expression, if one was given.
    """

    screenshot: bytes
    console: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    requests: list = field(default_factory=list)
    load_s: float = float("nan")
    ready_s: float = float("nan")
    value: Any = None


class _Pipe:
    """Requests and events over the DevTools pipe."""

    def __init__(self, proc: subprocess.Popen, write_fd: int, read_fd: int) -> None:
        self.proc, self._w = proc, write_fd
        self._id = 0
        self._messages: queue.Queue = queue.Queue()
        self.events: list[dict] = []
        self._reader = threading.Thread(target=self._read, args=(read_fd,), daemon=True)
        self._reader.start()

    def _read(self, fd: int) -> None:
        buf = b""
        with os.fdopen(fd, "rb", buffering=0) as f:
            while True:
                chunk = f.read(1 << 16)
                if not chunk:
                    self._messages.put(None)
                    return
                buf += chunk
                *done, buf = buf.split(b"\0")
                for raw in done:
                    self._messages.put(json.loads(raw))

    def _next(self, deadline: float) -> dict:
        try:
            msg = self._messages.get(timeout=max(deadline - time.monotonic(), 0.01))
        except queue.Empty:
            raise BrowserError("Chromium did not answer in time") from None
        if msg is None:
            raise BrowserError(f"Chromium exited (code {self.proc.poll()})")
        return msg

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        try:
            os.write(self._w, json.dumps(msg).encode() + b"\0")
        except OSError:  # the browser closed its end
            raise BrowserError(f"Chromium exited (code {self.proc.poll()})") from None
        deadline = time.monotonic() + timeout
        while True:
            reply = self._next(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, timeout: float) -> dict:
        for ev in self.events:
            if ev.get("method") == method:
                return ev
        deadline = time.monotonic() + timeout
        while True:
            ev = self._next(deadline)
            self.events.append(ev)
            if ev.get("method") == method:
                return ev


# Moves the DevTools pipe ends to fds 3 and 4 in a fresh process, then becomes the
# browser (a preexec_fn would do it in the forked child, which is unsafe with threads; a
# POSIX shell cannot name descriptors above 9).
_MOVE_FDS = ("import os, sys; a, b = int(sys.argv[1]), int(sys.argv[2]); os.dup2(a, 3); "
             "os.dup2(b, 4); os.close(a); os.close(b); os.execv(sys.argv[3], sys.argv[3:])")


def _launch(exe: str, width: int, height: int, profile: str):
    to_chrome_r, to_chrome_w = os.pipe()
    from_chrome_r, from_chrome_w = os.pipe()
    # copies above 10, so that moving one onto 3 or 4 cannot overwrite the other
    a = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD_CLOEXEC, 10)
    b = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD_CLOEXEC, 10)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", _MOVE_FDS, str(a), str(b), exe, *CHROMIUM_FLAGS,
             "--remote-debugging-pipe", f"--user-data-dir={profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(a, b))
    finally:
        for fd in (a, b, to_chrome_r, from_chrome_w):
            os.close(fd)
    return proc, _Pipe(proc, to_chrome_w, from_chrome_r)


_TWO_FRAMES = ("new Promise(r => requestAnimationFrame(() => requestAnimationFrame("
               "() => r(true))))")


def open_page(page: str | Path, *, width: int = 1024, height: int = 768, ready: str = "true",
              evaluate: str | None = None, timeout: float = 60.0) -> PageReport:
    """Load ``page`` (a file path or URL) in headless Chromium and report on it.

    Parameters
    ----------
    page : str or pathlib.Path
        An HTML file or a URL.
    width, height : int
        Viewport size, pixels.
    ready : str
        JavaScript expression polled after the load event until it is true (e.g. that
        the scene is built); the screenshot is taken two frames later.
    evaluate : str, optional
        JavaScript expression evaluated once the page is ready (a promise is awaited);
        its JSON value is returned in ``PageReport.value``, and the screenshot is taken
        two frames after it (so it may e.g. seek an animation).
    timeout : float
        Limit for the whole visit, s.

    Raises
    ------
    BrowserNotFoundError
        Without Chromium.
    BrowserError
        When the browser exits or the page does not get ready within ``timeout``.
    """
    exe = find_chromium()
    url = page if isinstance(page, str) and "://" in page else Path(page).resolve().as_uri()
    with tempfile.TemporaryDirectory(prefix="hmpc-chromium-") as profile:
        proc, pipe = _launch(exe, width, height, profile)
        try:
            return _visit(pipe, url, width, height, ready, evaluate, timeout)
        finally:
            try:
                pipe.call("Browser.close", timeout=5.0)
            except BrowserError:
                pass
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            os.close(pipe._w)


def _visit(pipe: _Pipe, url: str, width: int, height: int, ready: str,
           evaluate: str | None, timeout: float) -> PageReport:
    target = pipe.call("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = pipe.call("Target.attachToTarget", {"targetId": target,
                                                  "flatten": True})["sessionId"]
    for domain in ("Page", "Runtime", "Log", "Network"):
        pipe.call(f"{domain}.enable", session=session)
    pipe.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                     "deviceScaleFactor": 1,
                                                     "mobile": False}, session=session)
    pipe.events.clear()
    t0 = time.monotonic()
    deadline = t0 + timeout
    pipe.call("Page.navigate", {"url": url}, session=session)
    pipe.wait_event("Page.loadEventFired", timeout)
    load_s = time.monotonic() - t0
    while True:
        res = pipe.call("Runtime.evaluate", {"expression": f"Boolean({ready})",
                                             "returnByValue": True}, session=session)
        if res.get("result", {}).get("value") is True:
            break
        if time.monotonic() > deadline:
            raise BrowserError(f"page not ready within {timeout} s: {ready}")
        time.sleep(0.05)
    pipe.call("Runtime.evaluate", {"expression": _TWO_FRAMES, "awaitPromise": True},
              session=session)
    ready_s = time.monotonic() - t0
    value = None
    if evaluate is not None:
        res = pipe.call("Runtime.evaluate", {"expression": evaluate, "returnByValue": True,
                                             "awaitPromise": True}, session=session)
        value = res.get("result", {}).get("value")
        pipe.call("Runtime.evaluate", {"expression": _TWO_FRAMES, "awaitPromise": True},
                  session=session)
    shot = pipe.call("Page.captureScreenshot", {"format": "png"}, session=session)
    return _report(pipe.events, base64.b64decode(shot["data"]), load_s, ready_s, value)


def _report(events: list[dict], png: bytes, load_s: float, ready_s: float,
            value: Any) -> PageReport:
    console, errors, requests = [], [], []
    for ev in events:
        method, p = ev.get("method"), ev.get("params", {})
        if method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            console.append((p["type"], text))
            if p["type"] in ("error", "assert"):
                errors.append(f"console.{p['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            errors.append("uncaught: " + d.get("exception", {}).get("description",
                                                                     d.get("text", "")))
        elif method == "Log.entryAdded":
            e = p["entry"]
            console.append((e["level"], e["text"]))
            if e["level"] == "error":
                errors.append(f"log: {e['text']} ({e.get('url', '')})")
        elif method == "Network.requestWillBeSent":
            requests.append(p["request"]["url"])
    return PageReport(png, console, errors, requests, load_s, ready_s, value)
