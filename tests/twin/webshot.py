"""Screenshot a web page with headless Chromium (Debian ``chromium``), for the Rerun web-viewer test.

``chromium --headless --screenshot --virtual-time-budget=25000`` returns within about two wall seconds:
the budget is virtual time, which races ahead while Rerun's WebAssembly viewer compiles, so the shot
shows "Loading Application Bundle... 100 %". Headless Chromium also quits when that budget is spent, even
when driven over the DevTools protocol. So the page is driven over the DevTools protocol without the
budget: open it, wait real seconds, capture. The other flags give a software-rendered WebGL context in a
container without a GPU (SwiftShader) and keep the browser off the network.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

from websockets.sync.client import connect

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run"]


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def screenshot(url: str, png: Path, profile: Path, *, wait_s: float = 25.0, size=(1600, 900),
               ready=None, every_s: float = 5.0) -> Path:
    """Open ``url``, wait ``wait_s`` (or, with ``ready(png_bytes)``, until it says the page is drawn, at most
    ``wait_s``), write the screenshot to ``png``."""
    exe = chromium()
    assert exe, "chromium is not installed"
    profile.mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen([exe, *FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                             "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        port_file = profile / "DevToolsActivePort"
        end = time.monotonic() + 30
        while not port_file.is_file() or not port_file.read_text().strip():
            assert time.monotonic() < end and proc.poll() is None, "chromium did not start"
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        ws_url = None
        end = time.monotonic() + 15
        while ws_url is None:
            assert time.monotonic() < end and proc.poll() is None, "chromium has no page"
            pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
            ws_url = next((p["webSocketDebuggerUrl"] for p in pages if p.get("type") == "page"), None)
            if ws_url is None:
                req = urllib.request.Request(f"http://127.0.0.1:{port}/json/new?about:blank", method="PUT")
                urllib.request.urlopen(req, timeout=10).read()
        with connect(ws_url, max_size=None, open_timeout=10) as ws:
            ids = iter(range(1, 1_000_000))

            def cdp(method: str, **params):
                mid = next(ids)
                ws.send(json.dumps({"id": mid, "method": method, "params": params}))
                while True:
                    msg = json.loads(ws.recv(timeout=60))
                    if msg.get("id") == mid:
                        assert "error" not in msg, msg
                        return msg.get("result", {})

            cdp("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1, mobile=False)
            cdp("Page.navigate", url=url)
            end = time.monotonic() + wait_s
            while True:
                time.sleep(every_s if ready is not None else wait_s)
                shot = base64.b64decode(cdp("Page.captureScreenshot", format="png")["data"])
                if ready is None or ready(shot) or time.monotonic() > end:
                    break
        png.write_bytes(shot)
        return png
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
