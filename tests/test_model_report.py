"""The model accuracy report: errors against the zero-change baseline and forward progress, model vs simulator."""

import numpy as np
import pytest

from modbot.design.library import resolve_all
from modbot.learn import ModularDynamics
from modbot.paths import checkpoints_dir
from modbot.terrain import make_terrain
from modbot.train.model_report import (CLIMB_M, RISE_M, STALL_M, _progress, format_report, model_report,
                                         riser_ahead)


def _states(x: list[float]) -> np.ndarray:
    s = np.zeros((len(x), 20))
    s[:, 0] = x
    return s


def test_progress_separates_the_windows_where_the_simulated_robot_stalls():
    start = _states([0.0, 1.0, 2.0, 3.0])
    truth = _states([0.3, 1.0 + STALL_M / 2, 2.2, 3.0 - 0.01])  # windows 1 and 3 stall
    pred = _states([0.25, 1.2, 2.2, 3.1])
    p = _progress(pred, truth, start)
    assert p["windows"] == 4 and p["stalled_windows"] == 2
    assert p["model"] == pytest.approx(np.mean([0.25, 0.2, 0.2, 0.1]))
    assert p["simulator"] == pytest.approx(np.mean([0.3, STALL_M / 2, 0.2, -0.01]))
    assert p["model_when_stalled"] == pytest.approx(0.15)  # the model has the stuck robot moving on
    assert p["simulator_when_stalled"] == pytest.approx((STALL_M / 2 - 0.01) / 2)
    none_stalled = _progress(pred[[0, 2]], truth[[0, 2]], start[[0, 2]])
    assert none_stalled["stalled_windows"] == 0 and none_stalled["model_when_stalled"] is None
    assert none_stalled["riser_windows"] == 0 and none_stalled["model_at_riser"] is None


def test_progress_splits_windows_at_a_riser_and_climbs_with_the_height_gain():
    start, truth, pred = _states([0.0, 1.0, 2.0]), _states([0.1, 1.2, 2.0]), _states([0.1, 1.1, 2.3])
    truth[1, 2] = CLIMB_M + 0.01  # the simulated body climbs in window 1 ...
    pred[1, 2] = 0.01  # ... where the model has it nearly level
    p = _progress(pred, truth, start, at_riser=np.array([False, True, True]))
    assert p["riser_windows"] == 2 and p["climbing_windows"] == 1
    assert p["model_at_riser"] == pytest.approx(0.2) and p["simulator_at_riser"] == pytest.approx(0.1)
    assert p["model_rise_when_climbing"] == pytest.approx(0.01)
    assert p["simulator_rise_when_climbing"] == pytest.approx(CLIMB_M + 0.01)


def test_a_riser_counts_as_ahead_within_about_a_body_length():
    stairs = make_terrain("stairs", 10.0)
    rows = np.zeros((200, 20))
    rows[:, 0] = np.linspace(-1.0, 3.0, 200)
    ahead = riser_ahead(stairs, rows)
    ground = stairs.height_at(rows[:, 0], rows[:, 1])
    # the first flagged start stands before the first riser, with the ground ahead at least RISE_M higher
    first = int(np.argmax(ahead))
    assert ahead.any() and not ahead[:first].any()
    assert ground[first] < RISE_M and stairs.height_at(rows[first, 0] + 0.5, 0.0) - ground[first] >= RISE_M
    assert not riser_ahead(make_terrain("flat", 0.0), rows).any()


@pytest.mark.slow
def test_the_shipped_model_beats_zero_change_and_tracks_progress_on_flat_ground():
    rows = model_report(checkpoints_dir() / "modbot-paper.pt", resolve_all(["wllllw"]), ["flat"], 0.0,
                        episodes=1, steps=31, horizon=5, workers=1)
    (row,) = rows
    assert row["design"] == "wllllw" and row["seen_in_training"]
    # The shipped model was fitted to the earlier actuator model (full torque at any speed, 1/120 s step): on the
    # torque-speed actuators its joint error is 0.57x "no change" (under 0.5x before), still far below an untrained
    # model's (checked below).
    for key in ("one_step", "5_step"):
        assert row[key]["joints"]["model"] < 0.7 * row[key]["joints"]["zero_change"]
    progress = row["5_step_progress"]
    assert progress["windows"] == 2 * 6  # policy and spline episodes, windows starting at steps 0, 5, ..., 25
    assert abs(progress["model"] - progress["simulator"]) < 0.05
    assert "5-step forward progress, model vs simulator" in format_report(rows)
    assert set(row["5_step_progress_by_controller"]) == {"policy", "spline"}
    assert sum(p["windows"] for p in row["5_step_progress_by_controller"].values()) == progress["windows"]
    # another model on the same held-out episodes: the same windows, an untrained model's errors
    (untrained,) = model_report(checkpoints_dir() / "modbot-paper.pt", resolve_all(["wllllw"]), ["flat"], 0.0,
                                episodes=1, steps=31, horizon=5, workers=1, model=ModularDynamics())
    assert untrained["5_step_progress"]["simulator"] == pytest.approx(progress["simulator"])
    assert untrained["5_step"]["joints"]["model"] > 1.5 * row["5_step"]["joints"]["model"]  # 1.9x here
