"""The statistics of the paired comparisons against scipy, textbook values and hand results."""
from __future__ import annotations

import math

import numpy as np
import pytest

scipy_stats = pytest.importorskip("scipy.stats")

from antislip_ros.campaign import paired  # noqa: E402


def test_holm_adjusts_known_pvalues_step_down():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> running max
    assert paired.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert paired.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert paired.holm([0.2]) == [0.2]


@pytest.mark.parametrize("k, n, low, high", [
    (81, 263, 0.2553, 0.3662),  # Newcombe (1998), Stat. Med. 17, 857, table I, method 3
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0, 0.1611),
])
def test_wilson_matches_the_textbook(k, n, low, high):
    assert paired.wilson(k, n) == pytest.approx([low, high], abs=5e-5)


def test_wilson_is_the_score_formula():
    z, k, n = scipy_stats.norm.ppf(0.975), 4, 200
    centre = (k + z * z / 2) / (n + z * z)
    half = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
    assert paired.wilson(k, n) == pytest.approx([centre - half, centre + half], rel=1e-9)
    assert paired.wilson(0, 0) is None


def test_t_interval_and_sign_test_are_scipys():
    d = np.random.default_rng(3).normal(0.2, 1.0, 40)
    ci = scipy_stats.ttest_1samp(d, 0).confidence_interval(0.95)
    assert paired.t_interval(d) == pytest.approx([ci.low, ci.high], rel=1e-12)
    # two-sided exact sign test: 2 * P(X <= 3), X ~ Bin(13, 1/2)
    assert paired.sign_test(10, 3) == pytest.approx(
        2 * sum(math.comb(13, i) for i in range(4)) / 2**13)
    assert paired.sign_test(0, 0) == 1.0


def test_the_paired_bootstrap_removes_the_shared_variance():
    rng = np.random.default_rng(1)
    shared = rng.normal(300, 25, 200)  # the seed's tribology, common to both strategies
    x, y = shared + rng.normal(-0.25, 0.75, 200), shared
    boot = paired.bootstrap_interval(x, y)
    t = paired.t_interval(x - y)
    assert boot[0] < np.mean(x - y) < boot[1]
    assert (boot[1] - boot[0]) == pytest.approx(t[1] - t[0], rel=0.15)
    assert paired.bootstrap_interval(x, y) == boot, "seeded: the same rows, the same interval"
    assert paired.bootstrap_interval(y + 1, y) == [1.0, 1.0]


def test_tost_is_the_larger_one_sided_p_and_gives_the_verdict():
    rng = np.random.default_rng(2)
    d = rng.normal(0.05, 0.3, 100)
    p_low = scipy_stats.ttest_1samp(d, -0.5, alternative="greater").pvalue
    p_high = scipy_stats.ttest_1samp(d, 0.5, alternative="less").pvalue
    assert paired.tost(d, 0.5) == pytest.approx(max(p_low, p_high), rel=1e-9)
    assert paired.pair(d, np.zeros_like(d), margin=0.5)["equivalence"] == "equivalent"
    # the same mean, a margin inside the noise: not shown equivalent
    assert paired.pair(d, np.zeros_like(d), margin=0.01)["equivalence"] == "inconclusive"
    far = paired.pair(d + 3, np.zeros_like(d), margin=0.5)
    assert far["equivalence"] == "longer" and far["tost_p"] > 0.5
    assert paired.pair(-d - 3, np.zeros_like(d), margin=0.5)["equivalence"] == "shorter"


def test_pair_counts_wins_ties_and_losses_with_the_tolerance():
    x = np.array([1.0, 1.0005, 2.0, 0.5, 1.0])
    row = paired.pair(x, np.ones(5), tie_m=0.001)
    assert (row["wins"], row["ties"], row["losses"]) == (1, 3, 1)
    assert row["n"] == 5 and row["mean_diff_m"] == pytest.approx(np.mean(x - 1))


def test_rank_probabilities():
    rng = np.random.default_rng(4)
    base = rng.normal(0, 5, (60, 1))
    values = base + np.array([0.0, 3.0, 0.01]) + rng.normal(0, 0.5, (60, 3))
    p = paired.rank_probabilities(values)
    assert p.sum(axis=1) == pytest.approx(np.ones(3))
    assert p[1, 2] == 1.0, "3 m longer on every resample: last"
    assert p[0, 0] + p[2, 0] == pytest.approx(1.0) and 0 < p[0, 0] < 1
    tied = paired.rank_probabilities(np.repeat(base, 2, axis=1))
    assert tied[:, 0].tolist() == [1.0, 1.0], "equal means share the better rank"
