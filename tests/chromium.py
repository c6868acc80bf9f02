"""Open a page in headless Chromium and report what a reader would see (tests only).

The browser is Debian's ``chromium``, driven through its DevTools protocol over
``--remote-debugging-pipe`` (JSON messages ended by a NUL byte on file descriptors 3 and 4),
so no port, no driver and no Python package is needed. :func:`inspect_page` loads one
``file://`` page and returns every image's ``naturalWidth``, every video's metadata, the
console errors, every URL the page requested and a PNG of the first screen.

By hand: ``python tests/chromium.py OUT/report.html`` prints that as JSON (without the PNG,
which it writes to ``first_screen.png`` in the working directory).
"""

from __future__ import annotations

import base64
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--mute-audio",
    "--hide-scrollbars",
)
"""Flags without which Chromium stalls on an offline machine (or opens a sandbox it cannot)."""

VIEWPORT = (1366, 768)
"""The first screen [px]: the commonest laptop resolution."""

TIMEOUT = 120.0
"""Longest wait for one answer of the browser (generous: the machine may be loaded) [s]."""

STATE_JS = """
(async () => {
  const settle = v => v.readyState >= 1 || v.error ? Promise.resolve() : new Promise(done => {
    v.addEventListener('loadedmetadata', done, {once: true});
    v.addEventListener('error', done, {once: true});
  });
  await Promise.all([...document.images].map(i => i.decode().catch(() => null)));
  await Promise.all([...document.querySelectorAll('video')].map(settle));
  const table = document.querySelector('table');
  const box = table ? table.getBoundingClientRect() : null;
  return {
    images: [...document.images].map(i => ({src: i.getAttribute('src'),
                                             naturalWidth: i.naturalWidth})),
    videos: [...document.querySelectorAll('video')].map(v => ({
      src: v.getAttribute('src'), poster: v.getAttribute('poster'),
      duration: Number.isFinite(v.duration) ? v.duration : null,
      readyState: v.readyState, error: v.error ? v.error.code : null,
      videoWidth: v.videoWidth})),
    first_table: box && {top: box.top, left: box.left, width: box.width, height: box.height,
                         heading: (table.previousElementSibling || {}).textContent || ''},
    links: [...document.querySelectorAll('a[href]')].map(a => a.getAttribute('href')),
    text: document.body.innerText,
    page_width: document.documentElement.scrollWidth,
    viewport: [window.innerWidth, window.innerHeight],
    title: document.title,
    marks: [...document.querySelectorAll('svg.mark')].map(m => {
      const b = m.getBoundingClientRect();
      return {label: m.getAttribute('aria-label'), width: b.width, height: b.height};
    }),
  };
})()
"""
"""Page state once every image is decoded and every video has its metadata (or failed)."""


def find_chromium() -> str | None:
    """The Chromium executable on PATH (Debian: ``chromium``), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    """One headless Chromium with a fresh profile, spoken to over the DevTools pipe."""

    def __init__(self, executable: str):
        self._profile = tempfile.mkdtemp(prefix="slfm-chromium-")
        to_browser, self._out = os.pipe()
        self._in, from_browser = os.pipe()
        self._log = open(Path(self._profile) / "stderr.log", "wb")  # noqa: SIM115
        # The pipes arrive as stdin and stdout; the shell moves them to fds 3 and 4, where
        # --remote-debugging-pipe reads commands and writes answers.
        self._proc = subprocess.Popen(
            [
                "/bin/sh",
                "-c",
                'exec "$0" "$@" 3<&0 4>&1 </dev/null >&2',
                executable,
                *FLAGS,
                f"--user-data-dir={self._profile}",
                "--remote-debugging-pipe",
                "about:blank",
            ],
            stdin=to_browser,
            stdout=from_browser,
            stderr=self._log,
        )
        os.close(to_browser)
        os.close(from_browser)
        self._next = 0
        self._answers: dict[int, dict] = {}
        self._events: queue.Queue = queue.Queue()
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        buffer = b""
        with os.fdopen(self._in, "rb", buffering=0) as pipe:
            while chunk := pipe.read(1 << 16):
                buffer += chunk
                *messages, buffer = buffer.split(b"\0")
                for raw in messages:
                    message = json.loads(raw)
                    if "id" in message:
                        with self._cond:
                            self._answers[message["id"]] = message
                            self._cond.notify_all()
                    else:
                        self._events.put(message)
        with self._cond:
            self._answers[-1] = {}
            self._cond.notify_all()

    def send(self, method: str, session: str | None = None, **params: Any) -> dict:
        """One DevTools command; its result, or RuntimeError with the browser's error."""
        self._next += 1
        ident = self._next
        message = {"id": ident, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._out, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + TIMEOUT
        with self._cond:
            while ident not in self._answers:
                if -1 in self._answers:
                    raise RuntimeError(f"chromium exited during {method}: {self.stderr()}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"chromium did not answer {method} in {TIMEOUT:g} s")
                self._cond.wait(left)
            answer = self._answers.pop(ident)
        if "error" in answer:
            raise RuntimeError(f"{method}: {answer['error']}")
        return answer["result"]

    def wait_event(self, method: str, events: list[dict]) -> None:
        """Wait for the event ``method``, appending it and every event before it to ``events``."""
        deadline = time.monotonic() + TIMEOUT
        while True:
            try:
                event = self._events.get(timeout=max(deadline - time.monotonic(), 0.0))
            except queue.Empty:
                raise TimeoutError(f"no {method} from chromium in {TIMEOUT:g} s") from None
            events.append(event)
            if event["method"] == method:
                return

    def drain(self, events: list[dict]) -> None:
        """Append the events received so far to ``events``."""
        while not self._events.empty():
            events.append(self._events.get())

    def stderr(self) -> str:
        """The browser's log so far (last 2000 characters)."""
        self._log.flush()
        return (Path(self._profile) / "stderr.log").read_text(errors="replace")[-2000:]

    def close(self) -> None:
        """Ask the browser to quit, then kill it if it does not; remove the profile."""
        try:
            self.send("Browser.close")
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        os.close(self._out)
        self._log.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _console_errors(events: list[dict]) -> list[str]:
    """Console errors, uncaught exceptions and failed loads among the page's events."""
    errors = []
    for e in events:
        p = e.get("params", {})
        if e["method"] == "Runtime.consoleAPICalled" and p["type"] in ("error", "assert"):
            errors.append(
                " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            )
        elif e["method"] == "Runtime.exceptionThrown":
            errors.append(p["exceptionDetails"].get("text", "exception"))
        elif e["method"] == "Log.entryAdded" and p["entry"]["level"] == "error":
            errors.append(f"{p['entry']['text']} ({p['entry'].get('url', '')})")
        elif e["method"] == "Network.loadingFailed":
            errors.append(f"request failed: {p.get('errorText')}")
    return errors


def inspect_page(browser: Browser, page: Path) -> dict[str, Any]:
    """Load ``page`` in a new tab of ``browser`` and return what it shows.

    Returns:
        ``images`` (src, naturalWidth), ``videos`` (src, poster, duration [s] or None,
        readyState, error), ``links`` (every href), ``text`` (what it reads),
        ``first_table`` (its box on the first screen [px] and the heading before it),
        ``page_width`` and ``viewport`` [px], ``marks`` (each verdict mark's label and
        box [px]), ``console_errors``, ``requests`` (every URL
        the page asked for) and ``screenshot`` (PNG bytes of the first screen).
    """
    url = Path(page).resolve().as_uri()
    target = browser.send("Target.createTarget", url="about:blank")["targetId"]
    session = browser.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
    try:
        for domain in ("Page", "Runtime", "Log", "Network"):
            browser.send(f"{domain}.enable", session)
        width, height = VIEWPORT
        browser.send(
            "Emulation.setDeviceMetricsOverride",
            session,
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        events: list[dict] = []
        browser.send("Page.navigate", session, url=url)
        browser.wait_event("Page.loadEventFired", events)
        state = browser.send(
            "Runtime.evaluate", session, expression=STATE_JS, awaitPromise=True, returnByValue=True
        )
        if "exceptionDetails" in state:
            raise RuntimeError(f"page state: {state['exceptionDetails']}")
        shot = browser.send("Page.captureScreenshot", session, format="png")
        browser.drain(events)
    finally:
        browser.send("Target.closeTarget", targetId=target)
    result = state["result"]["value"]
    result["console_errors"] = _console_errors([e for e in events if e.get("sessionId") == session])
    result["requests"] = [
        e["params"]["request"]["url"]
        for e in events
        if e["method"] == "Network.requestWillBeSent" and e.get("sessionId") == session
    ]
    result["screenshot"] = base64.b64decode(shot["data"])
    return result


def main(argv: list[str]) -> int:
    """``python tests/chromium.py PAGE.html``: print what the page shows, as JSON."""
    executable = find_chromium()
    if executable is None:
        print("no chromium on PATH (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    with Browser(executable) as browser:
        result = inspect_page(browser, Path(argv[0]))
    Path("first_screen.png").write_bytes(result.pop("screenshot"))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
