"""The one run-length helper, on closed cases of each use: status spans, masks, consecutive
integers."""

import numpy as np

from pipeline.core.runlength import runs


def test_runs_of_equal_values():
    first, last = runs(np.array([7, 7, 3, 3, 3, 7, 1], np.uint16))
    assert first.tolist() == [0, 2, 5, 6] and last.tolist() == [1, 4, 5, 6]


def test_runs_of_true_in_a_mask():
    mask = np.array([False, True, True, False, True])
    first, last = runs(mask)
    keep = mask[first]
    assert list(zip(first[keep].tolist(), last[keep].tolist(), strict=True)) == [(1, 2), (4, 4)]


def test_runs_of_consecutive_integers():
    values = np.array([3, 4, 5, 9, 11, 12])
    first, last = runs(values - np.arange(values.size))
    pairs = list(zip(values[first].tolist(), values[last].tolist(), strict=True))
    assert pairs == [(3, 5), (9, 9), (11, 12)]


def test_runs_of_nothing_and_of_one():
    assert [a.tolist() for a in runs(np.zeros(0))] == [[], []]
    assert [a.tolist() for a in runs(np.array([True]))] == [[0], [0]]
