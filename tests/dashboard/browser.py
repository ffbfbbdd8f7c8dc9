"""A headless Chromium driven over the Chrome DevTools protocol (a websocket; no driver binary, nothing
downloaded): enough to sign in, fill forms, wait for the page to change and take screenshots.

``Browser.find()`` is the binary: ``$TEACHD_CHROMIUM``, else ``chromium`` or ``chromium-browser`` or
``google-chrome`` on PATH; None when there is none (the tests then skip, saying so).
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import shutil
import subprocess
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import httpx
from websockets.sync.client import connect


class Browser:
    def __init__(self, binary: str, width: int = 1280, height: int = 900):
        self._profile = tempfile.mkdtemp(prefix="teachd-chromium-")
        self._process = subprocess.Popen(
            [binary, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-extensions",
             "--disable-background-networking", "--remote-debugging-port=0", f"--user-data-dir={self._profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self._profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            if time.monotonic() > deadline or self._process.poll() is not None:
                self.close()
                raise RuntimeError("chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        targets = httpx.get(f"http://127.0.0.1:{port}/json/list", timeout=10).json()
        page = next(t for t in targets if t["type"] == "page")
        self._stack = ExitStack()
        self._ws = self._stack.enter_context(connect(page["webSocketDebuggerUrl"], max_size=64 * 1024 * 1024,
                                                     open_timeout=10))
        self._ids = itertools.count(1)
        self.send("Page.enable")
        self.send("Runtime.enable")

    @staticmethod
    def find() -> str | None:
        explicit = os.environ.get("TEACHD_CHROMIUM")
        if explicit:
            return explicit
        return next((found for name in ("chromium", "chromium-browser", "google-chrome")
                     if (found := shutil.which(name))), None)

    def send(self, method: str, **params: Any) -> dict[str, Any]:
        """One protocol command; its result (events in between are dropped)."""
        message_id = next(self._ids)
        self._ws.send(json.dumps({"id": message_id, "method": method, "params": params}))
        while True:
            message = json.loads(self._ws.recv(timeout=60))
            if message.get("id") == message_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})

    def eval(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self.send("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 15.0) -> Any:
        """Poll until the expression is truthy; its value. A timeout says what the page showed."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                value = self.eval(expression)
            except RuntimeError:  # the page is between documents
                value = None
            if value:
                return value
            if time.monotonic() > deadline:
                text = self.eval("document.body ? document.body.innerText.slice(0, 2000) : ''")
                raise AssertionError(f"timed out waiting for {expression!r}; the page at "
                                     f"{self.eval('location.href')} shows:\n{text}")
            time.sleep(0.1)

    def open(self, url: str) -> None:
        self.eval("window.__navigating = true")
        self.send("Page.navigate", url=url)
        self.loaded()

    def loaded(self) -> None:
        """Wait until a new document has loaded (after a navigation or a form's submission)."""
        self.wait_for("!window.__navigating && document.readyState === 'complete'")

    def submit(self, form_selector: str, **fields: str) -> None:
        """Fill a form's fields by name and submit it as a person would (its button); wait for the next page."""
        self.eval("window.__navigating = true")
        self.eval(f"(() => {{ const f = document.querySelector({json.dumps(form_selector)}); "
                  f"for (const [k, v] of Object.entries({json.dumps(fields)})) f.elements[k].value = v; "
                  "f.querySelector('button').click(); })()")
        self.loaded()

    def screenshot(self, path: Path, width: int = 1280, height: int = 900) -> None:
        self.send("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        shot = self.send("Page.captureScreenshot", format="png", captureBeyondViewport=False)
        path.write_bytes(base64.b64decode(shot["data"]))

    def close(self) -> None:
        stack = getattr(self, "_stack", None)
        if stack is not None:
            stack.close()
        if self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait(5)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
