"""The segment-level estimators on their own: the paper's logic L and the segment HMM
(against brute force). The joint filter's tests are in test_joint_filter.py."""
import itertools

import numpy as np
import pytest

from fusion.estimators import HMMConfig, forward_filter, move_probabilities, paper_logic, transition_matrix


def test_paper_logic_cases():
    np.testing.assert_array_equal(paper_logic([0, 1, 5, 1, 2, 2, 0, 3]), [0, 1, 1, 1, 2, 2, 2, 3])
    np.testing.assert_array_equal(paper_logic([3, 0, 1], start=0), [0, 0, 1])


def test_hmm_in_its_limit_is_the_paper_logic():
    rng = np.random.default_rng(0)
    n = 12
    cfg = HMMConfig(back_prob=0.0, relocate_prob=0.0, emission_floor=1e-12, max_move=1, hard=True)
    moves = np.array([0.6, 0.4])   # stay more likely than advance
    for _ in range(20):
        raw = np.clip(np.cumsum(rng.integers(0, 2, 60)) + rng.integers(-3, 4, 60) * (rng.random(60) < 0.3), 0, n - 1)
        onehot = np.eye(n)[raw]
        post = forward_filter(onehot, np.tile(moves, (raw.size, 1)), cfg)
        np.testing.assert_array_equal(post.argmax(axis=1), paper_logic(raw))


def test_forward_filter_matches_brute_force():
    rng = np.random.default_rng(1)
    n, T = 4, 5
    cfg = HMMConfig(back_prob=0.05, relocate_prob=0.01, emission_floor=0.0, max_move=2)
    moves = np.array([0.5, 0.3, 0.2])
    L = rng.random((T, n))
    post = forward_filter(L, np.tile(moves, (T, 1)), cfg)
    Tm = transition_matrix(n, moves, cfg)
    init = np.zeros(n); init[0] = 1.0
    for t in range(T):
        marg = np.zeros(n)
        for path in itertools.product(range(n), repeat=t + 1):
            p, prev = 1.0, None
            for k, s in enumerate(path):
                p *= (init @ Tm)[s] if k == 0 else Tm[prev, s]
                p *= L[k, s]
                prev = s
            marg[path[-1]] += p
        np.testing.assert_allclose(post[t], marg / marg.sum(), rtol=1e-10)


def test_move_probabilities():
    p = move_probabilities(0.0, 0.01, 100.0)
    assert p[0] == pytest.approx(1.0, abs=1e-6)
    p = move_probabilities(50.0, 1.0, 100.0)   # half a segment: half the time into the next
    assert p.sum() == pytest.approx(1.0)
    assert p[0] == pytest.approx(0.5, abs=0.05) and p[1] == pytest.approx(0.5, abs=0.05)
    p = move_probabilities(250.0, 1.0, 100.0)
    assert p[2] + p[3] == pytest.approx(1.0, abs=1e-6)
