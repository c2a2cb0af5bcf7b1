"""Across-seed statistics."""

import math

import pytest

from camsensor.core.slam.statistics import mean_ci95, paired_difference, proportion_ci95


def test_mean_ci95_hand_value():
    # oracle: t_{0.975, 3} = 3.182446305284263 (tables); values 1..4: mean 2.5, sd sqrt(5/3)
    s = mean_ci95([1, 2, 3, 4])
    half = 3.182446305284263 * math.sqrt(5 / 3) / 2
    assert s["mean"] == 2.5
    assert s["ci95"] == pytest.approx([2.5 - half, 2.5 + half], rel=1e-12)


def test_mean_ci95_undefined_cases_are_none():
    assert mean_ci95([]) == {"mean": None, "ci95": [None, None], "sd": None, "n": 0}
    assert mean_ci95([2.0])["ci95"] == [None, None]


def test_wilson_interval_hand_value():
    # oracle: Wilson score interval for 0 of 20: [0, z^2 / (n + z^2)] = [0, 0.1611]
    s = proportion_ci95(0, 20)
    assert s["ci95"][0] == 0.0
    assert s["ci95"][1] == pytest.approx(1.959963984540054 ** 2 / (20 + 1.959963984540054 ** 2), rel=1e-12)


def test_paired_difference():
    d = paired_difference([3, 5, 7], [1, 2, 3])
    assert d["mean"] == pytest.approx(3.0)
    assert d["fraction_positive"] == 1.0
