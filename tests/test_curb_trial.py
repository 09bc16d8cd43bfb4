"""The blindfold (``modbot eval --blind``), the ``curb`` terrain and ``modbot curb-trial``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from modbot import paths
from modbot.cli import main
from modbot.control.registry import make_controller
from modbot.control.tripod import TripodController
from modbot.curb_trial import PAST, baseline_spec, curb_trial
from modbot.design.design import Design
from modbot.evaluate import evaluate
from modbot.sim.blindfold import flat_heightmap
from modbot.sim.config import SimConfig
from modbot.sim.rollout import Trajectory, run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import TerrainError, load_terrain_spec, make_terrain

torch.set_num_threads(1)
SHIPPED = str(paths.checkpoints_dir() / "modbot-paper.pt")
HEXAPOD = Design.from_string("llllll")


def test_curb_terrain_is_one_riser_of_exactly_the_height_asked_for():
    terrain = make_terrain("curb", 19.0, seed=3)
    assert terrain.boxes.shape == (1, 6)
    assert terrain.height_at([0.0, 0.99, 1.01, 10.0], 0.0).tolist() == [0.0, 0.0, 0.19, 0.19]
    assert terrain.height_at(1.5, [-2.9, 2.9]).tolist() == [0.19, 0.19]  # across the full width
    assert make_terrain("curb", 7.5).height_at(2.0, 0.0) == pytest.approx(0.075)
    spec = load_terrain_spec("curb")
    assert spec.start_x == 1.0 and spec.height_jitter == 0.0


def test_curb_type_takes_no_layout_fields(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"type": "curb", "tread": 0.3}))
    with pytest.raises(TerrainError, match="field 'tread' is not used by type 'curb'; its geometry fields are: none"):
        load_terrain_spec(path)


def test_flat_heightmap_is_level_ground_at_the_height_under_the_body():
    terrain = make_terrain("curb", 10.0)
    state = np.zeros(12 + 36)
    state[[0, 2]] = 1.2, 0.31  # over the pavement, 21 cm above it
    hm = flat_heightmap(terrain, state)
    assert hm.shape == (21, 21) and np.allclose(hm, 0.10 - 0.31)
    state[0] = 0.5
    assert np.allclose(flat_heightmap(terrain, state), -0.31)


class Recorder:
    """The zero controller, keeping every heightmap it is handed."""

    def __init__(self, joints: int):
        self.joints, self.seen = joints, []

    def reset(self, seed=None):
        self.seen = []

    def act(self, state, heightmap):
        self.seen.append(np.array(heightmap))
        return np.zeros(self.joints)


def test_a_blind_episode_hands_the_controller_flat_ground_and_records_the_real_terrain(tmp_path):
    near = tmp_path / "near-curb.json"  # the riser inside the 1.5 m heightmap from the start
    near.write_text(json.dumps({"type": "curb", "start_x": 0.4, "height_jitter": 0.0}))
    sim = Simulator(HEXAPOD, make_terrain(str(near), 10.0), SimConfig())
    try:
        rec = Recorder(HEXAPOD.num_joints)
        seeing = run_episode(sim, rec, 3, seed=0)
        assert np.ptp(rec.seen[0]) == pytest.approx(0.10, abs=1e-3)
        blind = run_episode(sim, rec, 3, seed=0, blind=True)
        for hm, state in zip(rec.seen, blind.states):
            assert np.ptp(hm) == 0 and hm[0, 0] == pytest.approx(-state[2])
        assert np.allclose(blind.heightmaps, seeing.heightmaps)  # the record keeps what was really there
    finally:
        sim.close()


@pytest.mark.slow
def test_eval_blind_changes_what_the_policy_does_and_says_so(capsys):
    rows = {blind: evaluate(SHIPPED, [HEXAPOD], ["stairs"], [10.0], episodes=1, steps=36, workers=1,
                            progress=False, blind=blind)[0] for blind in (False, True)}
    assert rows[True]["blind"] is True and rows[False]["blind"] is False
    assert rows[True]["distances"] != rows[False]["distances"]
    assert main(["eval", "--controller", "tripod", "--design", "llllll", "--terrain", "curb", "--height-cm", "5",
                 "--episodes", "1", "--steps", "12", "--workers", "1", "--quiet", "--blind"]) == 0
    assert "tripod (blind)" in capsys.readouterr().out


def test_tripod_spec_overrides_its_config_and_refuses_bad_fields():
    ctrl = make_controller("tripod:lift=0.22,period=1.2", HEXAPOD)
    assert isinstance(ctrl, TripodController)
    assert ctrl.config.lift == 0.22 and ctrl.config.period == 1.2 and ctrl.config.speed == 0.30
    assert baseline_spec(19.0) == "tripod:lift=0.220" and baseline_spec(19.0, 0.3) == "tripod:lift=0.300"
    with pytest.raises(ValueError, match="FIELD one of speed, period, lift"):
        make_controller("tripod:height=0.2", HEXAPOD)
    with pytest.raises(ValueError, match="lift: Input should be greater than or equal to 0"):
        make_controller("tripod:lift=-1", HEXAPOD)


def fake_run(end_x: list[float], flipped: list[bool]):
    def run_jobs(jobs, **_):
        assert len(jobs) == len(end_x)
        out = []
        for job, x, f in zip(jobs, end_x, flipped):
            states = np.zeros((2, 48))
            states[-1, 0] = x
            out.append(Trajectory(job.design, job.terrain, job.height_cm, job.seed, states, np.zeros((1, 18)),
                                  np.zeros((1, 18)), np.zeros((2, 21, 21), np.float32), f))
        return out
    return run_jobs


def test_a_start_succeeds_when_the_whole_body_is_past_the_curb_and_upright(monkeypatch):
    import modbot.curb_trial as trial

    x = [1.0 + PAST + 0.01, 1.0 + PAST - 0.01, 3.0, 0.6, 5.0, 1.5]
    monkeypatch.setattr(trial, "run_jobs", fake_run(x, [False, False, True, False, False, False]))
    rows = curb_trial("policy.pt", [19.0], starts=2)
    assert [(r["arm"], r["successes"], r["success"]) for r in rows] == [
        ("policy", 1, [True, False]), ("baseline", 0, [False, False]), ("blindfolded policy", 2, [True, True])]
    assert rows[1]["controller"] == "tripod:lift=0.220" and rows[2]["blind"] and not rows[0]["blind"]
    assert rows[1]["flipped"] == 1 and rows[0]["steps"] == 240


@pytest.mark.slow
def test_curb_trial_command_runs_the_three_arms(tmp_path, capsys):
    out = tmp_path / "trial.json"
    assert main(["curb-trial", "--controller", SHIPPED, "--height-cm", "4", "--starts", "1", "--steps", "24",
                 "--workers", "1", "--quiet", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [r["arm"] for r in rows] == ["policy", "baseline", "blindfolded policy"]
    assert all(r["starts"] == 1 and len(r["end_x"]) == 1 and r["height_cm"] == 4 for r in rows)
    assert rows[1]["controller"] == "tripod:lift=0.070"
    assert "blindfolded policy" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--starts", "0"], "--starts 0 / --steps 240: both must be at least 1"),
    (["--design", "train"], "names 3 designs"),
    (["--baseline-lift", "2"], "--baseline-lift 2.0: must be in [0, 0.5] m"),
    (["--height-cm", "40"], "height_cm = 40.0: must be in [0, 30] cm"),
])
def test_curb_trial_refuses_bad_input(tmp_path, capsys, args, message):
    out = tmp_path / "trial.json"
    assert main(["curb-trial", "--workers", "1", "--quiet", "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
