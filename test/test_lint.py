"""The tree passes the project's lint (ruff.toml: pyflakes, pycodestyle, import order), as ROS
packages run flake8 in their tests."""

import subprocess
import sys

from conftest import REPO


def test_ruff_check_passes():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "."], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
