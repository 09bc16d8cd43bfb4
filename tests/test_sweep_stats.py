"""The sweep report's statistics on inputs whose answers are known by hand (t tables)."""

import pytest

from modbot.sweep.stats import paired, summarise, verdict


def test_t_interval_of_a_mean_matches_the_textbook_figure():
    s = summarise([1, 2, 3, 4, 5])
    # sd = sqrt(2.5) = 1.5811; t(0.975, 4) = 2.776445; half-width = 2.776445 * 1.5811 / sqrt(5) = 1.9632
    assert s["n"] == 5 and s["mean"] == pytest.approx(3.0) and s["sd"] == pytest.approx(1.581139, abs=1e-6)
    assert s["ci"] == pytest.approx([3 - 1.963243, 3 + 1.963243], abs=1e-5)


def test_two_values_use_one_degree_of_freedom_and_one_value_has_no_interval():
    s = summarise([2.0, 4.0])  # sd = sqrt(2); t(0.975, 1) = 12.7062; half-width = 12.7062 * sqrt(2) / sqrt(2)
    assert s["ci"] == pytest.approx([3 - 12.7062047, 3 + 12.7062047], abs=1e-5)
    assert summarise([2.5]) == {"n": 1, "mean": 2.5, "sd": None, "ci": None}
    assert summarise([]) == {"n": 0, "mean": None, "sd": None, "ci": None}
    assert summarise([1.5, 1.5, 1.5])["ci"] == [1.5, 1.5]


def test_paired_difference_uses_only_common_seeds_and_decides():
    reference = {0: 1.0, 1: 2.0, 2: 3.0, 7: 9.0}
    arm = {0: 2.0, 1: 4.0, 2: 5.0, 5: 0.0}
    d = paired(arm, reference)
    # differences 1, 2, 2: mean 5/3, sd 0.57735, t(0.975, 2) = 4.302653, half-width 1.434218
    assert d["seeds"] == [0, 1, 2] and d["differences"] == [1.0, 2.0, 2.0]
    assert d["mean"] == pytest.approx(5 / 3) and d["sd"] == pytest.approx(0.5773503)
    assert d["ci"] == pytest.approx([5 / 3 - 1.434218, 5 / 3 + 1.434218], abs=1e-5)
    assert d["p"] == pytest.approx(0.037749, abs=1e-5)  # t = 5, 2 degrees of freedom
    assert d["verdict"] == "better"
    assert paired(reference, arm)["verdict"] == "worse"


def test_an_interval_across_zero_cannot_tell():
    d = paired({0: 1.0, 1: 3.0, 2: 2.0}, {0: 2.0, 1: 2.0, 2: 2.0})  # differences -1, 1, 0
    assert d["mean"] == pytest.approx(0.0) and d["ci"][0] < 0 < d["ci"][1]
    assert d["verdict"] == "can't tell at 95 %"
    assert paired({0: 1.0}, {0: 0.0})["verdict"] == "can't tell at 95 %"  # one seed: no interval
    assert verdict([0.1, 0.3]) == "better" and verdict([-0.3, -0.1]) == "worse"


def test_a_difference_the_same_on_every_seed_needs_the_sign_test_not_a_point_interval():
    # breadth moving by one design of three on every seed: the t interval is the point -1/3, but two or five
    # seeds one way are p = 0.5 and 0.0625 by the sign test; six are 0.03125
    two = paired({0: 0.0, 1: 0.0}, {0: 1 / 3, 1: 1 / 3})
    assert two["ci"] == pytest.approx([-1 / 3, -1 / 3]) and two["p"] == pytest.approx(0.5)
    assert two["verdict"] == "can't tell at 95 %"
    five = paired({s: 0.0 for s in range(5)}, {s: 0.25 for s in range(5)})
    assert five["p"] == pytest.approx(0.0625) and five["verdict"] == "can't tell at 95 %"
    six = paired({s: 0.5 for s in range(6)}, {s: 0.25 for s in range(6)})
    assert six["p"] == pytest.approx(0.03125) and six["verdict"] == "better"
    assert paired({0: 0.5, 1: 0.5}, {0: 0.5, 1: 0.5})["verdict"] == "can't tell at 95 %"  # no difference at all
