"""A headless Chromium loads the web viewer served by the rerun_recorder node (serve mode),
connects to its gRPC server and renders; the screenshot is kept for a person to look at.

Chromium's one-shot ``--screenshot`` fires at the page's load event, before the viewer's Wasm
has compiled (the picture is "Loading Application Bundle..."; ``--virtual-time-budget`` does not
wait for Wasm compilation), so the same flags are used over the DevTools protocol on a pipe
(``--remote-debugging-pipe``): navigate, wait for the viewer to start and connect, screenshot.
"""

import base64
import json
import os
import select
import shutil
import subprocess
import time

import psutil
import pytest
from conftest import REPO
from rerunscene import make_config, publish_everything
from rosproc import NodeProcess, free_port

CHROMIUM = "/usr/bin/chromium"
#: Where the last screenshot is copied (for a person to look at).
SCREENSHOT_COPY = os.path.join(REPO, "out", "rerun_web_viewer.png")


@pytest.fixture(scope="session")
def chromium():
    """Debian's chromium, installed with apt by tools/install_chromium.sh if missing."""
    if not os.path.exists(CHROMIUM):
        r = subprocess.run(["bash", os.path.join(REPO, "tools", "install_chromium.sh")],
                           capture_output=True, text=True, timeout=1500)
        if r.returncode == 3:
            pytest.skip(f"chromium not installable here: {r.stderr.strip()}")
        assert r.returncode == 0, r.stderr
    return CHROMIUM


class Chromium:
    """Headless Chromium driven over the DevTools protocol on fds 3/4 (NUL-separated JSON)."""

    def __init__(self, exe, user_data_dir):
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def fds():
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)
        self.proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={user_data_dir}", "--window-size=1280,800",
             "--remote-debugging-pipe", "about:blank"],
            pass_fds=(3, 4), preexec_fn=fds, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf = b""
        self._id = 0
        self.console = []
        self.session = None

    def _recv(self, timeout_s):
        deadline = time.monotonic() + timeout_s
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                return None
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                return None
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        m = json.loads(msg)
        if m.get("method") == "Runtime.consoleAPICalled":
            self.console.append(" ".join(str(a.get("value", a.get("description", "")))
                                         for a in m["params"].get("args", [])))
        elif m.get("method") == "Log.entryAdded":
            self.console.append(m["params"]["entry"].get("text", ""))
        return m

    def call(self, method, params=None, timeout_s=30.0):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if self.session and not method.startswith("Target."):
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self._recv(deadline - time.monotonic())
            if m is not None and m.get("id") == self._id:
                assert "error" not in m, m
                return m["result"]
        raise TimeoutError(method)

    def open(self, url):
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget",
                                 {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": 1280, "height": 800, "deviceScaleFactor": 1, "mobile": False})
        self.call("Page.navigate", {"url": url})

    def pump(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._recv(min(0.2, max(0.0, deadline - time.monotonic())))

    def evaluate(self, expression):
        return self.call("Runtime.evaluate", {"expression": expression,
                                              "returnByValue": True})["result"].get("value")

    def screenshot(self, path):
        data = self.call("Page.captureScreenshot", {"format": "png"}, timeout_s=60.0)["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))

    def close(self):
        try:
            self.call("Browser.close", timeout_s=5.0)
        except (TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            self.proc.wait(timeout=5)
        os.close(self._w)
        os.close(self._r)


def grpc_clients(pid, port):
    """Established TCP connections to ``port`` held by process ``pid`` (the gRPC server)."""
    try:
        conns = psutil.Process(pid).net_connections(kind="tcp")
    except psutil.NoSuchProcess:
        return []
    return [c for c in conns if c.status == psutil.CONN_ESTABLISHED and c.laddr.port == port]


def test_web_viewer_loads_connects_and_renders(chromium, ros, tmp_path):
    from PIL import Image

    grpc_port, web_port = free_port(), free_port()
    path = make_config(tmp_path, mode="serve", grpc_port=grpc_port, web_port=web_port)
    proc = NodeProcess("rerun_recorder", path)
    browser = None
    try:
        assert proc.wait_for_output("web viewer http://127.0.0.1", 30.0), proc.output()
        url = proc.output().split("web viewer ", 1)[1].split(",", 1)[0].split()[0]
        assert url.startswith(f"http://127.0.0.1:{web_port}/?url=")
        publish_everything(ros, proc)

        browser = Chromium(chromium, str(tmp_path / "chromium-profile"))
        browser.open(url)
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and not (
                any("Wasm loaded" in line for line in browser.console)
                and grpc_clients(proc.pid, grpc_port)):
            browser.pump(1.0)
        assert any("Wasm loaded" in line for line in browser.console), browser.console[-20:]
        assert grpc_clients(proc.pid, grpc_port), "the web viewer never connected to gRPC"
        browser.pump(10.0)  # let it receive the recording and draw a few frames
        page = browser.evaluate("JSON.stringify({title: document.title, "
                                "canvases: document.querySelectorAll('canvas').length})")
        page = json.loads(page)
        assert page["title"] == "Rerun Viewer" and page["canvases"] >= 1, page
        shot = tmp_path / "rerun_web_viewer.png"
        browser.screenshot(str(shot))
        os.makedirs(os.path.dirname(SCREENSHOT_COPY), exist_ok=True)
        shutil.copy(shot, SCREENSHOT_COPY)
        img = Image.open(shot).convert("RGB")
        assert img.size == (1280, 800)
        # A rendered viewer (globe, labels, plots) has many colours; the loading screen has few.
        colours = img.getcolors(maxcolors=1 << 20)
        assert colours is None or len(colours) > 200, len(colours)
        renderer = [x for x in browser.console if "Renderer:" in x or "adapter" in x.lower()]
        print(f"screenshot: {SCREENSHOT_COPY}; {renderer[:2]}")
    finally:
        if browser is not None:
            browser.close()
        code = proc.stop()
    assert code == 0, proc.output()
