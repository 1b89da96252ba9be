"""Screenshot Rerun's web viewer with headless Chromium (for the README and for a person).

    .venv/bin/python tools/screenshot_web_viewer.py URL|FILE.rrd OUT.png [SECONDS]

URL is a served web viewer (e.g. from `rerun --serve-web --bind 127.0.0.1 out/bellshadow.rrd`);
FILE.rrd is served here the same way (free ports on 127.0.0.1, stopped afterwards). The
picture is taken SECONDS (default 25) after the viewer has loaded and connected (at most 180 s
of waiting for that). The default layout plays the recording from its start at the run's
pace, as fast as the machine draws (headless software WebGL on a loaded machine: a few sim s
per wall s), so the picture shows the recording near its start. (The viewer URL's
``#when=sim_time@...`` does not move the cursor of a served recording in rerun 0.41: tried.)
Uses the DevTools-driven Chromium of test/test_rerun_browser.py (the viewer's Wasm must finish
compiling before the picture is taken).
"""

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "test"))
from rerunscene import ServedRrd  # noqa: E402
from test_rerun_browser import CHROMIUM, Chromium, grpc_clients  # noqa: E402

#: Longest wait for the viewer's Wasm to load and connect, s.
CONNECT_TIMEOUT_S = 180.0


def main(source, out, seconds=25.0):
    served = ServedRrd(source) if source.endswith(".rrd") else None
    url = served.url if served else source
    try:
        with tempfile.TemporaryDirectory() as profile:
            browser = Chromium(CHROMIUM, profile)
            try:
                browser.open(url)
                deadline = time.monotonic() + CONNECT_TIMEOUT_S
                while time.monotonic() < deadline and not (
                        any("Wasm loaded" in line for line in browser.console)
                        and (served is None or grpc_clients(served.pid, served.grpc_port))):
                    browser.pump(1.0)
                browser.pump(seconds)
                browser.screenshot(out)
            finally:
                browser.close()
    finally:
        if served:
            served.close()
    print(out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("source", help="a served web viewer's URL, or an .rrd file to serve")
    ap.add_argument("out", help="the PNG to write")
    ap.add_argument("seconds", nargs="?", type=float, default=25.0,
                    help="seconds between the viewer's start and the picture (default 25)")
    a = ap.parse_args()
    main(a.source, a.out, a.seconds)
