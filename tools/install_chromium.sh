#!/usr/bin/env bash
# Install Debian's chromium (for test/test_rerun_browser.py) if it is missing. Needs root and apt.
# Exit codes: 0 installed (or already there), 3 apt unreachable / not root (the test skips).
set -uo pipefail
if [ -x /usr/bin/chromium ]; then exit 0; fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "install_chromium: need root and apt-get to install chromium" >&2; exit 3
fi
export DEBIAN_FRONTEND=noninteractive
if ! timeout 300 apt-get update -q >/tmp/install_chromium.log 2>&1; then
  echo "install_chromium: apt-get update failed (see /tmp/install_chromium.log)" >&2; exit 3
fi
if ! timeout 900 apt-get install -y -q --no-install-recommends chromium fonts-dejavu-core \
     >>/tmp/install_chromium.log 2>&1; then
  echo "install_chromium: apt-get install chromium failed (see /tmp/install_chromium.log)" >&2
  exit 3
fi
[ -x /usr/bin/chromium ] || { echo "install_chromium: /usr/bin/chromium missing after install" >&2; exit 3; }
