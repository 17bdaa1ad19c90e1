"""Headless Chromium for the browser tests (the replay viewer, the live play page)."""

from __future__ import annotations

import base64
import io
import json
import os
import select
import shutil
import subprocess
import tempfile
import time

import numpy as np

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars")
#: Seconds to wait for one answer from the browser before the test fails.
BROWSER_TIMEOUT_S = 30.0
VIEWPORT = (900, 500)


def chromium_binary() -> str | None:
    return os.environ.get("ATLATL_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """Headless Chromium driven over the DevTools protocol on a pipe (stdlib only).

    ``--remote-debugging-pipe`` makes Chromium read commands on fd 3 and write replies on fd 4,
    NUL-terminated JSON. Key presses and clicks go through ``Input.dispatch*Event``: the page
    receives them as trusted input, the way a user's keyboard and mouse reach it.
    """

    KEY_CODES = {"ArrowRight": 39, "ArrowLeft": 37, "Home": 36, "End": 35, " ": 32, "s": 83, "n": 78, "r": 82}
    SHIFT = 8  # the protocol's modifier bit for shift

    def __init__(self, binary: str):
        self.profile = tempfile.mkdtemp(prefix="atlatl-chromium-")
        child_in, self._out = os.pipe()
        self._in, child_out = os.pipe()

        def wire():  # runs in the child before exec
            os.dup2(child_in, 3)
            os.dup2(child_out, 4)

        self.proc = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, "--remote-debugging-pipe", f"--user-data-dir={self.profile}",
             "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(3, 4), preexec_fn=wire)
        os.close(child_in)
        os.close(child_out)
        self._buffer = b""
        self._id = 0
        self._pending: list[dict] = []
        self.session = None

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("chromium did not answer")
            if select.select([self._in], [], [], left)[0]:
                chunk = os.read(self._in, 1 << 16)
                if not chunk:
                    raise EOFError("chromium closed the pipe")
                self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method: str, params: dict | None = None, browser_level: bool = False) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params or {}}
        if self.session and not browser_level:
            message["sessionId"] = self.session
        os.write(self._out, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + BROWSER_TIMEOUT_S
        while True:
            reply = self._message(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._pending.append(reply)

    def wait_for(self, event: str) -> dict:
        for k, message in enumerate(self._pending):
            if message.get("method") == event:
                return self._pending.pop(k)
        deadline = time.monotonic() + BROWSER_TIMEOUT_S
        while True:
            message = self._message(deadline)
            if message.get("method") == event:
                return message
            self._pending.append(message)

    def open(self, url: str, viewport: tuple[int, int] = VIEWPORT) -> None:
        target = self.send("Target.createTarget", {"url": "about:blank"}, browser_level=True)["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True},
                                 browser_level=True)["sessionId"]
        self.send("Page.enable")
        self.send("Emulation.setDeviceMetricsOverride", {"width": viewport[0], "height": viewport[1],
                                                         "deviceScaleFactor": 1, "mobile": False})
        self.send("Page.navigate", {"url": url})
        self.wait_for("Page.loadEventFired")

    def js(self, expression: str):
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def text(self, element_id: str) -> str:
        return self.js(f"document.getElementById({json.dumps(element_id)}).textContent")

    def step(self) -> int:
        return int(self.js("document.body.dataset.step"))

    def press(self, key: str, shift: bool = False) -> None:
        code = self.KEY_CODES[key]
        name = "Space" if key == " " else f"Key{key.upper()}" if len(key) == 1 else key
        fields = {"key": key, "code": name, "windowsVirtualKeyCode": code,
                  "nativeVirtualKeyCode": code, "modifiers": self.SHIFT if shift else 0}
        self.send("Input.dispatchKeyEvent", {"type": "rawKeyDown", **fields})
        if len(key) == 1:
            self.send("Input.dispatchKeyEvent", {"type": "char", "text": key, **fields})
        self.send("Input.dispatchKeyEvent", {"type": "keyUp", **fields})

    def rect(self, selector: str) -> dict:
        x, y, w, h = self.js(f"(function () {{ const r = document.querySelector({json.dumps(selector)})"
                             ".getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()")
        return {"x": x, "y": y, "width": w, "height": h}

    def click(self, selector: str, across: float = 0.5) -> None:
        """Click ``selector`` at the fraction ``across`` of its width, half way down."""
        r = self.rect(selector)
        x, y = r["x"] + r["width"] * across, r["y"] + r["height"] / 2
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left",
                                                   "clickCount": 1})

    def screenshot(self, clip: dict | None = None) -> np.ndarray:
        from PIL import Image

        params = {"format": "png"}
        if clip is not None:
            params["clip"] = {**clip, "scale": 1}
        png = base64.b64decode(self.send("Page.captureScreenshot", params)["data"])
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def close(self) -> None:
        try:
            self.send("Browser.close", browser_level=True)
        except (OSError, EOFError, TimeoutError, RuntimeError):
            pass
        try:
            self.proc.wait(timeout=BROWSER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._in)
        os.close(self._out)
        shutil.rmtree(self.profile, ignore_errors=True)


#: The window sizes the pages' layout is checked at: a small window and a large screen.
WINDOW_SIZES = ((640, 400), (1600, 1000))
#: Where the layout checks save their screenshots (``NAME-WxH.png``), when set.
SCREENSHOTS_ENV = "ATLATL_SCREENSHOTS"


def check_page_layout(b: Browser, open_page, name: str, expected_key: list[str]) -> dict:
    """Open the page (``open_page(viewport)``) at each of :data:`WINDOW_SIZES` and check what a
    person sees there (the screenshots in docs/ are these, ``ATLATL_SCREENSHOTS=docs``): the whole board and the controls inside the window, the board larger
    in the larger window, the key beside or below the board (not over it) with every item of
    ``expected_key``, and the status line printed once (not again inside the board). Saves
    the screenshots under ``$ATLATL_SCREENSHOTS`` when that is set. Returns the board's width
    at each size."""
    from PIL import Image

    widths = {}
    for width, height in WINDOW_SIZES:
        open_page((width, height))
        board, key, controls = b.rect("#board"), b.rect("#key"), b.rect("#controls")
        for what, r in (("board", board), ("controls", controls)):
            assert r["x"] >= 0 and r["x"] + r["width"] <= width + 0.5, f"{what} overflows a {width} px window"
            assert r["y"] + r["height"] <= height + 0.5, f"{what} is below the fold of a {width} x {height} window"
        beside = key["x"] >= board["x"] + board["width"] - 0.5
        below = key["y"] >= board["y"] + board["height"] - 0.5
        assert beside or below, "the key overlaps the board"
        items = b.js("Array.from(document.querySelectorAll('#key li span')).map(function (s) { return s.textContent; })")
        missing = [item for item in expected_key if item not in items]
        assert not missing, f"the key lacks {missing}"
        assert b.js("document.querySelectorAll('#key li svg *').length") > 2 * len(items)  # each item is drawn
        assert "phase" not in b.js("document.getElementById('board').textContent")
        picture = b.screenshot()
        assert picture.std() > 20
        widths[(width, height)] = board["width"]
        folder = os.environ.get(SCREENSHOTS_ENV)
        if folder:
            shot = Image.fromarray(picture).quantize(colors=256, method=Image.Quantize.FASTOCTREE)  # a quarter the bytes
            shot.save(os.path.join(folder, f"{name}-{width}x{height}.png"), optimize=True)
    small, large = (widths[size] for size in WINDOW_SIZES)
    assert large > 1.5 * small, f"the board does not scale with the window ({small:.0f} px, then {large:.0f} px)"
    return widths
