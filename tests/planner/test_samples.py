"""FreshSamples: which live samples the planner's detectors see as fresh (design §4.10)."""

from __future__ import annotations

import numpy as np

from apf_mav.planner import FreshSamples


def test_a_first_new_sample_is_fresh_and_a_stale_one_never_is() -> None:
    samples = FreshSamples(2, step=0.1)
    x = np.array([[0.0, 0.0, 5.0], [3.0, 0.0, 5.0]])
    assert samples(x, np.array([True, False])).tolist() == [True, False]
    far = x + 1.0
    assert samples(far, np.array([False, False])).tolist() == [False, False]  # not new
    assert samples(far, np.array([False, True])).tolist() == [False, True]  # its first


def test_a_new_sample_is_fresh_only_a_planner_step_from_the_last_fresh_one() -> None:
    samples = FreshSamples(1, step=0.1)
    new = np.array([True])
    assert samples(np.array([[0.0, 0.0, 5.0]]), new).tolist() == [True]
    # creeping from a hover: millimetres per tick add up against the last *fresh* sample
    fresh = [bool(samples(np.array([[0.03 * k, 0.0, 5.0]]), new)[0]) for k in range(1, 8)]
    assert fresh == [False, False, False, True, False, False, False]
    assert samples(np.array([[0.25, 0.0, 5.0]]), new).tolist() == [True]
