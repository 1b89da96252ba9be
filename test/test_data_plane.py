"""The batched data plane (``link_emulator.data_plane: batched``) gives exactly the tests of
the per-link one: config/link_graph.yaml and config/default.yaml (shortened) run with
`bellshadow launch` both ways, same seed, window by window and test by test on every link.

Batched, the count-mode links' windows travel in one LinkCountsBatch topic per shard
(``batches/counts``) and their tests in one BellTestArray topic (``batches/bell``), so the graph
has no per-link topics for them; each test also goes to its stations' ``stations/<id>/bell``.
"""

from __future__ import annotations

import numpy as np
from graphruns import link_ids, run_graph, shortened_link_graph, verdicts

from bellshadow_ros.core.config import load_config
from bellshadow_ros.core.graph.ephemeris import EphemerisModel
from bellshadow_ros.core.graph.plan import MODE_COUNT, plan_links


def count_links(path) -> set:
    """The links of the config planned at count level."""
    cfg = load_config(path)
    model = EphemerisModel.from_config(cfg)
    sats = [s.id for s in model.constellation.satellites]
    return {s.link_id for s in plan_links(dict(cfg["link_emulator"], satellite_ids=[]), sats,
                                          list(model.registry)) if s.mode == MODE_COUNT}


def both_planes(probe, tmp_path, config="link_graph.yaml", start_utc=None):
    """``config`` (shortened) run per link and batched (the default), same seed: every link's
    tests of both runs, and the count links."""
    (tmp_path / "per_link").mkdir()
    (tmp_path / "batched").mkdir()
    per_link_path = shortened_link_graph(tmp_path / "per_link", config, start_utc,
                                         link_emulator={"data_plane": "per_link"})
    batched_path = shortened_link_graph(tmp_path / "batched", config, start_utc)
    assert load_config(batched_path)["link_emulator"]["data_plane"] == "batched"
    links = link_ids(per_link_path)
    counted = count_links(per_link_path)
    per_link, per_link_warnings, per_link_topics = run_graph(probe, per_link_path, links,
                                                             "per_link")
    batched, batched_warnings, batched_topics = run_graph(probe, batched_path, links, "batched",
                                                          batches=True)
    for lid in links:
        np.testing.assert_equal(verdicts(batched[lid]), verdicts(per_link[lid]),
                                err_msg=f"{lid}: warnings {batched_warnings[:20]}")
    assert all(t.windows_lost == 0 for tests in batched.values() for t in tests)
    print(f"{config}: topics under links/ with a publisher: per-link {per_link_topics}, "
          f"batched {batched_topics}; count links {len(counted)}, all links {len(links)}")
    # the count links have no topics of their own (their counts and bell topics are gone)
    assert per_link_topics - batched_topics >= 2 * len(counted), \
        (per_link_topics, batched_topics)
    return per_link, counted, links


def test_the_default_config_gives_the_same_tests_on_both_data_planes(probe, tmp_path):
    """config/default.yaml (count level: single and double downlinks over the US East Coast),
    300 sim s of the pass over NYC."""
    per_link, counted, links = both_planes(probe, tmp_path, "default.yaml",
                                           "2026-06-21T00:05:00Z")
    assert set(counted) == set(links) and len(links) == 5, links
    every = [t for tests in per_link.values() for t in tests]
    assert len(every) >= 5 * 15 and any(t.passed for t in every), len(every)
    assert {lid for lid, tests in per_link.items() if tests} == set(links)


def test_the_batched_data_plane_gives_the_per_link_tests(probe, tmp_path):
    per_link, counted, links = both_planes(probe, tmp_path)
    assert len(counted) >= 3 and len(links) > len(counted), (links, counted)
    assert sum(len(t) for t in per_link.values()) >= 4 * 15, \
        {k: len(v) for k, v in per_link.items()}
