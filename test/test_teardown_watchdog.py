"""nodes/common/run.TeardownWatchdog: a node process whose teardown hangs (DDS teardown under
rclpy can wait on a futex for ever) ends anyway, with its exit code and a line saying why; one
whose teardown finishes is left alone. Each case in a process of its own, as a node runs."""

import subprocess
import sys
import time

HANG = """
import time
from bellshadow_ros.nodes.common.run import TeardownWatchdog
w = TeardownWatchdog({bound}, 3, "link_emulator")
print("teardown begins", flush=True)
time.sleep({sleep})        # the teardown: hung, or done in time
w.cancel()
print("teardown done", flush=True)
"""


def run_case(bound, sleep):
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-c", HANG.format(bound=bound, sleep=sleep)],
                       capture_output=True, text=True, timeout=60)
    return p, time.monotonic() - t0


def test_a_hung_teardown_ends_with_the_nodes_exit_code_and_says_why():
    p, took_s = run_case(1.0, 40)
    assert p.returncode == 3, (p.stdout, p.stderr)
    assert "teardown done" not in p.stdout and took_s < 30, (p.stdout, took_s)
    assert "[link_emulator] teardown still running after 1 s (DDS teardown hung): the " \
           "process ends with exit code 3" in p.stderr


def test_a_teardown_that_finishes_is_left_to_exit_by_itself():
    p, _ = run_case(20.0, 0.2)
    assert p.returncode == 0 and "teardown done" in p.stdout, (p.stdout, p.stderr)
    assert "still running" not in p.stderr
