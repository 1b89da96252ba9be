"""Test session set-up: an isolated ROS 2 domain, and helpers to run nodes as processes."""

import os
import random

import pytest

# Every test session gets its own DDS domain on localhost only, so parallel runs on one
# machine never hear each other. Set before any rclpy import in this process; node
# processes started by the tests inherit it.
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def repo():
    return REPO
