"""core/graph/seeds.py: the window generators of many windows at once are numpy's own
``default_rng([seed, h, k, stream])``, state for state and draw for draw."""

import numpy as np
import pytest

from bellshadow_ros.core.graph.schedule import STREAM_COINCIDE, STREAM_EMIT, window_rng
from bellshadow_ros.core.graph.seeds import WindowGenerators, pcg64_seeds
from bellshadow_ros.core.shard import stable_hash

#: Values at the edges of SeedSequence's word split (0 is one word; 2**32 takes two).
EDGES = [0, 1, 2**32 - 1, 2**32, 2**63, 2**64 - 1]


def reference_state(seed, h, k, stream):
    return np.random.default_rng([seed, h, k, stream]).bit_generator.state["state"]


@pytest.mark.parametrize("seed", [0, 4242, 2**32 - 1, 2**32 + 5, 2**70 + 3])
@pytest.mark.parametrize("stream", [STREAM_EMIT, STREAM_COINCIDE])
def test_the_states_are_default_rngs_at_the_word_edges(seed, stream):
    hs = [h for h in EDGES for _ in EDGES]
    ks = [k for _ in EDGES for k in EDGES]
    got = pcg64_seeds(seed, hs, ks, stream)
    assert [{"state": s, "inc": i} for s, i in got] == [
        reference_state(seed, h, k, stream) for h, k in zip(hs, ks)]


def test_random_windows_draw_what_their_own_default_rng_draws():
    r = np.random.default_rng(7)
    hs = r.integers(0, 2**63, 300, dtype=np.uint64) * np.uint64(2) + r.integers(0, 2, 300,
                                                                                dtype=np.uint64)
    ks = r.integers(0, 2**40, 300)
    lam = np.array([0.0, 0.3, 2.5, 9.9, 10.0, 47.0, 3.1e4])
    gens = WindowGenerators()
    for (h, k), st in zip(zip(hs.tolist(), ks.tolist()), pcg64_seeds(4242, hs, ks, 0)):
        want = np.random.default_rng([4242, h, k, 0])
        got = gens.at(st)
        assert np.array_equal(got.poisson(lam), want.poisson(lam))
        assert got.random() == want.random()
        assert got.integers(0, 2**32) == want.integers(0, 2**32)   # the buffered 32 bits


def test_a_links_windows_are_window_rng():
    lid = "walker_0123__paranal"
    ks = [0, 5, 10**6, 2**33]
    gens = WindowGenerators()
    for k, st in zip(ks, pcg64_seeds(99, [stable_hash(lid)] * len(ks), ks, STREAM_EMIT)):
        assert np.array_equal(gens.at(st).poisson(np.full(18, 4.0)),
                              window_rng(99, lid, k, STREAM_EMIT).poisson(np.full(18, 4.0)))


def test_negative_entropy_is_refused_as_default_rng_refuses_it():
    with pytest.raises(ValueError, match="must be >= 0"):
        pcg64_seeds(-1, [1], [1], 0)
    with pytest.raises(ValueError):
        np.random.default_rng([-1, 1, 1, 0])
