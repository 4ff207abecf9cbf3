"""ruckig's rest-to-rest joint move: it starts and ends at rest where asked, within every limit."""

import numpy as np
from hypothesis import given, settings, strategies as st

from leadthrough.teach.rest_to_rest import rest_to_rest


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 7))
def test_moves_from_rest_to_rest_within_the_limits(seed, n):
    rng = np.random.default_rng(seed)
    q0, q1 = rng.uniform(-3.0, 3.0, n), rng.uniform(-3.0, 3.0, n)
    v, a = rng.uniform(0.1, 3.0, n), rng.uniform(0.5, 20.0, n)
    move = rest_to_rest(q0, q1, v, a, a / 0.1)
    assert move.duration > 0.0
    for t in np.linspace(0.0, move.duration, 200):
        q, qd, qdd = (np.asarray(x) for x in move.at_time(t))
        assert np.all(np.abs(qd) <= v * (1 + 1e-9)) and np.all(np.abs(qdd) <= a * (1 + 1e-9))
    for t, q_end in ((0.0, q0), (move.duration, q1)):
        q, qd, qdd = (np.asarray(x) for x in move.at_time(t))
        assert np.allclose(q, q_end, atol=1e-9) and np.allclose(qd, 0.0, atol=1e-9) and np.allclose(qdd, 0.0, atol=1e-9)
