"""The torque estimator: trained on the simulator's joint torques, stored in the policy file, reported, exported."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from modbot import paths
from modbot.cli import main
from modbot.design.design import Design
from modbot.export import export_policy, load_design_policy
from modbot.learn.policy_file import load_policy_file
from modbot.runtime import OnnxPolicy
from modbot.train.torque import collect, fit, sequences, stance_torques, unroll

torch.set_num_threads(1)
SHIPPED = paths.checkpoints_dir() / "modbot-paper.pt"


@pytest.fixture(scope="module")
def with_estimator(tmp_path_factory):
    out = tmp_path_factory.mktemp("torque") / "policy-torque.pt"
    assert main(["train-torque", str(SHIPPED), "--design", "lwllwl", "--terrain", "flat", "--height-cm", "0",
                 "--episodes", "1", "--steps", "12", "--epochs", "2", "--workers", "1", "--quiet",
                 "-o", str(out)]) == 0
    return out


def test_the_estimator_is_stored_beside_the_policy(with_estimator):
    data = load_policy_file(with_estimator)
    shipped = load_policy_file(SHIPPED)
    assert data["torque_estimator"]["kind"] == "modbot.torque_estimator"
    assert data["torque_estimator"]["trained_on"]["designs"] == ["lwllwl"]
    assert all(torch.equal(v, shipped["policy"]["state_dict"][k]) for k, v in data["policy"]["state_dict"].items())


@pytest.mark.slow
def test_training_learns_the_torques_better_than_zero():
    """On three data draws (two 36-step episodes each of the shipped paper policy, so one fit is at the mercy of
    its draw: 0.40-0.57 of the zero estimate's error), the median fit's error, at the fit's default learning rate,
    is under 0.6 of the zero estimate's."""
    ratios = []
    for seed in range(3):
        runs = collect(SHIPPED, [Design.from_string("lwllwl")], ["stairs"], [4.0], 2, 36, seed=seed, workers=1,
                       progress=False)
        data = [sequences(d, r) for d, r in runs.items()]
        est = fit(data, epochs=40, window=12, log=None)
        with torch.no_grad():
            _, trained, _ = unroll(est, data)
        zero = float(((data[0].torques / torch.tensor(_peaks("lwllwl"))) ** 2).mean())
        ratios.append(float(trained) / zero)
    assert float(np.median(ratios)) < 0.6, ratios


def _peaks(design: str) -> list[float]:
    from modbot.learn.torque import peak_torques

    return [v for n in Design.from_string(design).modules for v in peak_torques(n.type)]


def test_stance_torques_hold_the_legs_up_against_gravity():
    tau = stance_torques(Design.from_string("llllll")).reshape(6, 3)
    assert np.all(np.abs(tau[:, 1]) > 2.0)  # every shoulder carries the body's weight
    assert np.abs(tau[:, 1]).max() < 13.0  # within its actuator's peak (X8-16: 38 N·m; a sixth of 3.4 kg and more)


def test_torque_report_compares_with_zero_and_the_stance(with_estimator, tmp_path):
    out = tmp_path / "report.json"
    assert main(["torque-report", str(with_estimator), "--design", "lwllwl", "--terrain", "flat", "--height-cm", "0",
                 "--episodes", "1", "--steps", "12", "--workers", "1", "--quiet", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert [(r["design"], r["module"], r["joints"]) for r in report["rows"]] == [("lwllwl", "leg", 12),
                                                                                 ("lwllwl", "wheel", 4)]
    for r in report["rows"]:
        for name in ("estimator", "zero", "stance_gravity"):
            assert r[name]["rmse_nm"] >= r[name]["mae_nm"] >= 0 and r[name]["rmse_over_peak"] >= 0
    assert report["rows"][0]["zero"]["rmse_nm"] > 0.5  # the legs work: the references are not trivially right


def test_torque_report_without_an_estimator_says_so(capsys):
    assert main(["torque-report", str(SHIPPED), "--design", "lwllwl", "--quiet"]) == 2
    assert "no torque estimator (train one with modbot train-torque)" in capsys.readouterr().err


def test_the_export_carries_the_feed_forward_torques(with_estimator, tmp_path):
    path = export_policy(with_estimator, Design.from_string("lwllwl"), tmp_path / "p.onnx")["output"]
    runtime = OnnxPolicy(path, latency=False)
    assert runtime.has_torque
    module, _ = load_design_policy(with_estimator, Design.from_string("lwllwl"))
    gen = np.random.default_rng(1)
    obs, hm = 0.2 * gen.standard_normal(35), -0.2 + 0.05 * gen.standard_normal((21, 21))
    obs[5 + 0] += np.pi / 2  # the first leg's hip near its nominal angle
    inputs = [torch.from_numpy(obs)[None], torch.from_numpy(hm)[None]]
    hidden = [torch.zeros(s, dtype=torch.float64) for s in module.hidden_shapes.values()]
    for _ in range(3):  # the recurrent states of both networks carried by the runtime
        targets = runtime.step_observation(obs, hm)
        with torch.no_grad():
            out = module(*inputs, *hidden)
        hidden = list(out[2:])
        assert np.allclose(targets, out[0][0].numpy() * runtime.scale, atol=1e-7)
        assert np.allclose(runtime.last_torque, out[1][0].numpy(), atol=1e-6)
    assert np.abs(runtime.last_torque).max() > 0
