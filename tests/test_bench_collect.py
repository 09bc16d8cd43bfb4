"""``modbot bench collect``: the collection path and the raw PyBullet loop on the same episodes."""

import numpy as np
import pytest

from modbot.bench.collect import _jobs, actuated_episode, raw_episode, start_joint_angles
from modbot.cli import main
from modbot.control.parallel import run_jobs


def test_the_raw_loop_replays_the_collected_episode():
    """The raw loop runs the collected actions from the collected start (pose and joint angles) in the same world:
    it must walk the robot about as far (it lacks only the torque-speed line, so not bit for bit)."""
    job = _jobs("unused", 1, 40, ["tripod"], 0, cells=1)[0]
    traj = run_jobs([job], workers=1, progress=False)[0]
    angles = start_joint_angles(job.design, traj.states[0])
    assert angles.shape == traj.actions.shape[1:] and np.abs(angles).max() > 0.1  # the standing pose, not zeros
    assert raw_episode(job.design, job.terrain, job.height_cm, job.sim, traj.states[0][:6], traj.actions,
                       angles) == 40
    from modbot.bench.collect import _RAW_WORLDS
    from modbot.bullet import pybullet

    pb = pybullet()
    client, robot = next(iter(_RAW_WORLDS.values()))[:2]
    x = pb.getBasePositionAndOrientation(robot, physicsClientId=client)[0][0]
    assert x - traj.states[0][0] == pytest.approx(traj.distance, abs=0.35)
    assert traj.distance > 0.5
    # the actuated loop (settling sub-steps, the torque-speed line at every sub-step) replays it as well
    assert actuated_episode(job.design, job.terrain, job.height_cm, job.sim, traj.states[0][:6], traj.actions,
                            angles) == 40
    x = pb.getBasePositionAndOrientation(robot, physicsClientId=client)[0][0]
    assert x - traj.states[0][0] == pytest.approx(traj.distance, abs=0.35)
    assert actuated_episode(job.design, job.terrain, job.height_cm, job.sim, traj.states[0][:6], traj.actions,
                            angles, settle=False) == 40


def test_quick_is_refused_for_other_benchmarks(capsys):
    assert main(["bench", "sim", "--quick"]) == 2
    assert "--quick is an option of `modbot bench collect` only" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_collect_quick_writes_its_figures(tmp_path):
    import json

    out = tmp_path / "collect.json"
    assert main(["bench", "collect", "--quick", "--out", str(out)]) == 0
    figures = json.loads(out.read_text())
    for mix in ("training", "tripod"):
        row = figures[mix]
        assert row["control_steps"] > 0
        assert row["ratio"] == pytest.approx(row["collect_steps_per_s"] / row["raw_pybullet_steps_per_s"], rel=0.01)
        assert row["ceiling"] == pytest.approx(row["actuated_steps_per_s"] / row["raw_pybullet_steps_per_s"],
                                               rel=0.01)
        assert 0 < row["ceiling"] < 1.5 and row["actuated_steps_per_s"] > 0
        assert row["line_ceiling"] == pytest.approx(row["line_steps_per_s"] / row["raw_pybullet_steps_per_s"],
                                                    rel=0.01)
    assert figures["ratio"] == figures["training"]["ratio"] and np.isfinite(figures["ratio"])
    assert figures["ceiling"] == figures["training"]["ceiling"]
    assert figures["line_ceiling"] == figures["training"]["line_ceiling"]
