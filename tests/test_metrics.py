"""The flight metrics against a direct count over the samples."""

from __future__ import annotations

import math

import numpy as np

from gcs_regulator.verdict.metrics import error_after_each_dwell


def test_the_error_after_each_dwell_is_the_largest_sample_from_its_verdict_time_to_its_waypoint():
    rng = np.random.default_rng(3)
    t = np.round(np.arange(0.0, 12.0, 0.02), 10)
    err = rng.uniform(0.0, 0.05, t.size)
    jumps = [0.0, 4.0, 7.5, 12.0]
    dwell = [1.3, math.inf, 4.6]  # the second never settles; the third is longer than its 4.5 s
    got = error_after_each_dwell(t, err, jumps, dwell)
    expect = max(e for ti, e in zip(t, err) if 0.0 + 1.3 <= ti < 4.0)
    assert got == [expect, None, None]
    # a flight that ended early: no sample after the verdict time of a segment not reached
    assert error_after_each_dwell(t[:100], err[:100], jumps, [0.5, 0.5, 0.5])[1:] == [None, None]
