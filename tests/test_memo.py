"""The verdict's identity memo: a design-level result is computed once per object, never
handed to another object that happens to be equal, and a check answers the same with it."""

from __future__ import annotations

import numpy as np

from gcs_regulator import check_mission, example_mission
from gcs_regulator.verdict import memo


def test_an_unhashable_argument_is_keyed_by_identity_and_a_hashable_one_by_value():
    calls = []

    @memo.by_identity
    def scaled(a: np.ndarray, t: float) -> np.ndarray:
        calls.append((id(a), t))
        return a * t

    a, b = np.ones(3), np.ones(3)  # equal, not the same
    first = scaled(a, 2.0)
    assert scaled(a, 2.0) is first and len(calls) == 1
    assert scaled(a, 3.0) is not first and len(calls) == 2
    np.testing.assert_array_equal(scaled(b, 2.0), first)
    assert len(calls) == 3  # b is another object: computed for it


def test_the_memo_keeps_its_last_entries_only(monkeypatch):
    monkeypatch.setattr(memo, "MAXSIZE", 2)
    calls = []

    @memo.by_identity
    def square(x: float) -> float:
        calls.append(x)
        return x * x

    for x in (1.0, 2.0, 3.0, 1.0):
        square(x)
    assert calls == [1.0, 2.0, 3.0, 1.0]  # 1.0 was evicted by 3.0
    square(3.0)
    assert len(calls) == 4


def test_a_check_answers_the_same_with_and_without_the_memo(monkeypatch):
    mission = example_mission("short_hop")
    with_memo = check_mission(mission)
    monkeypatch.setattr(memo, "MAXSIZE", 0)  # every entry evicted at once: nothing reused
    without = check_mission(mission)
    assert with_memo.feasible == without.feasible
    for s, t in zip(with_memo.segments, without.segments):
        assert s.verdict_dwell_s == t.verdict_dwell_s
        assert s.min_permissible_error_m == t.min_permissible_error_m
