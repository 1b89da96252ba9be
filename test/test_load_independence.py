"""Same seed, same tests, whatever the load: config/link_graph.yaml (shortened), run with
`bellshadow launch` twice, once on a quiet machine and once beside two busy processes pinned to
cores 0 and 1, gives the same Bell tests on every link (link, windows, sequences, counts, S).

Which windows form a test is the schedule's grid (core/graph/assembly.py), so a late or missed
window could cost a test but never shift the others; here none may be missed."""

from __future__ import annotations

import numpy as np
from graphruns import hogs, link_ids, run_graph, shortened_link_graph, verdicts


def test_the_same_seed_gives_the_same_tests_on_a_quiet_and_on_a_loaded_machine(probe, tmp_path):
    path = shortened_link_graph(tmp_path)
    links = link_ids(path)
    assert len(links) >= 4, links
    quiet, quiet_warnings, _ = run_graph(probe, path, links, "quiet", batches=True)
    busy = hogs()
    try:
        loaded, loaded_warnings, _ = run_graph(probe, path, links, "loaded", batches=True)
    finally:
        for p in busy:
            p.kill()
            p.wait(timeout=10)
    assert sum(len(t) for t in quiet.values()) >= 4 * 15, {k: len(v) for k, v in quiet.items()}
    for lid in links:
        a, b = ({t.first_window_index for t in run[lid]} for run in (quiet, loaded))
        assert a == b, (lid, "only quiet:", sorted(a - b), "only loaded:", sorted(b - a),
                        "quiet warnings:", quiet_warnings[:20], "loaded:", loaded_warnings[:20])
        np.testing.assert_equal(verdicts(loaded[lid]), verdicts(quiet[lid]), err_msg=lid)
    every = [t for tests in quiet.values() for t in tests]
    assert any(t.passed for t in every) and not all(t.passed for t in every)
    assert all(t.windows_lost == 0 for t in every)
