"""Screenshot Rerun's web viewer with headless Chromium (for the README and for a person).

    .venv/bin/python tools/screenshot_web_viewer.py URL OUT.png [SECONDS]

URL is a served web viewer (e.g. from `rerun --serve-web --bind 127.0.0.1 out/bellshadow.rrd`).
Uses the DevTools-driven Chromium of test/test_rerun_browser.py (the viewer's Wasm must finish
compiling before the picture is taken).
"""

import os
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "test"))
from test_rerun_browser import CHROMIUM, Chromium  # noqa: E402


def main(url, out, seconds=25.0):
    with tempfile.TemporaryDirectory() as profile:
        browser = Chromium(CHROMIUM, profile)
        try:
            browser.open(url)
            browser.pump(seconds)
            browser.screenshot(out)
        finally:
            browser.close()
    print(out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]) if len(sys.argv) > 3 else 25.0)
