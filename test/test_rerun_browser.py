"""A headless Chromium loads the web viewer served by the rerun_recorder node (serve mode),
connects to its gRPC server and renders; and the first look at the default run's recording
served as a user serves it (`rerun --serve-web`): on sim_time, the satellite, its links and its
shadow drawn, the map over the pass. The screenshots are kept for a person to look at.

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
from rerunscene import (
    ServedRrd,
    blueprint_rows,
    blueprint_views,
    make_config,
    publish_everything,
    short_default_run_config,
)
from rosproc import NodeProcess, free_port

from bellshadow_ros.viz import style
from bellshadow_ros.viz.blueprint import TIMELINE

CHROMIUM = "/usr/bin/chromium"
#: Where the last screenshot is copied (for a person to look at).
SCREENSHOT_COPY = os.path.join(REPO, "out", "rerun_web_viewer.png")
FIRST_LOOK_COPY = os.path.join(REPO, "out", "rerun_first_look.png")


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
        # the page's thread draws the viewer in software: on a loaded machine (two CPU hogs
        # and a graph run beside it) it answered after more than 30 s; bounded as the
        # screenshot is, it returns as soon as the page does
        return self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True},
                         timeout_s=120.0)["result"].get("value")

    def screenshot(self, path):
        data = self.call("Page.captureScreenshot", {"format": "png"}, timeout_s=120.0)["data"]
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


class FirstLookRun:
    """The default run shortened to 120 sim s in the pass (`bellshadow launch`, saving its
    .rrd), started in a network namespace of its own, so that a recorder on the session's
    domain beside it (the web-viewer test's) hears none of it: it waits on sim time, not on
    the CPU, and runs while the web-viewer test does. :meth:`result` waits for it."""

    def __init__(self, tmp):
        import sys

        from netns import LoopbackHost, NetnsError
        self.rrd = str(tmp / "bellshadow.rrd")
        try:
            self.host = LoopbackHost("look")
        except NetnsError as e:
            pytest.fail(f"cannot make a network namespace for the first-look run: {e}")
        self.proc, self.log = self.host.popen(
            [sys.executable, "-m", "bellshadow_ros.cli", "launch",
             short_default_run_config(tmp, REPO)], tmp, tmp / "run.log")

    def result(self, timeout_s=300.0):
        """``(return code, output)`` once the run has ended (a bounded wait)."""
        self.proc.wait(timeout=timeout_s)
        self.log.seek(0)
        return self.proc.returncode, self.log.read()

    def close(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, 2)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, 9)
                self.proc.wait(timeout=10)
        self.log.close()
        self.host.delete()


@pytest.fixture(scope="module")
def first_look_run(tmp_path_factory):
    run = FirstLookRun(tmp_path_factory.mktemp("first_look_run"))
    yield run
    run.close()


def grpc_clients(pid, port):
    """Established TCP connections to ``port`` held by process ``pid`` (the gRPC server)."""
    try:
        conns = psutil.Process(pid).net_connections(kind="tcp")
    except psutil.NoSuchProcess:
        return []
    return [c for c in conns if c.status == psutil.CONN_ESTABLISHED and c.laddr.port == port]


def test_web_viewer_loads_connects_and_renders(first_look_run, chromium, ros, tmp_path):
    """(``first_look_run``: the next test's graph run starts now, beside this one.)"""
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
        page = browser.evaluate("JSON.stringify({title: document.title, "
                                "canvases: document.querySelectorAll('canvas').length})")
        page = json.loads(page)
        assert page["title"] == "Rerun Viewer" and page["canvases"] >= 1, page
        # A rendered viewer (globe, labels, plots) has many colours; the loading screen has few:
        # look until it has received the recording and drawn it, within a bound
        shot = tmp_path / "rerun_web_viewer.png"
        deadline = time.monotonic() + 90.0      # software WebGL on a loaded machine is slow
        while True:
            browser.pump(2.0)
            browser.screenshot(str(shot))
            img = Image.open(shot).convert("RGB")
            colours = img.getcolors(maxcolors=1 << 20)
            if colours is None or len(colours) > 200 or time.monotonic() > deadline:
                break
        os.makedirs(os.path.dirname(SCREENSHOT_COPY), exist_ok=True)
        shutil.copy(shot, SCREENSHOT_COPY)
        assert img.size == (1280, 800)
        assert colours is None or len(colours) > 200, len(colours)
        renderer = [x for x in browser.console if "Renderer:" in x or "adapter" in x.lower()]
        print(f"screenshot: {SCREENSHOT_COPY}; {renderer[:2]}")
    finally:
        if browser is not None:
            browser.close()
        code = proc.stop()
    assert code == 0, proc.output()


def colour_mask(img, rgb, tol):
    """Pixels (bool, h x w) within ``tol`` (RGB distance) of ``rgb``."""
    import numpy as np
    a = np.asarray(img.convert("RGB"), float)
    return np.linalg.norm(a - np.asarray(rgb, float)[:3], axis=-1) <= tol


def ramp_mask(img, tol):
    """Pixels within ``tol`` of the Bell shadow's colour ramp (style.CELL_RAMP_LO..HI)."""
    import numpy as np
    a = np.asarray(img.convert("RGB"), float)
    lo, d = style.CELL_RAMP_LO, style.CELL_RAMP_HI - style.CELL_RAMP_LO
    f = np.clip(((a - lo) @ d) / (d @ d), 0.0, 1.0)
    return np.linalg.norm(a - (lo + f[..., None] * d), axis=-1) <= tol


#: Panels of the default layout in a 1280 x 800 page, (x0, y0, x1, y1) pixels, inside their
#: borders: the globe (left, over the legend) and the map (top right).
GLOBE_BOX = (10, 60, 760, 560)
MAP_BOX = (780, 70, 1270, 420)


def first_look(img):
    """What the default layout shows: pixel counts of the shadow ramp on the map, of the
    satellite on the globe, of link colours on the globe; the stations' centroid on the map as
    fractions of the map box."""
    import numpy as np

    def crop(mask, box):
        x0, y0, x1, y1 = box
        return mask[y0:y1, x0:x1]
    out = {"shadow_on_map": int(crop(ramp_mask(img, 12.0), MAP_BOX).sum()),
           "satellite_on_globe": int(crop(colour_mask(img, style.SATELLITE, 20.0),
                                          GLOBE_BOX).sum()),
           "links_on_globe": int(sum(crop(colour_mask(img, c, 12.0), GLOBE_BOX).sum()
                                     for c in (style.PASS, style.FAIL)))}
    ys, xs = np.nonzero(crop(colour_mask(img, style.STATION, 20.0), MAP_BOX))
    x0, y0, x1, y1 = MAP_BOX
    out["stations_on_map"] = int(xs.size)
    out["stations_at"] = ((float(xs.mean()) / (x1 - x0), float(ys.mean()) / (y1 - y0))
                          if xs.size else None)
    return out


def test_default_run_first_look(first_look_run, chromium, tmp_path):
    """The default run (shortened to 120 sim s in the pass), recorded by `bellshadow launch`
    (started with the module, :class:`FirstLookRun`) and served by `rerun --serve-web`: its
    blueprint (read back from the .rrd) opens the time panel on sim_time, and headless
    Chromium shows the shadow on the map, the satellite and its links on the globe, and the
    map over the stations."""
    from PIL import Image

    code, out = first_look_run.result()
    assert code == 0, out[-4000:]
    rrd = first_look_run.rrd
    panel = blueprint_rows(rrd, "/time_panel")
    assert panel.get("timeline") == TIMELINE, panel
    import rerun.blueprint.components as rbc
    # played from the start at the run's pace (Rerun would follow a served file's end)
    assert panel.get("play_state") == rbc.PlayState.Playing.value, panel
    assert panel.get("playback_speed") == 10.0, panel     # config/default.yaml time_scale
    views = blueprint_views(rrd)
    assert "Legend" in views, sorted(views)            # a panel of its own, not a hidden tab
    assert "- /map/earth/**" in views["Map"]["contents"], views["Map"]

    served = ServedRrd(rrd)
    browser = None
    try:
        browser = Chromium(chromium, str(tmp_path / "chromium-profile"))
        browser.open(served.url)
        deadline = time.monotonic() + 180.0
        while time.monotonic() < deadline and not (
                any("Wasm loaded" in line for line in browser.console)
                and grpc_clients(served.pid, served.grpc_port)):
            browser.pump(1.0)
        assert grpc_clients(served.pid, served.grpc_port), browser.console[-20:]
        # The viewer plays the recording from its start at the run's pace: look until every
        # part is drawn (the first shadow comes 10 sim s in), within a bound.
        shot = tmp_path / "first_look.png"
        seen = None
        deadline = time.monotonic() + 180.0      # software WebGL on a loaded machine is slow
        while time.monotonic() < deadline:
            browser.pump(5.0)
            browser.screenshot(str(shot))
            seen = first_look(Image.open(shot))
            if (seen["shadow_on_map"] >= 100 and seen["satellite_on_globe"] >= 10
                    and seen["links_on_globe"] >= 10 and seen["stations_on_map"]):
                break
        os.makedirs(os.path.dirname(FIRST_LOOK_COPY), exist_ok=True)
        shutil.copy(shot, FIRST_LOOK_COPY)
        print(f"first look: {FIRST_LOOK_COPY}: {seen}")
        assert seen["shadow_on_map"] >= 100, seen
        assert seen["satellite_on_globe"] >= 10, seen
        assert seen["links_on_globe"] >= 10, seen
        # the map over the pass: the stations (NYC, Boston, Washington) in its middle
        assert seen["stations_at"] is not None, seen
        fx, fy = seen["stations_at"]
        assert 0.25 <= fx <= 0.75 and 0.2 <= fy <= 0.8, seen
    finally:
        if browser is not None:
            browser.close()
        served.close()


def test_map_region_outlines_stay_in_their_box():
    """The map's region outlines (what the default map centres on): every point within the box
    around the point given, pieces split where they leave it, none across the antimeridian;
    a box over the antimeridian keeps both sides."""
    import numpy as np

    from bellshadow_ros.viz.blueprint import MAP_REGION_HALF_DEG, map_region_outlines
    for la0, lo0 in ((40.2, -74.0), (-20.0, 178.0)):
        parts = map_region_outlines((la0, lo0))
        assert len(parts["coastlines"]) > 5 and all(len(p) > 1 for p in parts["coastlines"])
        pts = np.vstack(parts["coastlines"] + parts["borders"])
        assert np.all(np.abs(pts[:, 0] - la0) <= MAP_REGION_HALF_DEG[0])
        assert np.all(np.abs((pts[:, 1] - lo0 + 180.0) % 360.0 - 180.0) <= MAP_REGION_HALF_DEG[1])
        assert all(np.all(np.abs(np.diff(p[:, 1])) < 180.0) for p in parts["coastlines"])
    lons = np.vstack(map_region_outlines((-20.0, 178.0))["coastlines"])[:, 1]
    assert lons.min() < -170.0 and lons.max() > 170.0        # Fiji/Tonga both sides
