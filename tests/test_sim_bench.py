"""The simulation benchmark's measuring code runs and reports every figure (its numbers are for `modbot bench sim`)."""

import math

from modbot.bench.sim import _env_rate


def test_the_sim_benchmark_reports_step_rates_overhead_and_the_reset_cost():
    figures = _env_rate("lwllwl", "stairs", 10.0, steps=8, rounds=2, resets=2)
    assert set(figures) == {"steps_per_s", "bare_steps_per_s", "overhead", "reset_s"}
    assert figures["steps_per_s"] > 0 and figures["bare_steps_per_s"] > 0 and figures["reset_s"] > 0
    assert math.isfinite(figures["overhead"])
